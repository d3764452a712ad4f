//! The loop's side of a node that runs on a thread of its own (the ROS 2 bridge, the robot
//! in a fleet): a bounded queue to it that never waits (a full queue drops, and counts),
//! the node's counts, and its stop. Dropping it stops the thread and waits for it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::time::Duration;

use super::Outgoing;
use crate::pilot::OperatorCommand;
use crate::runtime::operator::OperatorHandle;

/// The outgoing queue's length (about 3 s of odometry at 100 Hz).
const QUEUE: usize = 512;

/// What a node counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct NodeCounts {
    /// Messages published.
    pub published: u64,
    /// Messages the queue was too full to take (the node behind), or the network would
    /// not send.
    pub dropped: u64,
    /// Commands taken.
    pub received: u64,
    /// Messages refused (not of the type, not finite, another frame, too big, too fast).
    pub refused: u64,
}

/// The counts as the node's thread keeps them.
#[derive(Default)]
pub struct Counters {
    /// Messages published.
    pub published: AtomicU64,
    /// Messages dropped.
    pub dropped: AtomicU64,
    /// Commands taken.
    pub received: AtomicU64,
    /// Messages refused.
    pub refused: AtomicU64,
}

impl Counters {
    /// Counts `c` (`&self.published`, ...) one more.
    pub fn add(c: &AtomicU64) {
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// Hands a command that came in to the operator's channel, or refuses it (counted, with
    /// why on the status).
    pub fn deliver(&self, op: Option<&OperatorHandle>, command: Result<OperatorCommand, String>) {
        match command {
            Ok(command) => {
                Self::add(&self.received);
                if let Some(op) = op {
                    op.send(command);
                }
            }
            Err(why) => {
                Self::add(&self.refused);
                if let Some(op) = op {
                    op.refuse(why);
                }
            }
        }
    }
}

/// A node's loop on its thread, until `stop` or the loop's side is gone: each message on
/// `rx` goes to `publish` as it comes (waiting at most 5 ms for one), and after each wait
/// and whatever else had queued, `between` runs (commands taken, the status).
pub fn serve<N>(
    node: &mut N,
    rx: &Receiver<Outgoing>,
    stop: &AtomicBool,
    publish: impl Fn(&mut N, Outgoing),
    between: impl Fn(&mut N),
) {
    while !stop.load(Ordering::Acquire) {
        match rx.recv_timeout(Duration::from_millis(5)) {
            Ok(m) => publish(node, m),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        while let Ok(m) = rx.try_recv() {
            publish(node, m);
        }
        between(node);
    }
}

/// The queue to a node's thread.
pub struct Outbox {
    tx: SyncSender<Outgoing>,
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Outbox {
    /// Starts thread `name` running `node` with the queue's far end, the stop flag, and
    /// `counters`.
    pub fn spawn(
        name: &str,
        counters: Arc<Counters>,
        node: impl FnOnce(Receiver<Outgoing>, Arc<AtomicBool>) + Send + 'static,
    ) -> Result<Self, String> {
        let (tx, rx) = sync_channel(QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || node(rx, s))
            .map_err(|e| format!("the {name} thread: {e}"))?;
        Ok(Self {
            tx,
            stop,
            counters,
            thread: Some(thread),
        })
    }

    /// Hands `m` to the node; never waits (a full queue drops it, and counts).
    pub fn send(&self, m: Outgoing) {
        if self.tx.try_send(m).is_err() {
            Counters::add(&self.counters.dropped);
        }
    }

    /// The counts so far.
    pub fn counts(&self) -> NodeCounts {
        let c = &self.counters;
        NodeCounts {
            published: c.published.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
            received: c.received.load(Ordering::Relaxed),
            refused: c.refused.load(Ordering::Relaxed),
        }
    }
}

impl Drop for Outbox {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
