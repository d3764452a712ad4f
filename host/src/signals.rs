//! SIGINT, SIGTERM and SIGHUP as a flag that long-running commands poll, so that they stop
//! the wheels, remove what they made and write what they owe before they exit. A second
//! signal while the first is being handled exits at once (status 130).

use std::io;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::flag;

/// A flag set by the first SIGINT, SIGTERM or SIGHUP.
pub fn termination_flag() -> io::Result<Arc<AtomicBool>> {
    let term = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM, SIGHUP] {
        // Registered first, so it sees the flag before this signal sets it.
        flag::register_conditional_shutdown(sig, 130, term.clone())?;
        flag::register(sig, term.clone())?;
    }
    Ok(term)
}
