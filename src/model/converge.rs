//! The Convergence panel's model: `envscope converge` for the current scene and map (CPU
//! tracer): a MIS reference rendered in two halves (its own noise reported), then 1, 2, 4, ...
//! spp per strategy while the next doubling fits the budget and one render sized to the
//! budget; the rows as CSV.

use super::jobs::{JobError, JobProgress, Scaled};
use crate::image::HdrImage;
use crate::progress::Progress;
use crate::scene::Scene;
use crate::trace::converge::{converge, render_reference_with, ConvergeOptions, ConvergeReport};
use crate::trace::render::{LightCache, LightStrategy, TraceOptions};
use crate::trace::sampler::SamplerKind;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Study options (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ConvergeSettings {
    pub strategies: Vec<LightStrategy>,
    /// Samplers each strategy runs with.
    pub samplers: Vec<SamplerKind>,
    /// Budget per strategy and sampler, seconds.
    pub budget_seconds: f64,
    pub reference_spp: u32,
    pub seed: u64,
}

impl Default for ConvergeSettings {
    fn default() -> Self {
        ConvergeSettings {
            strategies: LightStrategy::ALL.to_vec(),
            samplers: vec![SamplerKind::Independent],
            budget_seconds: 2.0,
            reference_spp: 512,
            seed: 1,
        }
    }
}

/// A finished study.
pub struct ConvergeResult {
    pub map_id: u64,
    pub scene_name: String,
    pub report: ConvergeReport,
}

/// The study so far, shared with the panel while its job runs.
pub type LiveStudy = Arc<std::sync::Mutex<Option<Arc<ConvergeResult>>>>;

/// Render the reference and run the study, keeping `live` up to date with the rows measured so
/// far.
pub fn run_converge(
    scene: &Scene,
    scene_name: String,
    map_id: u64,
    env: &Arc<HdrImage>,
    settings: &ConvergeSettings,
    progress: &JobProgress,
    live: &LiveStudy,
) -> Result<ConvergeResult, JobError> {
    if settings.strategies.is_empty() {
        return Err(JobError::failed("pick at least one strategy"));
    }
    if settings.samplers.is_empty() {
        return Err(JobError::failed("pick at least one sampler"));
    }
    let (env, note) = super::map::equirect_at_most(env, super::map::CONVERGE_MAX_WIDTH);
    let scene_name = match note {
        Some(note) => format!("{scene_name} (the map {note}; envscope converge reads it whole)"),
        None => scene_name,
    };
    let env = &env;
    progress.update(0.0, "reference");
    // The reference takes the first fifth of the bar.
    let trace = TraceOptions::default();
    // The reference's light (mis) is the one env, mis and ris trace with: built once.
    let mut lights = LightCache::default();
    let (reference, info) = render_reference_with(
        scene,
        env,
        TraceOptions { strategy: LightStrategy::Mis, ..trace },
        settings.reference_spp.max(2),
        settings.seed ^ 0x2EF,
        &Scaled { inner: progress, start: 0.0, span: 0.2 },
        &mut lights,
    )?;
    let opts = ConvergeOptions {
        strategies: settings.strategies.clone(),
        samplers: settings.samplers.clone(),
        max_seconds: settings.budget_seconds.max(0.01),
        seed: settings.seed,
        trace,
        max_spp: 1 << 16,
    };
    let publish = |report: &ConvergeReport| {
        let so_far = ConvergeResult { map_id, scene_name: scene_name.clone(), report: report.clone() };
        if let Ok(mut slot) = live.lock() {
            *slot = Some(Arc::new(so_far));
        }
    };
    let scaled = Scaled { inner: progress, start: 0.2, span: 0.8 };
    let report = converge(scene, env, &reference, info, &opts, &scaled, &mut lights, &publish)?;
    progress.update(1.0, "done");
    Ok(ConvergeResult { map_id, scene_name, report })
}

/// Write the rows as CSV.
pub fn write_csv(report: &ConvergeReport, path: &Path) -> Result<PathBuf, JobError> {
    crate::io::write_atomic(path, report.csv().as_bytes())?;
    Ok(path.to_path_buf())
}
