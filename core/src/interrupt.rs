//! Interrupts (SIGINT, SIGTERM) as a run sees them. Without a checkpoint to write, an
//! interrupt ends the process at once, removing temporary outputs (exit 130). With
//! `--checkpoint`, the first interrupt is a request: the engine finishes the step it is in,
//! writes the checkpoint and stops; a second interrupt ends the process at once.

use std::sync::atomic::{AtomicBool, Ordering::SeqCst};

static DEFER: AtomicBool = AtomicBool::new(false);
static REQUESTED: AtomicBool = AtomicBool::new(false);

/// From now on, let the run stop at a step's end (a checkpoint is to be written).
pub fn defer() {
    DEFER.store(true, SeqCst);
}

/// Called by the signal handler: whether the process should end now (no run is waiting to
/// stop at a step's end, or it was already asked once).
pub fn on_signal() -> bool {
    !DEFER.load(SeqCst) || REQUESTED.swap(true, SeqCst)
}

/// Whether an interrupt asks the run to stop at the end of this step.
pub fn requested() -> bool {
    REQUESTED.load(SeqCst)
}
