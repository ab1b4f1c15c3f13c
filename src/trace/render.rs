//! The reference path tracer: camera paths with next-event estimation and multiple importance
//! sampling, environment light only, light-traced caustics beside them, and the split-sum
//! shading of the same scene.
//!
//! Conventions: `max_depth` counts path segments including the camera ray (1: only what the
//! camera sees directly). Pixel `(x, y)` covers `[x, x+1) x [y, y+1)` with `y = 0` the top row;
//! the box filter jitters uniformly inside it. Each pixel draws from its own random stream
//! (`rng_for(seed, pixel index)`), so a render depends on the seed only, not on the thread
//! count or the order tiles finish in.
//!
//! Strategies (see [`LightStrategy`]): `bsdf` finds the environment only by BSDF sampling;
//! `env` and `uniform` only by light sampling (next-event estimation; BSDF sampling then only
//! extends the path); `mis` and `mis-compensated` do both and weight them with the power
//! heuristic; `ris` does both too, its light sample resampled from [`RIS_CANDIDATES`] env
//! draws by their unshadowed contribution (the weights use the env density, see
//! [`Tracer::ris_light_sample`]). Delta lobes (mirrors) skip light sampling and take the environment they hit
//! with weight 1 under every strategy. The scene's sun lights ([`super::sun`]) follow the same
//! rule with their own sampler (one shadow ray per sun): `bsdf` finds them only by escaping
//! rays, `env` and `uniform` only by sampling the suns, `mis`, `mis-compensated` and `ris`
//! both, each sun with the power heuristic on its own pdf.
//!
//! Light samples come from a per-tile [`LightPool`]: each is a draw from the env sampler,
//! read from a cache-resident table; a tile runs pass by pass (every pixel `POOL_PASS_SPP`
//! samples, then the next pass). Under the independent sampler the pool is drawn again every
//! pass; under the Sobol' sampler ([`super::sampler`]) it is a Sobol' net drawn again when
//! its samples are used up, each pixel walking a block of it.
//!
//! A render traces a tile's sample as a wavefront ([`Tracer::radiance_batch`]): every live
//! path's ray is intersected in one loop, the escaped rays' environment lookups are prepared
//! (texel positions, cache lines asked for) and finished in the next, and the other paths
//! shade and scatter in a third; pools are drawn in the same staged way
//! ([`EnvLight::sample_many`]). Each pixel still draws from its own sampler in path order, so
//! the image is bit for bit the one [`Tracer::radiance_with`] gives path by path.
//!
//! Adaptive sampling ([`TraceOptions::adaptive`], on by default, from [`ADAPTIVE_MIN_SPP`]):
//! a render first takes a pilot of `spp / 8` samples in every pixel, estimates each pixel's
//! relative variance per sample (`var / (mean^2 + 1e-2)`, the relMSE the comparisons use) and
//! cost per sample (`2 segments - 1`: the camera ray, then an intersection and about one
//! shadow ray per later segment), and spreads the rest of the budget (the even render's cost)
//! in proportion to `sqrt(variance / cost)`, both averaged over 9x9 pixels, which minimises
//! the summed relative variance at that cost ([`allocate_samples`]). A pixel is then
//! `pilot mean / 8 + rest mean * 7 / 8`: fixed weights, because the rest's count depends on
//! the pilot and the rest's samples do not (an estimate that weighs the two by their counts
//! would favour pilots that came out low). The pilot and the rest draw each pixel's samples
//! in order from its own sampler, so an adaptive render too depends on the seed only.
//!
//! Caustics ([`TraceOptions::caustics`], on by default under `mis`; [`super::caustics`]):
//! after the camera paths a render traces light paths from the environment off the glossy and
//! mirror spheres onto diffuse surfaces and splats their camera connections. Camera paths of
//! the same family (a diffuse first hit, then a caster, then the environment) weigh their
//! light sample and their BSDF-sampled escape at the caster by the power heuristic over all
//! three strategies (`Prev::SampledCaustic`, `Prev::DeltaCaustic`), the light paths their
//! splats by the same densities, so the sum is unbiased. [`Tracer::radiance_with`] and the
//! drafts trace camera paths alone (two-strategy weights), as a render without caustics does.

use super::caustics::{self, CausticPlan};
use super::env::{EnvFilter, EnvLight, LightSample};
use super::geometry::{offset_origin, Geometry, Hit, Ray};
use super::material::{power_heuristic, Bsdf};
use super::sampler::{sobol_owen_2d, PathSampler, SamplerKind, Slot};
use super::split_sum::SplitSum;
use super::sun::SunLights;
use crate::brdf::ggx::Masking;
use crate::error::ErrorKind;
use crate::image::HdrImage;
use crate::progress::Progress;
use crate::sampling::bilinear::PreparedLookup;
use crate::sampling::warp::frame;
use crate::sampling::{next_2d, Strategy};
use crate::scene::{FovAxis, Scene};
use glam::{DVec3, Vec3};
use rand::Rng;
use rand_pcg::Pcg32;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// How the integrator finds the environment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LightStrategy {
    /// BSDF sampling only; the environment is found when a path escapes.
    Bsdf,
    /// Light sampling only, from the map's luminance (`env` sampler).
    Env,
    /// Light sampling only, uniform over the sphere.
    Uniform,
    /// BSDF and `env` light sampling, power heuristic.
    #[default]
    Mis,
    /// BSDF and compensated (`env-compensated`) light sampling, power heuristic.
    MisCompensated,
    /// BSDF sampling and resampled light sampling (RIS, Talbot et al. 2005): draw
    /// [`RIS_CANDIDATES`] directions from the `env` sampler, keep one with probability
    /// proportional to its unshadowed `f cos L / p`, trace one shadow ray; combined with BSDF
    /// sampling by the power heuristic on the `env` density.
    Ris,
}

/// Candidates per shading point of the `ris` strategy. 4, not 8: on every shipped scene under
/// the three shared HDRIs (Sobol' sampler, 8 seeds x 64 spp) 8 candidates lowered relMSE by
/// 1.01-1.19x and cost 1.20-1.40x the time, so 4 gives 1.14-1.32x more per second.
pub const RIS_CANDIDATES: usize = 4;

impl LightStrategy {
    pub const ALL: [LightStrategy; 6] = [
        LightStrategy::Bsdf,
        LightStrategy::Env,
        LightStrategy::Uniform,
        LightStrategy::Mis,
        LightStrategy::MisCompensated,
        LightStrategy::Ris,
    ];

    pub fn name(self) -> &'static str {
        match self {
            LightStrategy::Bsdf => "bsdf",
            LightStrategy::Env => "env",
            LightStrategy::Uniform => "uniform",
            LightStrategy::Mis => "mis",
            LightStrategy::MisCompensated => "mis-compensated",
            LightStrategy::Ris => "ris",
        }
    }

    /// The light sampler this strategy draws from, if any.
    pub fn light_sampler(self) -> Option<Strategy> {
        match self {
            LightStrategy::Bsdf => None,
            LightStrategy::Env | LightStrategy::Mis | LightStrategy::Ris => Some(Strategy::Env),
            LightStrategy::Uniform => Some(Strategy::Uniform),
            LightStrategy::MisCompensated => Some(Strategy::EnvCompensated),
        }
    }

    pub fn is_mis(self) -> bool {
        matches!(self, LightStrategy::Mis | LightStrategy::MisCompensated | LightStrategy::Ris)
    }
}

impl fmt::Display for LightStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for LightStrategy {
    type Err = crate::error::UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LightStrategy::ALL.into_iter().find(|x| x.name() == s).ok_or_else(|| crate::error::UnknownName {
            what: "strategy",
            given: s.into(),
            expected: "bsdf, env, uniform, mis, mis-compensated or ris".into(),
        })
    }
}

/// Tracer settings shared by the CLI, the app and the tests.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TraceOptions {
    pub strategy: LightStrategy,
    pub env_filter: EnvFilter,
    pub masking: Masking,
    /// Where the paths' random numbers come from ([`super::sampler`]).
    pub sampler: SamplerKind,
    /// Whether a render of at least [`ADAPTIVE_MIN_SPP`] spreads its samples over the pixels
    /// by their estimated relative error (see [`Tracer::render`]) instead of evenly.
    pub adaptive: bool,
    /// Whether renders add light-traced caustics ([`super::caustics`]) where the plan finds
    /// casters (the `mis` strategy only).
    pub caustics: bool,
}

impl Default for TraceOptions {
    fn default() -> TraceOptions {
        TraceOptions {
            strategy: LightStrategy::default(),
            env_filter: EnvFilter::default(),
            masking: Masking::default(),
            sampler: SamplerKind::default(),
            adaptive: true,
            caustics: true,
        }
    }
}

/// A pinhole camera.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub origin: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    /// Half-extent of the image plane at distance 1, along x and y.
    pub half_x: f32,
    pub half_y: f32,
    pub width: f32,
    pub height: f32,
}

impl Camera {
    pub fn from_scene(scene: &Scene) -> Camera {
        let c = &scene.camera;
        let origin = Vec3::from(c.position);
        let forward = (Vec3::from(c.target) - origin).normalize();
        // A degenerate `up` (parallel to the view) falls back to any perpendicular axis.
        let right = forward.cross(Vec3::from(c.up)).try_normalize().unwrap_or_else(|| forward.any_orthonormal_vector());
        let up = right.cross(forward);
        let (w, h) = (scene.image.width as f32, scene.image.height as f32);
        let t = (c.fov.to_radians() * 0.5).tan();
        let (half_x, half_y) = match c.fov_axis {
            FovAxis::Y => (t * w / h, t),
            FovAxis::X => (t, t * h / w),
        };
        Camera { origin, forward, right, up, half_x, half_y, width: w, height: h }
    }

    /// The ray through image position `(px, py)` in pixels (`y` down).
    /// Mirror: `fn camera_dir` in shaders/common.wgsl.
    #[inline]
    pub fn ray(&self, px: f32, py: f32) -> Ray {
        let sx = (2.0 * px / self.width - 1.0) * self.half_x;
        let sy = (1.0 - 2.0 * py / self.height) * self.half_y;
        Ray { origin: self.origin, dir: (self.forward + sx * self.right + sy * self.up).normalize() }
    }
}

/// One line of what a render uses and leaves out, and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanNote {
    pub component: String,
    pub used: bool,
    pub reason: String,
}

/// A finished render.
#[derive(Clone, Debug)]
pub struct Render {
    pub image: HdrImage,
    pub spp: u32,
    pub seconds: f64,
    /// Camera paths per second.
    pub samples_per_second: f64,
    /// Path samples that came out NaN or infinite and were dropped (expected 0).
    pub non_finite_samples: u64,
    /// How an adaptive render spread its samples; `None` where every pixel took `spp`.
    pub samples_per_pixel: Option<SampleSpread>,
    /// Caustic light paths traced (0 where the plan has no light tracing).
    pub light_paths: u64,
}

/// The samples per pixel of an adaptive render: the pilot every pixel took, and the fewest
/// and most any pixel took in all (the render's `spp` is what an even render of the same
/// cost gives every pixel).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct SampleSpread {
    pub pilot: u32,
    pub min: u32,
    pub max: u32,
}

impl Render {
    /// Mean over pixels and channels.
    pub fn mean(&self) -> f64 {
        let m = self.mean_rgb();
        (m[0] + m[1] + m[2]) / 3.0
    }

    pub fn mean_rgb(&self) -> [f64; 3] {
        let mut s = [0.0f64; 3];
        for p in self.image.pixels() {
            for k in 0..3 {
                s[k] += p[k] as f64;
            }
        }
        let n = self.image.pixels().len().max(1) as f64;
        s.map(|v| v / n)
    }
}

/// Where the previous segment came from, for the weight of the environment it finds.
#[derive(Clone, Copy)]
enum Prev {
    Camera,
    Delta,
    Sampled(f32),
    /// Off a caster's mirror at a caustic path's second vertex: the light tracer's factor
    /// ([`caustics::light_tracing_factor`]) for the weight of the environment found.
    DeltaCaustic(f32),
    /// Off a caster's glossy lobe there: the BSDF density and the light tracer's factor.
    SampledCaustic(f32, f32),
}

/// One path between its segments: the ray of segment `segment` (1: the camera ray), what the
/// path carries and what it has gathered so far.
#[derive(Clone, Copy)]
struct PathState {
    ray: Ray,
    throughput: Vec3,
    sum: Vec3,
    prev: Prev,
    segment: u32,
    /// Light paths per spp of the render's caustic light tracing (0: none).
    paths_per_spp: f32,
    /// Where the camera ray's first hit was diffuse and light tracing is on: the camera's area
    /// density there ([`caustics::camera_area_density`]); else 0.
    camera_density: f32,
}

impl PathState {
    fn new(camera_ray: Ray, paths_per_spp: f32) -> PathState {
        PathState {
            ray: camera_ray,
            throughput: Vec3::ONE,
            sum: Vec3::ZERO,
            prev: Prev::Camera,
            segment: 1,
            paths_per_spp,
            camera_density: 0.0,
        }
    }
}

/// A scene and environment prepared for rendering with one strategy.
pub struct Tracer {
    camera: Camera,
    geometry: Geometry,
    bsdfs: Vec<Bsdf>,
    light: std::sync::Arc<EnvLight>,
    suns: SunLights,
    max_depth: u32,
    hide_env: bool,
    /// Casters and the light paths' disk, where renders light-trace caustics.
    caustics: Option<CausticPlan>,
    env_scale: f32,
    options: TraceOptions,
    width: usize,
    height: usize,
    notes: Vec<PlanNote>,
    setup_seconds: f64,
}

/// The random stream of pixel `index` for a render with `seed`. The seed goes through
/// SplitMix64 first: PCG states that differ by a small integer (seeds 1, 2, 3, ... of a
/// convergence run) give correlated sequences.
pub fn pixel_rng(seed: u64, index: u64) -> Pcg32 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Pcg32::new(z ^ (z >> 31), index)
}

/// The light sampler a render needs: the strategy's, unless no surface is shaded
/// (`max_depth` 1 or no objects) or every material is a delta lobe; otherwise why none is
/// needed. (A black map is recognised when the light is built.) Shared by the CPU and GPU
/// tracers.
pub fn light_plan(scene: &Scene, bsdfs: &[Bsdf], strategy: LightStrategy) -> Result<Strategy, &'static str> {
    let sampler = strategy.light_sampler().ok_or("the bsdf strategy samples no light")?;
    if scene.max_depth < 2 || bsdfs.is_empty() {
        return Err("no surface is shaded (max_depth 1 or no objects)");
    }
    if bsdfs.iter().all(Bsdf::is_delta) {
        return Err("every material is a mirror: delta lobes skip light sampling");
    }
    Ok(sampler)
}

/// The plan line for the scene's sun lights (CPU and GPU alike).
pub fn sun_note(scene: &Scene, suns: &SunLights, bsdfs: &[Bsdf], strategy: LightStrategy) -> PlanNote {
    let note = |used: bool, reason: String| PlanNote { component: "sun lights".into(), used, reason };
    if scene.lights.is_empty() {
        return note(false, "the scene has no sun lights".into());
    }
    if suns.is_empty() {
        return note(false, format!("{} sun light(s), none with radiance after env.scale", scene.lights.len()));
    }
    let how = match strategy {
        LightStrategy::Bsdf => "found by BSDF sampling only (the bsdf strategy)",
        LightStrategy::Env | LightStrategy::Uniform => {
            "one shadow ray per sun, uniform in its cone (light sampling only)"
        }
        _ => "one shadow ray per sun, uniform in its cone, power heuristic with BSDF sampling",
    };
    let shaded = scene.max_depth >= 2 && !bsdfs.is_empty() && !bsdfs.iter().all(Bsdf::is_delta);
    let diameters: Vec<String> = scene.suns().iter().map(|s| format!("{:.2} deg", s.angular_diameter_deg)).collect();
    note(
        true,
        format!(
            "{} sun(s) ({}): {}{}",
            suns.suns.len(),
            diameters.join(", "),
            how,
            if shaded { "" } else { "; no surface is shaded, so only what the camera sees" }
        ),
    )
}

/// Light samples drawn ahead from the map's sampler for one tile of a render: a path takes
/// its light samples (and RIS candidates) from here by an index, a cache-resident read
/// instead of a table walk and two texel fetches scattered over the map.
///
/// Under the independent sampler the entries are independent draws and a path picks one
/// uniformly. Under the Sobol' sampler ([`LightPool::net`]) they are the sampler's images of
/// the first `2^k` points of an Owen-scrambled Sobol' sequence (scrambled afresh for every
/// pool), so every entry is a uniform draw and every aligned block of `2^j` entries a
/// stratified `(0, j, 2)`-net, and a pixel walks an aligned block of its own
/// ([`PathSampler::pool_index`]): its light samples are a stratified net. Either way the
/// index is independent of the pool and each entry is distributed as a direct draw, so light
/// sampling and RIS stay unbiased; what sharing adds under the independent sampler is the
/// pool's own variance, spread over the tile.
pub struct LightPool {
    samples: Vec<Option<LightSample>>,
}

impl LightPool {
    /// `size` independent draws.
    pub fn new(light: &EnvLight, size: usize, rng: &mut Pcg32) -> LightPool {
        let us: Vec<[f64; 2]> = (0..size.max(1)).map(|_| next_2d(rng)).collect();
        LightPool { samples: light.sample_many(&us) }
    }

    /// The images of a Sobol' net of `size` points (a power of two, at most `2^16`),
    /// scrambled by `rng`.
    pub fn net(light: &EnvLight, size: usize, rng: &mut Pcg32) -> LightPool {
        debug_assert!(size.is_power_of_two() && size <= 1 << 16);
        let seed = rng.random::<u32>();
        let us: Vec<[f64; 2]> = (0..size as u32)
            .map(|k| {
                sobol_owen_2d(k, seed).map(|b| {
                    // 53 bits: the Sobol' point's 32 and 21 uniform ones below them.
                    (((b as u64) << 21) | (rng.random::<u32>() >> 11) as u64) as f64 * (1.0 / (1u64 << 53) as f64)
                })
            })
            .collect();
        LightPool { samples: light.sample_many(&us) }
    }

    /// Entry `index` (below [`Self::len`]).
    #[inline]
    pub fn get(&self, index: usize) -> Option<LightSample> {
        self.samples[index]
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// A kept RIS candidate: direction, unshadowed `f cos L`, contribution weight `W`, and its
/// density under the source (env) sampler.
struct RisSample {
    dir: Vec3,
    f_radiance: Vec3,
    weight: f32,
    pdf_source: f32,
}

/// Samples per pixel between two draws of a tile's [`LightPool`].
const POOL_PASS_SPP: u32 = 4;
/// Bounds on a tile's light pool (1024 entries are 40 KB, resident in the first cache
/// levels); see [`Tracer::pool_size`].
const POOL_MIN: usize = 64;
const POOL_MAX: usize = 1024;
/// Pool entries per light draw a pixel takes in one pass: the pool adds about
/// 1 / POOL_PER_PIXEL_DRAW of a pixel's light-sampling variance.
const POOL_PER_PIXEL_DRAW: usize = 20;
/// Most entries of a light pool under the Sobol' sampler (256 KB, resident in the second
/// cache level): 8192 samples' draws for one draw a point, 2048 under `ris`.
const SOBOL_POOL_MAX_ENTRIES: usize = 8192;
/// Fewest samples per pixel a Sobol' light pool holds draws for, so that at a low spp the
/// pixels of a tile still pick among many blocks (256 at 1 spp).
const SOBOL_POOL_MIN_SAMPLES: usize = 256;
/// Blocks of a render's spp in a Sobol' light pool, where the entry limit allows: pixels of
/// a tile pick among this many nets, so that few share the same light directions.
const SOBOL_POOL_BLOCKS: usize = 16;
/// Keeps the pools' random streams apart from the pixels'.
const POOL_SEED_SALT: u64 = 0x6c69_6768_745f_706f;

/// One tile's pixels across the phases of a render: their samplers, the pilot's sums and the
/// rest's, the phase's samples per pixel, and the light pool.
struct TileState {
    samplers: Vec<PathSampler>,
    pilot: Vec<PixelSums>,
    rest: Vec<PixelSums>,
    counts: Vec<u32>,
    pool: Option<LightPool>,
}

/// A pixel's sum of samples and of their squares (per channel).
#[derive(Clone, Copy, Default)]
struct PixelSums {
    sum: DVec3,
    squares: DVec3,
    /// Path segments traced (a sample's cost, near enough: each is an intersection and
    /// mostly a shadow ray).
    segments: u64,
}

impl PixelSums {
    #[inline]
    fn add(&mut self, l: DVec3) {
        self.sum += l;
        self.squares += l * l;
    }

    /// The relative variance of one sample, `var / (mean^2 + ADAPTIVE_EPSILON)`, averaged
    /// over the channels (the relMSE the project's comparisons use, per sample), from `n`
    /// samples.
    fn relative_variance(&self, n: u32) -> f64 {
        if n < 2 {
            return 0.0;
        }
        let n = n as f64;
        let mean = self.sum / n;
        let var = ((self.squares - self.sum * mean) / (n - 1.0)).max(DVec3::ZERO);
        let rel = var / (mean * mean + DVec3::splat(ADAPTIVE_EPSILON));
        let v = (rel.x + rel.y + rel.z) / 3.0;
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }
}

/// One phase of a render of `spp` samples per pixel with `seed`, starting at sample `start`.
#[derive(Clone, Copy)]
struct Round {
    start: u32,
    spp: u32,
    seed: u64,
    samples_light: bool,
    pilot: bool,
}

/// Fewest samples per pixel at which a render adapts (below, a pilot would be too few
/// samples to say where the error is).
pub const ADAPTIVE_MIN_SPP: u32 = 64;
/// The pilot is this fraction of the spp (1 / 8).
const ADAPTIVE_PILOT_FRACTION: u32 = 8;
/// Added to a pixel's squared mean in its relative error, so black and near-black pixels do
/// not ask for all the samples (the relMSE of the project's comparisons uses the same).
pub const ADAPTIVE_EPSILON: f64 = 1e-2;
/// Half width of the box the pilot's error estimates are averaged over: one pixel's
/// estimate from a few dozen samples is mostly noise (a firefly or its absence).
const ADAPTIVE_RADIUS: usize = 4;
/// Fewest of the rest's samples a pixel gets, as a fraction of the mean (1 / 4): where the
/// pilot saw no error, a rare bright path may still be there.
const ADAPTIVE_FLOOR: f64 = 1.0 / 4.0;
/// Most of the rest's samples a pixel gets, in multiples of the mean.
const ADAPTIVE_CAP: f64 = 32.0;
/// Fewest pixels of a tile's pass in the rest of an adaptive render that draw from a light pool.
const POOL_MIN_PIXELS: usize = 32;

/// How many samples each pixel of a `width x height` image gets, from each pixel's estimated
/// relative variance per sample `error` and cost per sample `cost`: in proportion to
/// `sqrt(error / cost)`, both averaged over a box of `2 ADAPTIVE_RADIUS + 1` pixels (which
/// minimises the summed variance `sum error / n` at a fixed total cost `sum n cost`), between
/// [`ADAPTIVE_FLOOR`] and [`ADAPTIVE_CAP`] times the mean and at least 1, scaled so the total
/// cost is that of `budget` samples spread evenly. Evenly where no pixel shows an error.
pub fn allocate_samples(width: usize, height: usize, error: &[f64], cost: &[f64], budget: u64) -> Vec<u32> {
    let n = width * height;
    debug_assert!(error.len() == n && cost.len() == n);
    let mean = budget as f64 / n.max(1) as f64;
    let clean = |e: f64| if e.is_finite() && e > 0.0 { e } else { 0.0 };
    let error = box_average(width, height, &error.iter().map(|&e| clean(e)).collect::<Vec<_>>(), ADAPTIVE_RADIUS);
    let cost =
        box_average(width, height, &cost.iter().map(|&c| clean(c).max(1e-3)).collect::<Vec<_>>(), ADAPTIVE_RADIUS);
    let mut share: Vec<f64> = error.iter().zip(&cost).map(|(&e, &c)| (e / c).sqrt()).collect();
    let mean_share = share.iter().sum::<f64>() / n.max(1) as f64;
    if !(mean_share > 0.0 && mean_share.is_finite()) {
        return vec![(mean.round() as u32).max(1); n];
    }
    for s in &mut share {
        *s = s.clamp(ADAPTIVE_FLOOR * mean_share, ADAPTIVE_CAP * mean_share);
    }
    // The even spread's cost over the cost of the shares.
    let scale = mean * cost.iter().sum::<f64>() / share.iter().zip(&cost).map(|(&s, &c)| s * c).sum::<f64>();
    share.iter().map(|&s| ((s * scale).round() as u32).max(1)).collect()
}

/// The mean of `values` (row-major, `width x height`) over the box of half width `radius`
/// around each pixel, clipped to the image.
fn box_average(width: usize, height: usize, values: &[f64], radius: usize) -> Vec<f64> {
    let mut rows = vec![0.0; values.len()];
    for y in 0..height {
        let row = &values[y * width..(y + 1) * width];
        for x in 0..width {
            let (a, b) = (x.saturating_sub(radius), (x + radius + 1).min(width));
            rows[y * width + x] = row[a..b].iter().sum::<f64>() / (b - a) as f64;
        }
    }
    let mut out = vec![0.0; values.len()];
    for y in 0..height {
        let (a, b) = (y.saturating_sub(radius), (y + radius + 1).min(height));
        for x in 0..width {
            out[y * width + x] = (a..b).map(|yy| rows[yy * width + x]).sum::<f64>() / (b - a) as f64;
        }
    }
    out
}

/// Image rows per parallel work item.
const TILE_ROWS: usize = 2;

/// The environment light last built for one map, shared by the next tracers of that map that
/// ask for the same light (scale, rotation, filter and light sampler): a study tracing
/// strategies of one sampler one after another builds its tables once (0.45 s at 4096 x 2048).
/// It holds one light: asking for another drops it (at 8192 x 4096 a light holds about 0.5 GB).
#[derive(Default)]
pub struct LightCache {
    built: Option<(LightKey, std::sync::Arc<EnvLight>)>,
}

/// What an [`EnvLight`] is built from besides the map.
#[derive(Clone, Copy, PartialEq)]
struct LightKey {
    scale: f32,
    rotation_y_deg: f32,
    filter: EnvFilter,
    sample_with: Option<Strategy>,
}

impl LightCache {
    /// The light sampler of the light held (`Some(None)`: a light that samples nothing), if
    /// one is held.
    pub fn held_sampler(&self) -> Option<Option<Strategy>> {
        self.built.as_ref().map(|(key, _)| key.sample_with)
    }

    fn get(&mut self, env: &HdrImage, key: LightKey) -> std::sync::Arc<EnvLight> {
        if let Some((_, light)) = self.built.as_ref().filter(|(k, _)| *k == key) {
            return light.clone();
        }
        // Dropped before the next is built: the two are never held at once by the cache.
        self.built = None;
        let light = std::sync::Arc::new(EnvLight::new(env, key.scale, key.rotation_y_deg, key.filter, key.sample_with));
        self.built = Some((key, light.clone()));
        light
    }
}

impl Tracer {
    /// Prepare `scene` lit by `env` (an equirect map; the CLI resamples other layouts).
    /// Builds only what the strategy and the scene need and notes what it left out.
    pub fn new(scene: &Scene, env: &HdrImage, options: TraceOptions) -> Tracer {
        Tracer::with_lights(scene, env, options, &mut LightCache::default())
    }

    /// [`Tracer::new`] taking its environment light from `lights` (built there the first time),
    /// so that tracers of the same map share it. `lights` must hold only lights of `env`.
    pub fn with_lights(scene: &Scene, env: &HdrImage, options: TraceOptions, lights: &mut LightCache) -> Tracer {
        let t0 = Instant::now();
        let geometry = Geometry::from_scene(scene);
        let bsdfs: Vec<Bsdf> = geometry.materials.iter().map(|m| Bsdf::new(m, options.masking)).collect();
        let wants_light = light_plan(scene, &bsdfs, options.strategy);
        let light = lights.get(
            env,
            LightKey {
                scale: scene.env.scale,
                rotation_y_deg: scene.env.rotation_y_deg,
                filter: options.env_filter,
                sample_with: wants_light.ok(),
            },
        );
        let mut notes = Vec::new();
        let note = |c: &str, used: bool, r: String| PlanNote { component: c.into(), used, reason: r };
        notes.push(match (wants_light, light.sampler_report()) {
            (Err(why), _) => note("light sampler", false, why.into()),
            (Ok(_), _) if light.black => {
                note("light sampler", false, "the map is black: there is no light to sample".into())
            }
            (Ok(s), Some(r)) => note(
                "light sampler",
                true,
                match &r.fallback {
                    Some(why) => format!("{s} requested, {} used: {why}", r.used),
                    None => format!(
                        "{} over {}x{} texels ({} lookup, {}; {} table bytes, {:.3} s; drawn ahead into {})",
                        r.used,
                        r.width,
                        r.height,
                        options.env_filter,
                        light.sampler_density(),
                        r.table_bytes,
                        r.seconds,
                        match options.sampler {
                            SamplerKind::Independent => format!("per-tile pools of up to {POOL_MAX}, redrawn every {POOL_PASS_SPP} spp"),
                            SamplerKind::Sobol => format!(
                                "per-tile Sobol' nets of up to {SOBOL_POOL_MAX_ENTRIES}, each pixel walking a block of its own"
                            ),
                        }
                    ),
                },
            ),
            (Ok(_), None) => note("light sampler", false, "not built".into()),
        });
        let glossy = bsdfs.iter().any(|b| matches!(b, Bsdf::Glossy { .. }));
        notes.push(note(
            "GGX visible-normal sampling",
            glossy,
            if glossy {
                format!("glossy conductors, masking {:?}", options.masking)
            } else {
                "no glossy conductor in the scene".into()
            },
        ));
        let diffuse = bsdfs.iter().any(|b| matches!(b, Bsdf::Diffuse { .. }));
        notes.push(note(
            "cosine-weighted Lambert sampling",
            diffuse,
            if diffuse { "diffuse materials".into() } else { "no diffuse material in the scene".into() },
        ));
        let mirror = bsdfs.iter().any(Bsdf::is_delta);
        notes.push(note(
            "delta (mirror) lobes",
            mirror,
            if mirror {
                "mirrors reflect by their delta lobe; light sampling is skipped there".into()
            } else {
                "no mirror in the scene".into()
            },
        ));
        notes.push(note(
            "adaptive sampling",
            options.adaptive,
            if options.adaptive {
                format!(
                    "path-traced renders of {ADAPTIVE_MIN_SPP} spp and more: a pilot of 1/{ADAPTIVE_PILOT_FRACTION} of the \
                     spp, then the rest by the square root of relative variance over cost (averaged over {0}x{0} pixels)",
                    2 * ADAPTIVE_RADIUS + 1
                )
            } else {
                "off (--adaptive off): every pixel takes the spp".into()
            },
        ));
        let caustics = if !options.caustics {
            Err("off (--caustics off)")
        } else if options.strategy != LightStrategy::Mis {
            Err("only under the mis strategy")
        } else if !light.can_sample() || light.black {
            Err("no sampled environment light")
        } else if light.sampler_report().is_some_and(|r| r.used == Strategy::Uniform) {
            // A constant map's caustics are as smooth as its direct light: the path tracer
            // finds them as well.
            Err("the map is constant: its caustics are smooth")
        } else {
            CausticPlan::new(geometry.spheres(), &bsdfs, scene.max_depth)
        };
        notes.push(match &caustics {
            Ok(plan) => note(
                "caustic light tracing",
                true,
                format!(
                    "{} light paths per camera sample from the environment onto {} glossy or mirror sphere(s) \
                     (bound radius {:.3}), connected to the camera from diffuse surfaces, power heuristic over three strategies",
                    caustics::LIGHT_PATHS_PER_SAMPLE,
                    geometry.spheres().iter().filter(|s| plan.is_caster(s.material)).count(),
                    plan.radius
                ),
            ),
            Err(why) => note("caustic light tracing", false, (*why).into()),
        });
        notes.extend(light.sanitize_note());
        let suns = SunLights::of_scene(scene);
        notes.push(sun_note(scene, &suns, &bsdfs, options.strategy));
        Tracer {
            camera: Camera::from_scene(scene),
            geometry,
            bsdfs,
            light,
            suns,
            max_depth: scene.max_depth,
            hide_env: scene.env.hide,
            caustics: caustics.ok(),
            env_scale: scene.env.scale,
            options,
            width: scene.image.width as usize,
            height: scene.image.height as usize,
            notes,
            setup_seconds: t0.elapsed().as_secs_f64(),
        }
    }

    pub fn notes(&self) -> &[PlanNote] {
        &self.notes
    }

    /// Move the camera to `scene`'s (same image size; nothing else is rebuilt).
    pub fn set_camera(&mut self, scene: &Scene) {
        self.camera = Camera::from_scene(scene);
        self.width = scene.image.width as usize;
        self.height = scene.image.height as usize;
    }

    pub fn options(&self) -> TraceOptions {
        self.options
    }

    /// Seconds spent in [`Self::new`] (mostly building the light sampler).
    pub fn setup_seconds(&self) -> f64 {
        self.setup_seconds
    }

    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    pub fn light(&self) -> &EnvLight {
        &self.light
    }

    pub fn bsdfs(&self) -> &[Bsdf] {
        &self.bsdfs
    }

    pub fn suns(&self) -> &SunLights {
        &self.suns
    }

    /// Sun radiance (weighted) found by a BSDF-sampled ray of density `pdf_bsdf`.
    /// Mirror: `fn sun_hit` in shaders/trace.wgsl.
    #[inline]
    fn sun_hit(&self, pdf_bsdf: f32, dir: Vec3) -> Vec3 {
        match self.options.strategy {
            LightStrategy::Bsdf => self.suns.eval(dir),
            // Sampling the suns covers these paths.
            LightStrategy::Env | LightStrategy::Uniform => Vec3::ZERO,
            LightStrategy::Mis | LightStrategy::MisCompensated | LightStrategy::Ris => {
                self.suns.eval_weighted(dir, |pdf_sun| power_heuristic(pdf_bsdf, pdf_sun))
            }
        }
    }

    /// Environment radiance found by a BSDF-sampled ray of density `pdf_bsdf` and its weight
    /// (the radiance and the light's density come from one lookup). `looked_up`:
    /// `(eval(dir), pdf(dir))` where the caller has them already.
    /// Mirror: `fn bsdf_hit_weight` in shaders/trace.wgsl.
    #[inline]
    fn bsdf_hit(&self, pdf_bsdf: f32, dir: Vec3, looked_up: Option<(Vec3, f32)>) -> (Vec3, f32) {
        let eval = || self.env_radiance(dir, looked_up);
        match self.options.strategy {
            LightStrategy::Bsdf => (eval(), 1.0),
            // Light sampling covers these paths; counting them again would double them.
            LightStrategy::Env | LightStrategy::Uniform if self.light.can_sample() => (Vec3::ZERO, 0.0),
            LightStrategy::Env | LightStrategy::Uniform => (eval(), 1.0),
            LightStrategy::Mis | LightStrategy::MisCompensated | LightStrategy::Ris if self.light.can_sample() => {
                let (radiance, pdf_light) = looked_up.unwrap_or_else(|| self.light.eval_with_pdf(dir));
                (radiance, power_heuristic(pdf_bsdf, pdf_light))
            }
            LightStrategy::Mis | LightStrategy::MisCompensated | LightStrategy::Ris => (eval(), 1.0),
        }
    }

    /// Light draws a shading point takes: [`RIS_CANDIDATES`] under `ris`, else 1.
    fn light_draws_per_point(&self) -> u32 {
        if self.options.strategy == LightStrategy::Ris {
            RIS_CANDIDATES as u32
        } else {
            1
        }
    }

    /// Entries of the light pool for a tile of `pixels`. Independent sampler: the pool is
    /// drawn again every [`POOL_PASS_SPP`] samples, with [`POOL_PER_PIXEL_DRAW`] entries per
    /// light draw one pixel takes in the pass (its shading points times the draws at each),
    /// so the pool's own variance stays a small part of each pixel's; at most a quarter of the
    /// draws the whole tile takes in the pass, so drawing the pool stays a small part of the
    /// work; within [`POOL_MIN`]..[`POOL_MAX`]. Sobol' sampler: a power of two, the draws of
    /// a shading point over [`SOBOL_POOL_BLOCKS`] blocks of the render's spp (rounded up to a
    /// power of two), at least [`SOBOL_POOL_MIN_SAMPLES`] samples' and at most
    /// [`SOBOL_POOL_MAX_ENTRIES`] entries: a pixel's draws over its samples are one block (a
    /// net), and the pool is drawn again when its samples are used up.
    fn pool_size(&self, pixels: usize, spp: u32) -> usize {
        let per_point = self.light_draws_per_point() as usize;
        if self.options.sampler == SamplerKind::Sobol {
            let samples = (spp.next_power_of_two() as usize * SOBOL_POOL_BLOCKS)
                .clamp(SOBOL_POOL_MIN_SAMPLES, SOBOL_POOL_MAX_ENTRIES / per_point);
            return samples * per_point;
        }
        let per_pixel = POOL_PASS_SPP as usize * per_point * (self.max_depth as usize).saturating_sub(1).max(1);
        (POOL_PER_PIXEL_DRAW * per_pixel).min(pixels * per_pixel / 4).clamp(POOL_MIN, POOL_MAX)
    }

    /// Samples per pixel one light pool of `pool_size` entries serves.
    fn pool_samples(&self, pool_size: usize) -> u32 {
        match self.options.sampler {
            SamplerKind::Independent => POOL_PASS_SPP,
            SamplerKind::Sobol => (pool_size / self.light_draws_per_point() as usize) as u32,
        }
    }

    /// The `ris` light sample at a shading point: [`RIS_CANDIDATES`] directions from the env
    /// sampler, one kept by reservoir sampling with weight `target / p_source` (target: the
    /// luminance of the unshadowed `f cos L`), and its unbiased contribution weight
    /// `W = sum(weights) / (M target)`. `E[f cos L W] = integral of f cos L`
    /// wherever the target is positive, which is wherever `f cos L` is; the MIS weight against
    /// BSDF sampling is the power heuristic on the source density, a fixed function of the
    /// direction, so the two weights still sum to one.
    /// Mirror: `fn ris_light_sample` in shaders/trace.wgsl.
    #[inline]
    fn ris_light_sample(
        &self,
        bsdf: &Bsdf,
        wo: Vec3,
        n: Vec3,
        to_local: impl Fn(Vec3) -> Vec3,
        samples: &mut PathSampler,
        draw_light: impl Fn(&mut PathSampler, u32) -> Option<LightSample>,
    ) -> Option<RisSample> {
        let mut weight_sum = 0.0f32;
        let mut kept: Option<(Vec3, Vec3, f32, f32)> = None;
        for candidate in 0..RIS_CANDIDATES as u32 {
            let Some(ls) = draw_light(samples, candidate) else { continue };
            if ls.dir.dot(n) <= 0.0 || ls.radiance == Vec3::ZERO {
                continue;
            }
            let f_radiance = bsdf.eval(wo, to_local(ls.dir)) * ls.radiance;
            let target = crate::luminance(f_radiance.to_array());
            if target.is_nan() || target <= 0.0 {
                continue;
            }
            let w = target / ls.pdf;
            weight_sum += w;
            if samples.rng().random::<f32>() * weight_sum < w {
                kept = Some((ls.dir, f_radiance, target, ls.pdf));
            }
        }
        let (dir, f_radiance, target, pdf_source) = kept?;
        let weight = weight_sum / (RIS_CANDIDATES as f32 * target);
        weight.is_finite().then_some(RisSample { dir, f_radiance, weight, pdf_source })
    }

    /// Radiance along one camera ray: one path sample.
    /// Mirror: `fn radiance` in shaders/trace.wgsl.
    pub fn radiance(&self, camera_ray: Ray, samples: &mut PathSampler) -> Vec3 {
        self.radiance_with(camera_ray, samples, None)
    }

    /// [`Self::radiance`] drawing its light samples from `pool` (see [`LightPool`]) when given.
    pub fn radiance_with(&self, camera_ray: Ray, samples: &mut PathSampler, pool: Option<&LightPool>) -> Vec3 {
        let mut path = PathState::new(camera_ray, 0.0);
        while path.segment <= self.max_depth {
            match self.geometry.intersect(&path.ray) {
                None => {
                    self.escape(&mut path, None);
                    break;
                }
                Some(hit) => {
                    if !self.scatter(&mut path, &hit, samples, pool) {
                        break;
                    }
                }
            }
        }
        path.sum
    }

    /// [`Self::radiance_with`] of many camera rays at once, `out[i]` the radiance along
    /// `rays[i]` with `samplers[i]`: the same paths, bit for bit, traced as a wavefront. Every
    /// live path's next ray is intersected in one loop, the escaped ones' environment looked up
    /// in the next and the others scattered in a third, so the texel reads and the
    /// intersections of independent paths overlap instead of each waiting on its own path's
    /// arithmetic (one path at a time, the tracer spent a third of its time in the lookup's
    /// first texel read).
    pub fn radiance_batch(
        &self,
        rays: &[Ray],
        samplers: &mut [PathSampler],
        pool: Option<&LightPool>,
        out: &mut [Vec3],
    ) {
        self.trace_active(rays, samplers, pool, None, out, None, 0.0);
    }

    /// [`Self::radiance_batch`] of the paths `active` lists (all where `None`; ascending):
    /// `out[i]` is written for those only.
    #[allow(clippy::too_many_arguments)]
    fn trace_active(
        &self,
        rays: &[Ray],
        samplers: &mut [PathSampler],
        pool: Option<&LightPool>,
        active: Option<&[u32]>,
        out: &mut [Vec3],
        segments: Option<&mut [u32]>,
        // Light paths per spp of the render's caustic light tracing (0: none).
        paths_per_spp: f32,
    ) {
        debug_assert!(rays.len() == samplers.len() && rays.len() == out.len());
        // Path `j` is camera ray `pixel[j]`'s.
        let all: Vec<u32>;
        let pixel = match active {
            Some(active) => active,
            None => {
                all = (0..rays.len() as u32).collect();
                &all
            }
        };
        let mut paths: Vec<PathState> =
            pixel.iter().map(|&i| PathState::new(rays[i as usize], paths_per_spp)).collect();
        let mut hits: Vec<Option<Hit>> = vec![None; paths.len()];
        let mut live: Vec<u32> = if self.max_depth == 0 { Vec::new() } else { (0..paths.len() as u32).collect() };
        let mut escaped: Vec<(u32, Option<PreparedLookup>)> = Vec::with_capacity(paths.len());
        while !live.is_empty() {
            escaped.clear();
            for &j in &live {
                let path = &paths[j as usize];
                let hit = self.geometry.intersect(&path.ray);
                if hit.is_none() {
                    escaped.push((j, self.light.prepare_lookup(path.ray.dir)));
                }
                hits[j as usize] = hit;
            }
            for (j, prepared) in &escaped {
                let looked_up = prepared.as_ref().map(|p| self.light.lookup_prepared(p));
                self.escape(&mut paths[*j as usize], looked_up);
            }
            live.retain(|&j| {
                let j = j as usize;
                match &hits[j] {
                    None => false,
                    // `scatter` ends a path at its last segment, so a live one has segments left.
                    Some(hit) => self.scatter(&mut paths[j], hit, &mut samplers[pixel[j] as usize], pool),
                }
            });
        }
        for (path, &i) in paths.iter().zip(pixel) {
            out[i as usize] = path.sum;
        }
        if let Some(segments) = segments {
            for (path, &i) in paths.iter().zip(pixel) {
                segments[i as usize] = path.segment;
            }
        }
    }

    /// What a path's ray that hit nothing adds: the environment (and the suns) it found,
    /// weighted by how the ray was drawn. `looked_up`: the environment's `(eval, pdf)` along
    /// the ray where the caller has them already.
    #[inline]
    fn escape(&self, path: &mut PathState, looked_up: Option<(Vec3, f32)>) {
        let ray = &path.ray;
        let eval = || self.env_radiance(ray.dir, looked_up);
        let (radiance, w) = match path.prev {
            Prev::Camera => (eval(), (!self.hide_env) as u8 as f32),
            Prev::Delta => (eval(), 1.0),
            Prev::Sampled(pdf) => self.bsdf_hit(pdf, ray.dir, looked_up),
            // A caustic path found by the path tracer: weighed against light sampling (not
            // at a mirror) and against the light tracer.
            Prev::DeltaCaustic(factor) => {
                let (radiance, pdf_light) = looked_up.unwrap_or_else(|| self.light.eval_with_pdf(ray.dir));
                (radiance, caustics::power_heuristic3(1.0, 0.0, factor * pdf_light))
            }
            Prev::SampledCaustic(pdf, factor) => {
                let (radiance, pdf_light) = looked_up.unwrap_or_else(|| self.light.eval_with_pdf(ray.dir));
                (radiance, caustics::power_heuristic3(pdf, pdf_light, factor * pdf_light))
            }
        };
        if w > 0.0 {
            path.sum += path.throughput * radiance * w;
        }
        if !self.suns.is_empty() {
            let sun = match path.prev {
                Prev::Camera if self.hide_env => Vec3::ZERO,
                Prev::Camera | Prev::Delta | Prev::DeltaCaustic(_) => self.suns.eval(ray.dir),
                Prev::Sampled(pdf) | Prev::SampledCaustic(pdf, _) => self.sun_hit(pdf, ray.dir),
            };
            path.sum += path.throughput * sun;
        }
    }

    /// The environment's radiance along `dir`: from `looked_up` (`(eval, pdf)` there) when
    /// the caller has it, else looked up.
    #[inline]
    fn env_radiance(&self, dir: Vec3, looked_up: Option<(Vec3, f32)>) -> Vec3 {
        looked_up.map_or_else(|| self.light.eval(dir), |(radiance, _)| radiance)
    }

    /// Shade the path's `hit`: light sampling (or RIS) and the suns add their direct light,
    /// then the BSDF draws the next ray. False where the path ends here (the last segment, the
    /// back of a surface, a draw outside the hemisphere, zero throughput).
    #[inline]
    fn scatter(&self, path: &mut PathState, hit: &Hit, samples: &mut PathSampler, pool: Option<&LightPool>) -> bool {
        let segment = path.segment;
        if segment == self.max_depth {
            return false;
        }
        let draws = self.light_draws_per_point();
        let draw_light = |samples: &mut PathSampler, k: u32| match pool {
            Some(p) => p.get(samples.pool_index(k, draws, p.len())),
            None => self.light.sample(samples.get_2d_f64(Slot::Light(k))),
        };
        let sample_light = self.light.can_sample();
        let sample_suns = !self.suns.is_empty() && self.options.strategy != LightStrategy::Bsdf;
        let throughput = path.throughput;
        let mut sum = Vec3::ZERO;
        samples.set_vertex(segment);
        let n = hit.normal;
        let wo_world = -path.ray.dir;
        if wo_world.dot(n) <= 0.0 {
            return false; // one-sided: the back of a surface is black
        }
        let (t, b) = frame(n);
        let to_local = |v: Vec3| Vec3::new(v.dot(t), v.dot(b), v.dot(n));
        let wo = to_local(wo_world);
        let bsdf = &self.bsdfs[hit.material];
        // The caustic family (see `caustics`): a diffuse first hit, then a caster.
        let caustic = match &self.caustics {
            Some(plan) if path.paths_per_spp > 0.0 => {
                if segment == 1 && matches!(bsdf, Bsdf::Diffuse { .. }) {
                    // The camera ray's own hit: inside the image by construction.
                    let ray = &path.ray;
                    path.camera_density = caustics::camera_density(
                        &self.camera,
                        wo_world.dot(n),
                        ray.dir.dot(self.camera.forward),
                        hit.t * hit.t,
                    );
                    None
                } else if segment == 2 && path.camera_density > 0.0 && plan.is_caster(hit.material) {
                    // The light tracer's factor for a direction `w` (local) off this caster.
                    let (paths_per_spp, camera_density, radius) =
                        (path.paths_per_spp, path.camera_density, plan.radius);
                    Some(move |w: Vec3, pdf_adjoint: f32| {
                        caustics::light_tracing_factor(paths_per_spp, w.z, pdf_adjoint, radius, camera_density, wo.z)
                    })
                } else {
                    None
                }
            }
            _ => None,
        };
        if sample_light && !bsdf.is_delta() && self.options.strategy == LightStrategy::Ris {
            if let Some(r) = self.ris_light_sample(bsdf, wo, n, to_local, samples, draw_light) {
                if !self.geometry.occluded(&Ray { origin: offset_origin(hit.point, n, r.dir), dir: r.dir }) {
                    let w = power_heuristic(r.pdf_source, bsdf.pdf(wo, to_local(r.dir)));
                    sum += throughput * r.f_radiance * (r.weight * w);
                }
            }
        } else if sample_light && !bsdf.is_delta() {
            if let Some(ls) = draw_light(samples, 0) {
                if ls.dir.dot(n) > 0.0 && ls.radiance != Vec3::ZERO {
                    let wi = to_local(ls.dir);
                    let f = bsdf.eval(wo, wi);
                    if f != Vec3::ZERO
                        && !self.geometry.occluded(&Ray { origin: offset_origin(hit.point, n, ls.dir), dir: ls.dir })
                    {
                        let w = match &caustic {
                            Some(factor) => {
                                let l = factor(wi, bsdf.pdf(wi, wo)) * ls.pdf;
                                caustics::power_heuristic3(ls.pdf, bsdf.pdf(wo, wi), l)
                            }
                            None if self.options.strategy.is_mis() => power_heuristic(ls.pdf, bsdf.pdf(wo, wi)),
                            None => 1.0,
                        };
                        sum += throughput * f * ls.radiance * (w / ls.pdf);
                    }
                }
            }
        }
        if sample_suns && !bsdf.is_delta() {
            for (k, sun) in self.suns.suns.iter().enumerate() {
                let dir = sun.sample(samples.get_2d(Slot::Sun(k as u32)));
                if dir.dot(n) <= 0.0 {
                    continue;
                }
                let wi = to_local(dir);
                let f = bsdf.eval(wo, wi);
                if f != Vec3::ZERO && !self.geometry.occluded(&Ray { origin: offset_origin(hit.point, n, dir), dir }) {
                    let pdf = sun.pdf();
                    let w = if self.options.strategy.is_mis() { power_heuristic(pdf, bsdf.pdf(wo, wi)) } else { 1.0 };
                    sum += throughput * f * sun.radiance * (w / pdf);
                }
            }
        }
        path.sum += sum;
        let Some(bs) = bsdf.sample(wo, samples.get_2d(Slot::Bsdf)) else { return false };
        path.throughput *= bs.weight;
        if path.throughput == Vec3::ZERO {
            return false;
        }
        let dir = (t * bs.wi.x + b * bs.wi.y + n * bs.wi.z).normalize();
        path.prev = match (&caustic, bs.delta) {
            (Some(factor), true) => Prev::DeltaCaustic(factor(bs.wi, 1.0)),
            (Some(factor), false) => Prev::SampledCaustic(bs.pdf, factor(bs.wi, bsdf.pdf(bs.wi, wo))),
            (None, true) => Prev::Delta,
            (None, false) => Prev::Sampled(bs.pdf),
        };
        path.ray = Ray { origin: offset_origin(hit.point, n, dir), dir };
        path.segment += 1;
        true
    }

    /// Split-sum shading along one camera ray: each camera hit is shaded by the baked
    /// products (prefiltered radiance at the reflected direction and roughness, LUT scale and
    /// bias, irradiance), with no visibility and no interreflection, which is exactly the
    /// approximation's error against [`Self::radiance`].
    /// Mirror: `fn split_sum_radiance` in shaders/split_sum.wgsl.
    pub fn split_sum_radiance(&self, products: &SplitSum, ray: Ray) -> Vec3 {
        let Some(hit) = self.geometry.intersect(&ray) else {
            return if self.hide_env { Vec3::ZERO } else { self.light.eval(ray.dir) + self.suns.eval(ray.dir) };
        };
        let n = hit.normal;
        let wo = -ray.dir;
        let n_dot_v = wo.dot(n);
        if self.max_depth < 2 || n_dot_v <= 0.0 {
            return Vec3::ZERO;
        }
        // The bake is of the unrotated, unscaled map.
        let local_n = self.light.to_local(n);
        let r = self.light.to_local(2.0 * n_dot_v * n - wo);
        let value = match self.bsdfs[hit.material] {
            Bsdf::Diffuse { albedo } => albedo * products.irradiance(local_n) * std::f32::consts::FRAC_1_PI,
            Bsdf::Glossy { alpha, f0, .. } => {
                let roughness = alpha.sqrt();
                let (scale, bias) = products.lut(n_dot_v, roughness);
                products.specular(r, roughness) * (f0 * scale + Vec3::splat(bias))
            }
            Bsdf::Mirror { f0 } => {
                let (scale, bias) = products.lut(n_dot_v, 0.0);
                products.specular(r, 0.0) * (f0 * scale + Vec3::splat(bias))
            }
        };
        value * self.env_scale
    }

    /// Path-trace the image at `spp` samples per pixel: evenly, or (adaptive, from
    /// [`ADAPTIVE_MIN_SPP`]) at the cost of `spp` even samples spread by the pilot's error (see
    /// the module docs).
    pub fn render(&self, spp: u32, seed: u64, progress: &dyn Progress) -> Result<Render, ErrorKind> {
        let light_paths = self.light_paths(spp.max(1));
        let paths_per_spp = caustics::paths_per_spp(light_paths, spp);
        self.render_with(spp, seed, progress, true, light_paths, |rays, samplers, pool, active, out, segments| {
            self.trace_active(rays, samplers, pool, active, out, Some(segments), paths_per_spp)
        })
    }

    /// Caustic light paths of a render of `spp` (0 where the plan has none).
    fn light_paths(&self, spp: u32) -> u64 {
        match self.caustics {
            Some(_) => {
                (caustics::LIGHT_PATHS_PER_SAMPLE * spp as f64 * (self.width * self.height) as f64).ceil() as u64
            }
            None => 0,
        }
    }

    /// The light tracer's estimate of the caustic family ([`caustics`]) from `paths` light
    /// paths: per pixel, the sum of the splats over `paths`. Batches of
    /// [`caustics::PATHS_PER_BATCH`] draw from their own streams and are added in order.
    fn trace_light_paths(&self, paths: u64, spp: u32, seed: u64, stop: &(dyn Fn() -> bool + Sync)) -> Vec<DVec3> {
        let mut image = vec![DVec3::ZERO; self.width * self.height];
        let Some(plan) = &self.caustics else { return image };
        let paths_per_spp = caustics::paths_per_spp(paths, spp);
        let batches = paths.div_ceil(caustics::PATHS_PER_BATCH);
        let mut first = 0;
        while first < batches {
            if stop() {
                break;
            }
            let last = (first + caustics::BATCHES_PER_ROUND).min(batches);
            let splats: Vec<Vec<(u32, Vec3)>> = (first..last)
                .into_par_iter()
                .map(|batch| {
                    let count = caustics::PATHS_PER_BATCH.min(paths - batch * caustics::PATHS_PER_BATCH);
                    let mut rng = pixel_rng(seed ^ caustics::LIGHT_PATH_SALT, batch);
                    // Drawing from the map costs more than the rest of a light path: a batch
                    // draws its pool once, and each path picks an entry uniformly (so each
                    // path's direction still has the light's density).
                    let pool = LightPool::new(&self.light, caustics::POOL_ENTRIES, &mut rng);
                    let mut out = Vec::new();
                    for _ in 0..count {
                        let Some(ls) = pool.get(rng.random_range(0..pool.len())) else { continue };
                        self.light_path(plan, paths_per_spp, ls, &mut rng, &mut out);
                    }
                    out
                })
                .collect();
            for batch in &splats {
                for &(pixel, value) in batch {
                    image[pixel as usize] += value.as_dvec3();
                }
            }
            first = last;
        }
        image
    }

    /// One light path of the caustic family: from the environment onto a caster, reflected to
    /// a diffuse point, connected to the camera. Pushes its weighted contribution to the
    /// pixel it lands in (times the number of light paths: the caller divides).
    fn light_path(
        &self,
        plan: &CausticPlan,
        paths_per_spp: f32,
        ls: LightSample,
        rng: &mut Pcg32,
        out: &mut Vec<(u32, Vec3)>,
    ) {
        if ls.pdf.is_nan() || ls.pdf <= 0.0 || ls.radiance == Vec3::ZERO {
            return;
        }
        let (t, b) = frame(ls.dir);
        let (dx, dy) = crate::sampling::warp::sample_concentric_disk([rng.random(), rng.random()]);
        let origin = plan.center + ls.dir * (2.0 * plan.radius) + (t * dx + b * dy) * plan.radius;
        let Some(hit) = self.geometry.intersect(&Ray { origin, dir: -ls.dir }) else { return };
        let n2 = hit.normal;
        if !plan.is_caster(hit.material) || n2.dot(ls.dir) <= 0.0 {
            return;
        }
        // The disk starts the ray near the casters: what lies beyond it must not hide the light.
        if self.geometry.occluded(&Ray { origin: offset_origin(hit.point, n2, ls.dir), dir: ls.dir }) {
            return;
        }
        let caster = &self.bsdfs[hit.material];
        let (t2, b2) = frame(n2);
        let to_local = |v: Vec3| Vec3::new(v.dot(t2), v.dot(b2), v.dot(n2));
        let w = to_local(ls.dir);
        let Some(bs) = caster.sample(w, [rng.random(), rng.random()]) else { return };
        if bs.weight == Vec3::ZERO || bs.wi.z <= 0.0 {
            return;
        }
        let dir = (t2 * bs.wi.x + b2 * bs.wi.y + n2 * bs.wi.z).normalize();
        let Some(hit1) = self.geometry.intersect(&Ray { origin: offset_origin(hit.point, n2, dir), dir }) else {
            return;
        };
        let Bsdf::Diffuse { albedo } = self.bsdfs[hit1.material] else { return };
        let n1 = hit1.normal;
        if n1.dot(dir) >= 0.0 {
            return;
        }
        let Some((px, py, camera_density)) = caustics::camera_area_density(&self.camera, hit1.point, n1) else {
            return;
        };
        let to_camera = self.camera.origin - hit1.point;
        let dist = to_camera.length();
        let dc = to_camera / dist;
        if self.geometry.occluded_before(&Ray { origin: offset_origin(hit1.point, n1, dc), dir: dc }, dist) {
            return;
        }
        let pdf_adjoint = if bs.delta { 1.0 } else { bs.pdf };
        let factor =
            caustics::light_tracing_factor(paths_per_spp, w.z, pdf_adjoint, plan.radius, camera_density, bs.wi.z);
        let (pdf_bsdf, pdf_light) = if bs.delta { (1.0, 0.0) } else { (caster.pdf(bs.wi, w), ls.pdf) };
        let weight = caustics::power_heuristic3(factor * ls.pdf, pdf_bsdf, pdf_light);
        let area = std::f32::consts::PI * plan.radius * plan.radius;
        let value =
            ls.radiance * bs.weight * albedo * (weight * area * std::f32::consts::FRAC_1_PI * camera_density / ls.pdf);
        if value.is_finite() && weight > 0.0 {
            let (x, y) = ((px as usize).min(self.width - 1), (py as usize).min(self.height - 1));
            out.push(((y * self.width + x) as u32, value));
        }
    }

    /// Render the split-sum approximation with the same camera, jitter and seed handling.
    pub fn render_split_sum(
        &self,
        products: &SplitSum,
        spp: u32,
        seed: u64,
        progress: &dyn Progress,
    ) -> Result<Render, ErrorKind> {
        products.covers(&self.bsdfs, &self.geometry.owners)?;
        self.render_with(spp, seed, progress, false, 0, |rays, _, _, active, out, _| match active {
            Some(active) => {
                active.iter().for_each(|&i| out[i as usize] = self.split_sum_radiance(products, rays[i as usize]))
            }
            None => out.iter_mut().zip(rays).for_each(|(o, &ray)| *o = self.split_sum_radiance(products, ray)),
        })
    }

    /// A quick picture of the view while its camera moves: one path per `stride x stride`
    /// block of pixels, through a random point of the block, copied to the block's pixels.
    /// Stride 2 traces a quarter of the paths of a one-sample render. Each block's value is an
    /// unbiased estimate of the block's mean, not of its pixels: a preview, never accumulated.
    pub fn render_draft(&self, stride: usize, seed: u64) -> HdrImage {
        self.draft_with(stride, seed, |ray, samples| self.radiance(ray, samples))
    }

    /// [`Tracer::render_draft`] of the split-sum approximation.
    pub fn render_split_sum_draft(&self, products: &SplitSum, stride: usize, seed: u64) -> Result<HdrImage, ErrorKind> {
        products.covers(&self.bsdfs, &self.geometry.owners)?;
        Ok(self.draft_with(stride, seed, |ray, _| self.split_sum_radiance(products, ray)))
    }

    fn draft_with(&self, stride: usize, seed: u64, shade: impl Fn(Ray, &mut PathSampler) -> Vec3 + Sync) -> HdrImage {
        let s = stride.max(1);
        let (w, h) = (self.width, self.height);
        let (bw, bh) = (w.div_ceil(s), h.div_ceil(s));
        let blocks: Vec<[f32; 3]> = (0..bw * bh)
            .into_par_iter()
            .map(|b| {
                let (bx, by) = (b % bw, b / bw);
                // One path per block: nothing to stratify, so the independent stream.
                let mut samples = PathSampler::new(SamplerKind::Independent, seed, b as u64);
                // Edge blocks of a size that is not a multiple of the stride are narrower.
                let (span_x, span_y) = (s.min(w - bx * s) as f32, s.min(h - by * s) as f32);
                let (x, y) = ((bx * s) as f32, (by * s) as f32);
                let [jx, jy] = samples.get_2d(Slot::Camera);
                let ray = self.camera.ray(x + jx * span_x, y + jy * span_y);
                let l = shade(ray, &mut samples);
                if l.is_finite() {
                    l.to_array()
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        HdrImage::from_fn(w, h, |x, y| blocks[(y / s) * bw + x / s])
    }

    fn render_with(
        &self,
        spp: u32,
        seed: u64,
        progress: &dyn Progress,
        // Whether `shade` samples the light (the split-sum shading does not: no pools, and
        // nothing to adapt to).
        samples_light: bool,
        // Caustic light paths to trace after the camera paths (see `caustics`).
        light_paths: u64,
        // Shades camera rays: `out[i]` along `rays[i]`, drawing from `samplers[i]`, for the
        // `i` listed (all where `None`).
        // `segments[i]`: the segments path `i` traced (left as they are by shadings that do
        // not trace: every pixel then costs the same).
        shade: impl Fn(&[Ray], &mut [PathSampler], Option<&LightPool>, Option<&[u32]>, &mut [Vec3], &mut [u32]) + Sync,
    ) -> Result<Render, ErrorKind> {
        let spp = spp.max(1);
        let t0 = Instant::now();
        let (w, h) = (self.width, self.height);
        let tiles = h.div_ceil(TILE_ROWS);
        let adaptive = self.options.adaptive && samples_light && spp >= ADAPTIVE_MIN_SPP;
        // The pilot: every pixel's first samples, evenly (all of them where not adaptive).
        let pilot = if adaptive { spp / ADAPTIVE_PILOT_FRACTION } else { spp };
        let sampler = self.options.sampler;
        let mut states: Vec<TileState> = (0..tiles)
            .map(|tile| {
                let first = tile * w * TILE_ROWS;
                let pixels = (w * h - first).min(w * TILE_ROWS);
                TileState {
                    samplers: (0..pixels).map(|k| PathSampler::new(sampler, seed, (first + k) as u64)).collect(),
                    pilot: vec![PixelSums::default(); pixels],
                    rest: vec![PixelSums::default(); pixels],
                    counts: Vec::new(),
                    pool: None,
                }
            })
            .collect();
        // Samples per pixel traced so far times tiles; the count and its report under one
        // lock, so two tiles finishing at once cannot report out of order.
        let done = std::sync::Mutex::new(0u64);
        let total = tiles as u64 * spp as u64;
        let non_finite = AtomicU64::new(0);
        let cancelled = AtomicBool::new(false);
        let stop = || {
            let stop = cancelled.load(Ordering::Relaxed) || progress.cancelled();
            if stop {
                cancelled.store(true, Ordering::Relaxed);
            }
            stop
        };
        let run = |states: &mut [TileState], start: u32, pilot_phase: bool| {
            states.par_iter_mut().enumerate().for_each(|(tile, state)| {
                if stop() {
                    return;
                }
                let round = Round { start, spp, seed, samples_light, pilot: pilot_phase };
                let (bad, traced) = self.trace_tile(tile, state, round, &shade, &stop);
                if bad > 0 {
                    non_finite.fetch_add(bad, Ordering::Relaxed);
                }
                let mut finished = done.lock().unwrap_or_else(|e| e.into_inner());
                *finished += traced / state.samplers.len().max(1) as u64;
                progress.update((*finished as f64 / total as f64).min(1.0), "rendering");
            });
        };
        for state in &mut states {
            state.counts = vec![pilot; state.samplers.len()];
        }
        run(&mut states, 0, true);
        let mut counts = None;
        if adaptive && !cancelled.load(Ordering::Relaxed) {
            let error: Vec<f64> =
                states.iter().flat_map(|s| s.pilot.iter().map(|p| p.relative_variance(pilot))).collect();
            // Counting segments alone (1 for the sky, 4 for a ground path) let the adaptive
            // renders run 12-17% longer than the even ones at the same budget.
            let cost: Vec<f64> = states
                .iter()
                .flat_map(|s| s.pilot.iter().map(|p| 2.0 * p.segments as f64 / pilot as f64 - 1.0))
                .collect();
            let allocated = allocate_samples(w, h, &error, &cost, (spp - pilot) as u64 * (w * h) as u64);
            let mut offset = 0;
            for state in &mut states {
                let n = state.samplers.len();
                state.counts = allocated[offset..offset + n].to_vec();
                offset += n;
            }
            run(&mut states, pilot, false);
            counts = Some(allocated);
        }
        let light_traced = if light_paths > 0 && !cancelled.load(Ordering::Relaxed) {
            progress.update(1.0, "light tracing caustics");
            Some(self.trace_light_paths(light_paths, spp, seed, &stop))
        } else {
            None
        };
        if cancelled.load(Ordering::Relaxed) {
            return Err(ErrorKind::Cancelled("render"));
        }
        // Adaptive: the pilot's mean and the rest's, with the fixed weights of their shares
        // of the spp. Fixed, so the estimate stays unbiased: a pixel's count depends on its
        // pilot, and a mean over all its samples would weigh a pilot that came out high (a
        // firefly, which draws more samples) less than one that came out low.
        let pilot_weight = pilot as f64 / spp as f64;
        let mut pixels = Vec::with_capacity(w * h);
        for state in &states {
            for (k, p) in state.pilot.iter().enumerate() {
                let mean = if adaptive {
                    let rest = &state.rest[k];
                    p.sum / pilot as f64 * pilot_weight
                        + rest.sum / state.counts[k].max(1) as f64 * (1.0 - pilot_weight)
                } else {
                    p.sum / spp as f64
                };
                let mean = match &light_traced {
                    Some(splats) => mean + splats[pixels.len()] / light_paths as f64,
                    None => mean,
                };
                pixels.push(mean.as_vec3().to_array());
            }
        }
        let seconds = t0.elapsed().as_secs_f64();
        let samples: u64 = match &counts {
            Some(c) => c.iter().map(|&n| n as u64).sum::<u64>() + pilot as u64 * (w * h) as u64,
            None => spp as u64 * (w * h) as u64,
        };
        Ok(Render {
            image: HdrImage::from_pixels(w, h, pixels).expect("sized"),
            spp,
            seconds,
            samples_per_second: samples as f64 / seconds.max(1e-9),
            non_finite_samples: non_finite.into_inner(),
            light_paths: if light_traced.is_some() { light_paths } else { 0 },
            samples_per_pixel: counts.map(|c| {
                let pilot = pilot as u64;
                SampleSpread {
                    pilot: pilot as u32,
                    min: c.iter().min().map_or(0, |&n| n as u64 + pilot) as u32,
                    max: c.iter().max().map_or(0, |&n| n as u64 + pilot) as u32,
                }
            }),
        })
    }

    /// One phase of one tile: the pilot's samples `0..counts[k]` of pixel `k`, or the rest's
    /// `start..start + counts[k]`. Returns the samples that were not finite (left out of the
    /// sums, which still divide by the count) and the samples traced.
    fn trace_tile(
        &self,
        tile: usize,
        state: &mut TileState,
        round: Round,
        shade: &(impl Fn(&[Ray], &mut [PathSampler], Option<&LightPool>, Option<&[u32]>, &mut [Vec3], &mut [u32]) + Sync),
        stop: &(dyn Fn() -> bool + Sync),
    ) -> (u64, u64) {
        let w = self.width;
        let pixels = state.samplers.len();
        let first = tile * w * TILE_ROWS;
        let Round { start, spp, seed, samples_light, pilot } = round;
        let end = start + state.counts.iter().copied().max().unwrap_or(0);
        let uniform = state.counts.iter().all(|&n| n + start == end);
        let mut bad = 0u64;
        let mut traced = 0u64;
        let mut rays = vec![Ray { origin: Vec3::ZERO, dir: Vec3::Z }; pixels];
        let mut radiance = vec![Vec3::ZERO; pixels];
        let mut segments = vec![1u32; pixels];
        // The pixels still sampling, ascending (the order an even render visits them in):
        // pixel `k` takes samples `start..start + counts[k]`, so the set only shrinks.
        let mut active: Vec<u32> = (0..pixels as u32).collect();
        let pool_samples = self.pool_samples(self.pool_size(pixels, spp));
        let sampler = self.options.sampler;
        // Pass-major inside the tile: every pixel takes POOL_PASS_SPP samples, then the light
        // pool is drawn again, so one pool serves a few samples of each pixel and the pool's
        // own variance stays a small part of a pixel's. Passes are aligned to POOL_PASS_SPP,
        // so the pilot and the rest draw their pools at the same samples an even render does.
        let mut pass_start = start;
        while pass_start < end {
            let pass_end = (pass_start - pass_start % POOL_PASS_SPP + POOL_PASS_SPP).min(end);
            active.retain(|&k| start + state.counts[k as usize] > pass_start);
            let pass_pixels = active.len();
            if pass_start % pool_samples == 0 || pass_start == start {
                // In the rest of an adaptive render, a pool for a handful of pixels costs more
                // than it saves: they draw directly. (The pilot, which is the whole of an even
                // render, always pools, as even renders did.)
                let pooled = pilot || pass_pixels >= POOL_MIN_PIXELS;
                state.pool = (samples_light && self.light.can_sample() && pooled).then(|| {
                    let pool_size = self.pool_size(pass_pixels, spp);
                    let stream = (tile as u64) << 32 | (pass_start / pool_samples) as u64;
                    let rng = &mut pixel_rng(seed ^ POOL_SEED_SALT, stream);
                    match sampler {
                        SamplerKind::Independent => LightPool::new(&self.light, pool_size, rng),
                        SamplerKind::Sobol => LightPool::net(&self.light, pool_size, rng),
                    }
                });
            }
            // Sample-major: the tile's pixels' sample `sample` as one batch. Each pixel draws
            // from its own sampler in the same order as one path at a time would (camera,
            // path, next camera, ...), so the image does not depend on the batching.
            for sample in pass_start..pass_end {
                active.retain(|&k| start + state.counts[k as usize] > sample);
                for &k in &active {
                    let samples = &mut state.samplers[k as usize];
                    let index = first + k as usize;
                    let (x, y) = ((index % w) as f32, (index / w) as f32);
                    samples.start_sample(sample);
                    let [jx, jy] = samples.get_2d(Slot::Camera);
                    rays[k as usize] = self.camera.ray(x + jx, y + jy);
                }
                let listed = (!uniform).then_some(&active[..]);
                shade(&rays, &mut state.samplers, state.pool.as_ref(), listed, &mut radiance, &mut segments);
                let sums = if pilot { &mut state.pilot } else { &mut state.rest };
                for &k in &active {
                    let (l, sums) = (radiance[k as usize], &mut sums[k as usize]);
                    sums.segments += segments[k as usize] as u64;
                    if l.is_finite() {
                        sums.add(l.as_dvec3());
                    } else {
                        bad += 1;
                    }
                }
                traced += active.len() as u64;
            }
            pass_start = pass_end;
            // A tile can take minutes at a huge spp: check for a stop between passes.
            if stop() {
                break;
            }
        }
        (bad, traced)
    }
}
