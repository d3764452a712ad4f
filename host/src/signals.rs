//! SIGINT, SIGTERM, SIGHUP and every other signal whose default would end the process
//! without a word (SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM) as a flag that long-running commands
//! poll, so that they stop the wheels, remove what they made and write what they owe before
//! they exit. A second signal while the first is being handled exits at once (status 130).
//! SIGPIPE is already ignored by Rust's runtime (a write to a closed pipe is an error); SIGKILL
//! cannot be caught: the MCU's command watchdog stops the wheels then.

use std::io;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use signal_hook::consts::{SIGALRM, SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2};
use signal_hook::flag;

/// The signals [`termination_flag`] catches.
pub const TERMINATING: [i32; 7] = [SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM];

/// A flag set by the first of the [`TERMINATING`] signals.
pub fn termination_flag() -> io::Result<Arc<AtomicBool>> {
    let term = Arc::new(AtomicBool::new(false));
    for sig in TERMINATING {
        // Registered first, so it sees the flag before this signal sets it.
        flag::register_conditional_shutdown(sig, 130, term.clone())?;
        flag::register(sig, term.clone())?;
    }
    Ok(term)
}
