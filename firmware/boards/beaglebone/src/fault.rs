//! Device write errors: the drivers inside the core's motor types cannot return them, so
//! they note the first one here and the loop takes it each period (and stops the outputs).

use std::io;
use std::sync::Mutex;

static FIRST: Mutex<Option<String>> = Mutex::new(None);

/// Notes `r`'s error, if it is the first since the last [`take`].
pub fn note(r: io::Result<()>) {
    if let Err(e) = r {
        let mut first = FIRST.lock().unwrap_or_else(|p| p.into_inner());
        first.get_or_insert_with(|| e.to_string());
    }
}

/// The first error noted since the last call.
pub fn take() -> Option<String> {
    FIRST.lock().unwrap_or_else(|p| p.into_inner()).take()
}
