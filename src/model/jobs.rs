//! Background jobs: work on its own thread that reports progress, can be cancelled and hands
//! back one result.
//!
//! [`Jobs`] is the registry: it starts every job and lists the running ones (label, fraction,
//! stage, time left) for the status line, the progress bars, Cancel and "busy". The typed
//! [`Job`] handle it returns belongs to whoever asked for the work and is the only way to the
//! result; dropping the handle cancels the job and takes it off the registry, so work whose
//! result nobody will read stops.

use crate::progress::Progress;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::sync::{Arc, Mutex, Weak};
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

/// Why a job produced no result.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JobError {
    /// Someone asked it to stop (not a failure).
    #[error("cancelled")]
    Cancelled,
    #[error("{0}")]
    Failed(String),
}

impl JobError {
    pub fn failed(e: impl std::fmt::Display) -> JobError {
        JobError::Failed(e.to_string())
    }
}

impl From<crate::error::ErrorKind> for JobError {
    fn from(e: crate::error::ErrorKind) -> Self {
        match e {
            crate::error::ErrorKind::Cancelled(_) => JobError::Cancelled,
            other => JobError::failed(other),
        }
    }
}

impl From<crate::error::Error> for JobError {
    fn from(e: crate::error::Error) -> Self {
        match e.kind {
            crate::error::ErrorKind::Cancelled(_) => JobError::Cancelled,
            _ => JobError::failed(e),
        }
    }
}

/// What the registry knows of a job.
struct Entry {
    id: u64,
    label: String,
    progress: Arc<JobProgress>,
    started: Instant,
    /// Shown in [`Jobs::running`] (quiet jobs only count as busy).
    listed: bool,
}

/// A running job's line in the status bar.
#[derive(Clone, Debug, PartialEq)]
pub struct JobInfo {
    pub id: u64,
    pub label: String,
    pub fraction: f64,
    pub stage: String,
    pub seconds: f64,
    /// Seconds left at the rate so far (once there is a rate to go by).
    pub eta_seconds: Option<f64>,
}

/// The handle on a job producing `T`: its result, once, through [`Job::poll`].
pub struct Job<T> {
    entry: Arc<Entry>,
    rx: Receiver<Result<T, JobError>>,
}

impl<T> Job<T> {
    pub fn id(&self) -> u64 {
        self.entry.id
    }

    pub fn label(&self) -> &str {
        &self.entry.label
    }

    pub fn progress(&self) -> &JobProgress {
        &self.entry.progress
    }

    /// The result if the job has finished.
    pub fn poll(&self) -> Option<Result<T, JobError>> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                Some(Err(JobError::Failed(format!("{}: the worker thread ended without a result", self.entry.label))))
            }
        }
    }
}

impl<T> Drop for Job<T> {
    fn drop(&mut self) {
        // Nobody can read the result any more.
        self.entry.progress.cancel();
    }
}

/// The result of the job in `slot` if it has finished; the slot is then emptied (which takes
/// the job off the registry).
pub fn take_finished<T>(slot: &mut Option<Job<T>>) -> Option<Result<T, JobError>> {
    let result = slot.as_ref()?.poll()?;
    *slot = None;
    Some(result)
}

/// Every job started and not yet collected.
pub struct Jobs {
    entries: Vec<Weak<Entry>>,
    next_id: u64,
    repaint: Arc<dyn Fn() + Send + Sync>,
}

impl Default for Jobs {
    fn default() -> Self {
        Jobs::new(|| {})
    }
}

impl Jobs {
    /// A registry whose jobs call `repaint` when they finish (so the UI wakes up).
    pub fn new(repaint: impl Fn() + Send + Sync + 'static) -> Jobs {
        Jobs { entries: Vec::new(), next_id: 1, repaint: Arc::new(repaint) }
    }

    /// Start `work` on a new thread. A panic inside it becomes [`JobError::Failed`].
    pub fn spawn<T: Send + 'static>(
        &mut self,
        label: impl Into<String>,
        work: impl FnOnce(&JobProgress) -> Result<T, JobError> + Send + 'static,
    ) -> Job<T> {
        self.start(label.into(), true, work)
    }

    /// A job too short to be worth a progress bar (preparing a display image, a file dialog):
    /// it counts as busy but is not listed.
    pub fn spawn_quiet<T: Send + 'static>(
        &mut self,
        label: impl Into<String>,
        work: impl FnOnce(&JobProgress) -> Result<T, JobError> + Send + 'static,
    ) -> Job<T> {
        self.start(label.into(), false, work)
    }

    fn start<T: Send + 'static>(
        &mut self,
        label: String,
        listed: bool,
        work: impl FnOnce(&JobProgress) -> Result<T, JobError> + Send + 'static,
    ) -> Job<T> {
        self.entries.retain(|e| e.strong_count() > 0);
        let (tx, rx) = channel();
        let progress = Arc::new(JobProgress::default());
        let entry =
            Arc::new(Entry { id: self.next_id, label, progress: progress.clone(), started: Instant::now(), listed });
        self.next_id += 1;
        self.entries.push(Arc::downgrade(&entry));
        let name = entry.label.clone();
        let repaint = self.repaint.clone();
        std::thread::Builder::new()
            .name(format!("envscope job: {name}"))
            .spawn(move || {
                let result =
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&progress))).unwrap_or_else(|e| {
                        let why = e
                            .downcast_ref::<String>()
                            .cloned()
                            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                            .unwrap_or_default();
                        Err(JobError::Failed(format!("{name} failed: {why}")))
                    });
                let _ = tx.send(result);
                repaint();
            })
            .expect("spawn job thread");
        Job { entry, rx }
    }

    fn live(&self) -> impl Iterator<Item = Arc<Entry>> + '_ {
        self.entries.iter().filter_map(Weak::upgrade)
    }

    /// The listed jobs started and not yet collected, oldest first.
    pub fn running(&self) -> Vec<JobInfo> {
        self.live()
            .filter(|e| e.listed)
            .map(|e| {
                let fraction = e.progress.fraction();
                let seconds = e.started.elapsed().as_secs_f64();
                let eta_seconds = (fraction > 0.02 && seconds > 0.5).then(|| seconds * (1.0 - fraction) / fraction);
                JobInfo { id: e.id, label: e.label.clone(), fraction, stage: e.progress.stage(), seconds, eta_seconds }
            })
            .collect()
    }

    /// Whether any job is running (or finished and not yet collected).
    pub fn busy(&self) -> bool {
        self.live().next().is_some()
    }

    /// Ask job `id` to stop.
    pub fn cancel(&self, id: u64) {
        for e in self.live().filter(|e| e.id == id) {
            e.progress.cancel();
        }
    }

    /// Ask every job to stop.
    pub fn cancel_all(&self) {
        for e in self.live() {
            e.progress.cancel();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn wait<T>(job: &mut Option<Job<T>>) -> Result<T, JobError> {
        let t0 = Instant::now();
        loop {
            if let Some(r) = take_finished(job) {
                return r;
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "job did not finish");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn a_job_hands_back_its_result_once_and_leaves_the_registry() {
        let mut jobs = Jobs::default();
        let mut job = Some(jobs.spawn("sum", |_| Ok((1..=10).sum::<u32>())));
        assert!(jobs.busy(), "a started job is busy until collected");
        assert_eq!(wait(&mut job), Ok(55));
        assert!(job.is_none());
        assert!(!jobs.busy() && jobs.running().is_empty());
    }

    #[test]
    fn progress_and_stage_are_visible_while_it_runs() {
        let mut jobs = Jobs::default();
        let (go_tx, go_rx) = channel::<()>();
        let mut job = Some(jobs.spawn("staged", move |p| {
            p.update(0.25, "first quarter");
            go_rx.recv().ok();
            Ok(())
        }));
        let t0 = Instant::now();
        while jobs.running()[0].stage != "first quarter" {
            assert!(t0.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(1));
        }
        let info = &jobs.running()[0];
        assert_eq!((info.label.as_str(), info.fraction), ("staged", 0.25));
        go_tx.send(()).unwrap();
        assert_eq!(wait(&mut job), Ok(()));
    }

    #[test]
    fn cancel_reaches_the_work_and_cancel_all_reaches_every_job() {
        let mut jobs = Jobs::default();
        let spin = |p: &JobProgress| {
            while !p.cancelled() {
                std::thread::sleep(Duration::from_millis(1));
            }
            Err::<(), _>(JobError::Cancelled)
        };
        let mut a = Some(jobs.spawn("a", spin));
        let mut b = Some(jobs.spawn("b", spin));
        let ids: Vec<u64> = jobs.running().iter().map(|j| j.id).collect();
        assert_eq!(ids.len(), 2);
        assert_ne!(ids[0], ids[1], "ids are unique");
        jobs.cancel(ids[0]);
        assert_eq!(wait(&mut a), Err(JobError::Cancelled));
        assert!(b.as_ref().unwrap().poll().is_none(), "cancelling one job leaves the other running");
        assert_eq!(jobs.running().len(), 1);
        jobs.cancel_all();
        assert_eq!(wait(&mut b), Err(JobError::Cancelled));
        assert!(!jobs.busy());
    }

    #[test]
    fn dropping_the_handle_cancels_the_work_and_unlists_it() {
        let mut jobs = Jobs::default();
        let (seen_tx, seen_rx) = channel();
        let job = jobs.spawn("orphan", move |p| {
            while !p.cancelled() {
                std::thread::sleep(Duration::from_millis(1));
            }
            seen_tx.send(()).ok();
            Ok(())
        });
        assert!(jobs.busy());
        drop(job);
        assert!(!jobs.busy(), "a dropped job is off the registry at once");
        seen_rx.recv_timeout(Duration::from_secs(10)).expect("the work saw the cancel");
    }

    #[test]
    fn quiet_jobs_count_as_busy_without_a_progress_bar() {
        let mut jobs = Jobs::default();
        let (go_tx, go_rx) = channel::<()>();
        let mut job = Some(jobs.spawn_quiet("display", move |_| {
            go_rx.recv().ok();
            Ok(1)
        }));
        assert!(jobs.busy() && jobs.running().is_empty());
        go_tx.send(()).unwrap();
        assert_eq!(wait(&mut job), Ok(1));
        assert!(!jobs.busy());
    }

    #[test]
    fn a_panic_becomes_an_error_naming_the_job() {
        let mut jobs = Jobs::default();
        let mut job: Option<Job<()>> = Some(jobs.spawn("doomed", |_| panic!("out of cheese")));
        match wait(&mut job) {
            Err(JobError::Failed(why)) => assert!(why.contains("doomed") && why.contains("out of cheese"), "{why}"),
            other => panic!("expected a failure, got {other:?}"),
        }
    }

    #[test]
    fn errors_convert_and_cancellation_stays_cancellation() {
        use crate::error::ErrorKind;
        assert_eq!(JobError::from(ErrorKind::Cancelled("bake")), JobError::Cancelled);
        assert_eq!(
            JobError::from(crate::error::Error::new("x.exr", ErrorKind::Truncated("at byte 9".into()))),
            JobError::Failed("x.exr: truncated: at byte 9".into())
        );
    }

    #[test]
    fn the_time_left_follows_the_rate() {
        let mut jobs = Jobs::default();
        let (go_tx, go_rx) = channel::<()>();
        let mut job = Some(jobs.spawn("slow", move |p| {
            p.update(0.5, "half");
            go_rx.recv().ok();
            Ok(())
        }));
        std::thread::sleep(Duration::from_millis(600));
        let info = jobs.running().remove(0);
        let eta = info.eta_seconds.expect("a rate after half the work");
        // Half done after `seconds`: as long again to go.
        assert!((eta - info.seconds).abs() < 0.05 * info.seconds, "{info:?}");
        go_tx.send(()).unwrap();
        wait(&mut job).unwrap();
    }
}
