//! Work the brain hands out to run aside: graph SLAM's back end on a thread of its own, so
//! that the front end goes on matching scans while the graph is optimised.

use std::sync::{Arc, Mutex};

use botlab_brain::slam::graph::{Pending, SolveJob};

/// The name of the threads [`solve_on_a_thread`] starts.
pub const SOLVE_THREAD: &str = "graph-solve";

/// An executor for [`botlab_brain::slam::GraphSlam::with_executor`]: runs `job` on a thread
/// of its own (here, when the system gives no thread) and hands back what waits for it.
pub fn solve_on_a_thread(job: SolveJob) -> Pending {
    // The job waits in a slot: when no thread starts, it is taken back and run here.
    let slot = Arc::new(Mutex::new(Some(job)));
    let theirs = Arc::clone(&slot);
    let spawned = std::thread::Builder::new()
        .name(SOLVE_THREAD.into())
        .spawn(move || {
            let job = theirs.lock().ok()?.take()?;
            Some(job.run())
        });
    match spawned {
        Ok(thread) => Box::new(move || thread.join().ok().flatten()),
        Err(_) => {
            let solved = slot
                .lock()
                .ok()
                .and_then(|mut job| job.take())
                .map(SolveJob::run);
            Box::new(move || solved)
        }
    }
}
