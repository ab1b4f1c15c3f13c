//! Progress reporting and cancellation for long work, implemented by the CLI's progress bar
//! (indicatif) and the app's background jobs ([`crate::model::jobs::JobProgress`]).

use std::sync::atomic::{AtomicBool, Ordering};

/// Receives progress and answers whether to stop.
pub trait Progress: Sync {
    /// `fraction` in `[0, 1]` of the whole job, with what is being done now.
    fn update(&self, fraction: f64, stage: &str);
    /// True when the job should stop as soon as it can.
    fn cancelled(&self) -> bool {
        false
    }
}

/// Progress that goes nowhere, with an optional cancel flag.
#[derive(Default)]
pub struct Silent {
    pub cancel: AtomicBool,
}

impl Progress for Silent {
    fn update(&self, _fraction: f64, _stage: &str) {}
    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// A part of a job: fraction `f` of the part is `start + span * f` of the whole, reported to
/// `inner` under the part's own stage names; cancellation is the whole job's. A `span` of 0
/// forwards only the cancellation (the part's own fractions would move the bar backwards).
pub struct Part<'a> {
    pub inner: &'a dyn Progress,
    pub start: f64,
    pub span: f64,
}

impl Progress for Part<'_> {
    fn update(&self, fraction: f64, stage: &str) {
        if self.span > 0.0 {
            self.inner.update(self.start + self.span * fraction.clamp(0.0, 1.0), stage);
        }
    }
    fn cancelled(&self) -> bool {
        self.inner.cancelled()
    }
}

/// Set once the user interrupts the process (the CLI's Ctrl-C handler): long work stops at its
/// next check and no output is written after it ([`crate::io::write_atomic`] refuses).
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Ask every long job of the process to stop and every pending write to be dropped.
pub fn interrupt() {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Whether [`interrupt`] was called.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::Relaxed)
}
