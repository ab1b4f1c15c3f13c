//! Error against run time: render each strategy at 1, 2, 4, ... samples per pixel (independent
//! seeds) until the time budget, score every render against a reference, and finish with one
//! render sized to take the whole budget, so strategies are compared at equal time.
//!
//! A rendered reference is two independent halves; their difference estimates the
//! reference's own noise (`E[(a - b)^2] / 4` is the variance of their mean), which is
//! reported as the floor below which a strategy's relMSE means nothing.

use super::compare::{compare, RELMSE_EPSILON};
use super::render::{LightCache, LightStrategy, PlanNote, TraceOptions, Tracer};
use super::sampler::SamplerKind;
use crate::error::ErrorKind;
use crate::image::HdrImage;
use crate::progress::Progress;
use crate::scene::Scene;
use serde::Serialize;

/// Settings of a convergence run.
#[derive(Clone, Debug)]
pub struct ConvergeOptions {
    pub strategies: Vec<LightStrategy>,
    /// Samplers each strategy runs with (empty: `trace.sampler` only).
    pub samplers: Vec<SamplerKind>,
    /// Time budget per strategy and sampler, seconds.
    pub max_seconds: f64,
    pub seed: u64,
    pub trace: TraceOptions,
    /// Upper bound on spp of one render.
    pub max_spp: u32,
}

/// One render scored against the reference.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub strategy: LightStrategy,
    pub sampler: SamplerKind,
    pub spp: u32,
    pub seconds: f64,
    pub rmse: f64,
    pub relmse: f64,
    /// `1 / (relmse x seconds)`.
    pub efficiency: f64,
    /// The render sized to take the whole budget.
    pub at_budget: bool,
}

/// Where the reference came from.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceInfo {
    pub source: String,
    pub spp: Option<u32>,
    pub seconds: Option<f64>,
    pub strategy: Option<LightStrategy>,
    /// relMSE of the rendered reference itself, estimated from its two halves.
    pub noise_relmse: Option<f64>,
}

/// Per-strategy summary.
#[derive(Clone, Debug, Serialize)]
pub struct StrategySummary {
    pub strategy: LightStrategy,
    pub sampler: SamplerKind,
    /// Building the light sampler and the rest of the setup (not in the rows' seconds).
    pub setup_seconds: f64,
    pub samples_per_second: f64,
    /// relMSE of the render that took the budget.
    pub relmse_at_budget: f64,
    pub seconds_at_budget: f64,
    pub notes: Vec<PlanNote>,
}

/// The whole report (`converge --out`).
#[derive(Clone, Debug, Serialize)]
pub struct ConvergeReport {
    pub max_seconds: f64,
    pub relmse_epsilon: f64,
    pub reference: ReferenceInfo,
    pub rows: Vec<Row>,
    pub strategies: Vec<StrategySummary>,
}

/// SplitMix64 finaliser: independent seeds from (seed, strategy, render index).
pub fn mix_seed(seed: u64, a: u64, b: u64) -> u64 {
    let mut z = seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Render a reference at `spp` (two halves of `spp / 2`) with `options`.
pub fn render_reference(
    scene: &Scene,
    env: &HdrImage,
    options: TraceOptions,
    spp: u32,
    seed: u64,
    progress: &dyn Progress,
) -> Result<(HdrImage, ReferenceInfo), ErrorKind> {
    render_reference_with(scene, env, options, spp, seed, progress, &mut LightCache::default())
}

/// [`render_reference`] with its tracer's light from `lights` (shared with a study's tracers).
pub fn render_reference_with(
    scene: &Scene,
    env: &HdrImage,
    options: TraceOptions,
    spp: u32,
    seed: u64,
    progress: &dyn Progress,
    lights: &mut LightCache,
) -> Result<(HdrImage, ReferenceInfo), ErrorKind> {
    let tracer = Tracer::with_lights(scene, env, options, lights);
    let half = (spp / 2).max(1);
    let a = tracer.render(
        half,
        mix_seed(seed, 0xA11CE, 1),
        &crate::progress::Part { inner: progress, start: 0.0, span: 0.5 },
    )?;
    let b = tracer.render(
        half,
        mix_seed(seed, 0xA11CE, 2),
        &crate::progress::Part { inner: progress, start: 0.5, span: 0.5 },
    )?;
    let mean = HdrImage::from_fn(a.image.width(), a.image.height(), |x, y| {
        let (p, q) = (a.image.get(x, y), b.image.get(x, y));
        [0, 1, 2].map(|k| 0.5 * (p[k] + q[k]))
    });
    let mut noise = 0.0f64;
    for ((p, q), m) in a.image.pixels().iter().zip(b.image.pixels()).zip(mean.pixels()) {
        for k in 0..3 {
            let d = (p[k] - q[k]) as f64;
            noise += d * d / 4.0 / ((m[k] as f64).powi(2) + RELMSE_EPSILON);
        }
    }
    noise /= (mean.pixels().len() * 3).max(1) as f64;
    let info = ReferenceInfo {
        source: "rendered".into(),
        spp: Some(half * 2),
        seconds: Some(a.seconds + b.seconds),
        strategy: Some(options.strategy),
        noise_relmse: Some(noise),
    };
    Ok((mean, info))
}

/// Run the convergence study against `reference`, the tracers' lights from `lights` (each
/// light sampler's tables built once for the map, shared with the reference's tracer when it
/// came from there too), giving `on_update` the report so far after every row (the Convergence
/// panel draws the curves as they are measured).
#[allow(clippy::too_many_arguments)]
pub fn converge(
    scene: &Scene,
    env: &HdrImage,
    reference: &HdrImage,
    reference_info: ReferenceInfo,
    opts: &ConvergeOptions,
    progress: &dyn Progress,
    lights: &mut LightCache,
    on_update: &dyn Fn(&ConvergeReport),
) -> Result<ConvergeReport, ErrorKind> {
    let samplers = if opts.samplers.is_empty() { vec![opts.trace.sampler] } else { opts.samplers.clone() };
    let runs: Vec<(LightStrategy, SamplerKind)> =
        opts.strategies.iter().flat_map(|&st| samplers.iter().map(move |&sa| (st, sa))).collect();
    let n = runs.len().max(1) as f64;
    // Rows and summary of each run, in the order asked for (the report's order).
    let mut run_rows: Vec<Vec<Row>> = vec![Vec::new(); runs.len()];
    let mut run_summaries: Vec<Option<StrategySummary>> = vec![None; runs.len()];
    let report_of = |run_rows: &[Vec<Row>], run_summaries: &[Option<StrategySummary>]| ConvergeReport {
        max_seconds: opts.max_seconds,
        relmse_epsilon: RELMSE_EPSILON,
        reference: reference_info.clone(),
        rows: run_rows.concat(),
        strategies: run_summaries.iter().flatten().cloned().collect(),
    };
    // Runs drawing from the same light sampler go one after the other, those of the sampler
    // `lights` holds (the reference's, when it was rendered with it) first, so that each
    // sampler's tables are built once while `lights` holds one light at a time. Seeds stay
    // those of the order asked for.
    let held = lights.held_sampler();
    let first_with = |sampler| runs.iter().position(|r| r.0.light_sampler() == sampler).unwrap_or(0);
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by_key(|&i| {
        let sampler = runs[i].0.light_sampler();
        if held == Some(sampler) {
            0
        } else {
            1 + first_with(sampler)
        }
    });
    for (done, &si) in order.iter().enumerate() {
        let (strategy, sampler) = runs[si];
        let label = run_label(strategy, sampler);
        let tracer = Tracer::with_lights(scene, env, TraceOptions { strategy, sampler, ..opts.trace }, lights);
        if tracer.size() != (reference.width(), reference.height()) {
            return Err(ErrorKind::Invalid(format!(
                "reference is {}x{} but the scene renders {}x{}",
                reference.width(),
                reference.height(),
                tracer.size().0,
                tracer.size().1
            )));
        }
        let mut spp = 1u32;
        let mut k = 0u64;
        // Seconds of this run's doubling renders so far: the bar follows their sum, which only
        // grows (one render can take less time than the one before it).
        let mut doubling_seconds = 0.0;
        let score = |render: &super::render::Render, at_budget: bool| -> Result<Row, ErrorKind> {
            let e = compare(&render.image, reference)?;
            Ok(Row {
                strategy,
                sampler,
                spp: render.spp,
                seconds: render.seconds,
                rmse: e.rmse,
                relmse: e.relmse,
                efficiency: 1.0 / (e.relmse * render.seconds).max(1e-300),
                at_budget,
            })
        };
        let (last_spp, last_seconds) = loop {
            // The doubling renders are short: the bar moves after each, not within.
            let quiet = crate::progress::Part { inner: progress, start: 0.0, span: 0.0 };
            let r = tracer.render(spp, mix_seed(opts.seed, si as u64 + 1, k), &quiet)?;
            k += 1;
            doubling_seconds += r.seconds;
            run_rows[si].push(score(&r, false)?);
            on_update(&report_of(&run_rows, &run_summaries));
            progress.update(
                (done as f64 + (doubling_seconds / (2.0 * opts.max_seconds)).min(0.5)) / n,
                &format!("{label}: {spp} spp"),
            );
            if spp >= opts.max_spp || r.seconds * 2.0 > opts.max_seconds {
                break (spp, r.seconds);
            }
            spp *= 2;
        };
        // One render sized to take the budget, from the throughput just measured.
        let rate = last_spp as f64 / last_seconds.max(1e-9);
        let budget_spp = ((rate * opts.max_seconds) as u64).clamp(1, opts.max_spp as u64) as u32;
        let (relmse_at_budget, seconds_at_budget, sps) = if budget_spp > last_spp {
            // The render sized to the budget: the second half of this run's share of the bar.
            let part = crate::progress::Part { inner: progress, start: (done as f64 + 0.5) / n, span: 0.5 / n };
            let r = tracer.render(budget_spp, mix_seed(opts.seed, si as u64 + 1, k), &part)?;
            let row = score(&r, true)?;
            let out = (row.relmse, row.seconds, r.samples_per_second);
            run_rows[si].push(row);
            out
        } else {
            let last = run_rows[si].last_mut().expect("a row");
            last.at_budget = true;
            let (w, h) = tracer.size();
            (last.relmse, last.seconds, (w * h) as f64 * last_spp as f64 / last.seconds.max(1e-9))
        };
        progress.update((done as f64 + 1.0) / n, &format!("{label} done"));
        run_summaries[si] = Some(StrategySummary {
            strategy,
            sampler,
            setup_seconds: tracer.setup_seconds(),
            samples_per_second: sps,
            relmse_at_budget,
            seconds_at_budget,
            notes: tracer.notes().to_vec(),
        });
        on_update(&report_of(&run_rows, &run_summaries));
    }
    Ok(report_of(&run_rows, &run_summaries))
}

/// A run's name in tables, plots and progress: the strategy's, with `+sobol` under the
/// Sobol' sampler (the independent sampler is the default and carries no suffix).
pub fn run_label(strategy: LightStrategy, sampler: SamplerKind) -> String {
    match sampler {
        SamplerKind::Independent => strategy.name().to_string(),
        other => format!("{}+{}", strategy.name(), other.name()),
    }
}

impl StrategySummary {
    /// `1 / (relMSE x seconds)` of the render that took the budget.
    pub fn efficiency(&self) -> f64 {
        1.0 / (self.relmse_at_budget * self.seconds_at_budget).max(1e-300)
    }
}

impl ConvergeReport {
    /// Rows as CSV: `strategy,sampler,spp,seconds,rmse,relmse,efficiency,at_budget`.
    pub fn csv(&self) -> String {
        let mut s = String::from("strategy,sampler,spp,seconds,rmse,relmse,efficiency,at_budget\n");
        for r in &self.rows {
            s.push_str(&format!(
                "{},{},{},{:.6},{:.6e},{:.6e},{:.6e},{}\n",
                r.strategy, r.sampler, r.spp, r.seconds, r.rmse, r.relmse, r.efficiency, r.at_budget
            ));
        }
        s
    }

    /// One plot series (seconds, relMSE) per strategy and sampler ([`run_label`]).
    pub fn series(&self) -> Vec<crate::plot::Series> {
        let mut out: Vec<crate::plot::Series> = Vec::new();
        for r in &self.rows {
            let name = run_label(r.strategy, r.sampler);
            match out.iter_mut().find(|s| s.name == name) {
                Some(s) => s.points.push((r.seconds, r.relmse)),
                None => out.push(crate::plot::Series { name, points: vec![(r.seconds, r.relmse)] }),
            }
        }
        for s in &mut out {
            s.points.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        out
    }
}
