//! The Convergence panel's model: `envscope converge` for the current scene and map (CPU
//! tracer): a MIS reference rendered in two halves (its own noise reported), then 1, 2, 4, ...
//! spp per strategy while the next doubling fits the budget and one render sized to the
//! budget; the rows as CSV.

use super::jobs::{JobError, JobProgress};
use crate::image::HdrImage;
use crate::progress::{Part, Progress};
use crate::scene::Scene;
use crate::trace::converge::{converge, render_reference_with, ConvergeOptions, ConvergeReport, ReferenceInfo};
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

/// A study's reference with what it was rendered for: the next study of the same scene, map,
/// reference spp and seed (deterministic, so the same image) starts from it instead of paying
/// for it again (512 spp of the default scene take about 5 s on two cores). Changing the
/// strategies, samplers or budget keeps it.
pub struct KeptReference {
    map_id: u64,
    scene_key: String,
    spp: u32,
    seed: u64,
    image: Arc<HdrImage>,
    info: ReferenceInfo,
}

/// The last study's reference, shared between the panel and its jobs.
pub type ReferenceSlot = Arc<std::sync::Mutex<Option<Arc<KeptReference>>>>;

/// Render the reference (or take the one `kept` holds for the same scene, map, spp and seed)
/// and run the study, keeping `live` up to date with the rows measured so far.
#[allow(clippy::too_many_arguments)]
pub fn run_converge(
    scene: &Scene,
    scene_name: String,
    map_id: u64,
    env: &Arc<HdrImage>,
    settings: &ConvergeSettings,
    progress: &JobProgress,
    live: &LiveStudy,
    kept: &ReferenceSlot,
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
    let spp = settings.reference_spp.max(2);
    let scene_key = serde_json::to_string(scene).unwrap_or_default();
    let same =
        |k: &KeptReference| k.map_id == map_id && k.scene_key == scene_key && k.spp == spp && k.seed == settings.seed;
    let earlier = kept.lock().ok().and_then(|k| k.clone()).filter(|k| same(k));
    let (reference, info) = match earlier {
        Some(k) => {
            let mut info = k.info.clone();
            info.source = format!("{} for an earlier study (same scene, map, spp and seed)", info.source);
            (k.image.clone(), info)
        }
        None => {
            let (image, info) = render_reference_with(
                scene,
                env,
                TraceOptions { strategy: LightStrategy::Mis, ..trace },
                spp,
                settings.seed ^ 0x2EF,
                &Part { inner: progress, start: 0.0, span: 0.2 },
                &mut lights,
            )?;
            let image = Arc::new(image);
            if let Ok(mut slot) = kept.lock() {
                let k = KeptReference {
                    map_id,
                    scene_key,
                    spp,
                    seed: settings.seed,
                    image: image.clone(),
                    info: info.clone(),
                };
                *slot = Some(Arc::new(k));
            }
            (image, info)
        }
    };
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
    let scaled = Part { inner: progress, start: 0.2, span: 0.8 };
    let report = converge(scene, env, &reference, info, &opts, &scaled, &mut lights, &publish)?;
    progress.update(1.0, "done");
    Ok(ConvergeResult { map_id, scene_name, report })
}

/// Write the rows as CSV.
pub fn write_csv(report: &ConvergeReport, path: &Path) -> Result<PathBuf, JobError> {
    crate::io::write_atomic(path, report.csv().as_bytes())?;
    Ok(path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rerun with other strategies keeps the reference (the same image: its first rows equal
    /// those of a study that rendered it afresh); a new map, spp or seed renders it again.
    #[test]
    fn a_study_of_the_same_scene_map_spp_and_seed_keeps_the_reference() {
        let env = Arc::new(crate::image::HdrImage::from_fn(32, 16, |x, y| [0.2 + x as f32 * 0.1, 0.5, 0.1 * y as f32]));
        let mut scene = crate::model::preview::ScenePick::builtin("balls").current();
        scene.image.width = 16;
        scene.image.height = 12;
        let settings = ConvergeSettings {
            strategies: vec![LightStrategy::Mis],
            budget_seconds: 0.05,
            reference_spp: 8,
            ..Default::default()
        };
        let run = |s: &ConvergeSettings, map: u64, kept: &ReferenceSlot| {
            run_converge(&scene, "balls".into(), map, &env, s, &JobProgress::default(), &LiveStudy::default(), kept)
                .unwrap()
                .report
        };
        let kept = ReferenceSlot::default();
        let first = run(&settings, 1, &kept);
        assert_eq!(first.reference.source, "rendered");
        let bsdf = ConvergeSettings { strategies: vec![LightStrategy::Bsdf], ..settings.clone() };
        let again = run(&bsdf, 1, &kept);
        assert!(again.reference.source.contains("earlier study"), "{}", again.reference.source);
        assert_eq!(again.reference.noise_relmse, first.reference.noise_relmse);
        let fresh = run(&bsdf, 1, &ReferenceSlot::default());
        assert_eq!(fresh.reference.source, "rendered");
        assert_eq!((again.rows[0].spp, again.rows[0].relmse), (fresh.rows[0].spp, fresh.rows[0].relmse));
        for (s, map) in [
            (settings.clone(), 2),
            (ConvergeSettings { reference_spp: 16, ..settings.clone() }, 1),
            (ConvergeSettings { seed: 2, ..settings.clone() }, 1),
        ] {
            assert_eq!(run(&s, map, &kept).reference.source, "rendered", "{map} {} {}", s.reference_spp, s.seed);
        }
    }
}
