//! Background work for the app: a job runs on its own thread, reports progress, can be
//! cancelled, and hands back one result that the UI polls each frame.

use crate::progress::Progress;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Progress shared between a job and the UI.
#[derive(Default)]
pub struct JobProgress {
    fraction_bits: AtomicU64,
    stage: Mutex<String>,
    cancel: AtomicBool,
}

impl JobProgress {
    pub fn fraction(&self) -> f64 {
        f64::from_bits(self.fraction_bits.load(Ordering::Relaxed))
    }
    pub fn stage(&self) -> String {
        self.stage.lock().map(|s| s.clone()).unwrap_or_default()
    }
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

impl Progress for JobProgress {
    fn update(&self, fraction: f64, stage: &str) {
        self.fraction_bits.store(fraction.clamp(0.0, 1.0).to_bits(), Ordering::Relaxed);
        if let Ok(mut s) = self.stage.lock() {
            if s.as_str() != stage {
                *s = stage.to_string();
            }
        }
    }
    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// A running job producing `T`.
pub struct Job<T> {
    pub label: String,
    pub progress: Arc<JobProgress>,
    pub started: Instant,
    rx: Receiver<Result<T, String>>,
}

/// What polling a job found.
pub enum Poll<T> {
    Running,
    Done(Result<T, String>),
}

impl<T: Send + 'static> Job<T> {
    /// Start `work` on a new thread; `repaint` is called when it finishes so the UI wakes up.
    pub fn spawn(label: impl Into<String>, repaint: impl Fn() + Send + 'static, work: impl FnOnce(&JobProgress) -> Result<T, String> + Send + 'static) -> Job<T> {
        let (tx, rx) = channel();
        let progress = Arc::new(JobProgress::default());
        let p = progress.clone();
        let label = label.into();
        let name = label.clone();
        std::thread::Builder::new()
            .name(format!("envscope job: {name}"))
            .spawn(move || {
                // A panic inside the work becomes an error, never a dead UI.
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&p))).unwrap_or_else(|e| {
                    let why = e.downcast_ref::<String>().cloned().or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
                    Err(format!("{name} failed: {why}"))
                });
                let _ = tx.send(result);
                repaint();
            })
            .expect("spawn job thread");
        Job { label, progress, started: Instant::now(), rx }
    }

    pub fn poll(&self) -> Poll<T> {
        match self.rx.try_recv() {
            Ok(r) => Poll::Done(r),
            Err(TryRecvError::Empty) => Poll::Running,
            Err(TryRecvError::Disconnected) => Poll::Done(Err(format!("{}: worker thread ended without a result", self.label))),
        }
    }
}

/// The result of the job in `slot` if it has finished (the slot is then emptied).
pub fn take_finished<T: Send + 'static>(slot: &mut Option<Job<T>>) -> Option<Result<T, String>> {
    match slot.as_ref()?.poll() {
        Poll::Running => None,
        Poll::Done(r) => {
            *slot = None;
            Some(r)
        }
    }
}
