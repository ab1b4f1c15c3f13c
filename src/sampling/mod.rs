//! Sampling: piecewise-constant distributions ([`distribution`]), alias tables ([`alias`]),
//! warps ([`warp`]), environment-map samplers ([`env`](mod@env)), the chi-square harness ([`chi2`]),
//! checking another renderer's samples with a diagnosis of the classic bugs ([`check`]), QMC
//! points ([`qmc`]), and estimators that report their error with the time they took.
//!
//! Randomness: every routine takes a seed; streams are split per chunk of samples (PCG32
//! with the chunk index as the stream), so results do not depend on the thread count.

pub mod alias;
pub mod batch;
pub mod bilinear;
pub mod check;
pub mod chi2;
pub mod distribution;
pub mod env;
pub mod qmc;
pub mod warp;

pub use env::{Backend, EnvSample, EnvSampler, Strategy};

use crate::image::HdrImage;
use crate::mapping::Layout;
use glam::Vec3;
use rand::Rng;
use rand_pcg::Pcg32;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Samples per independent random stream.
pub const CHUNK: usize = 1 << 14;

/// The random stream for chunk `chunk` of a run with `seed`.
pub fn rng_for(seed: u64, chunk: u64) -> Pcg32 {
    Pcg32::new(seed ^ 0x853c_49e6_748f_ea9b, (chunk << 1) | 1)
}

/// A uniform point in `[0,1)^2` (f64).
#[inline]
pub fn next_2d(rng: &mut Pcg32) -> [f64; 2] {
    [rng.random::<f64>(), rng.random::<f64>()]
}

/// Draw `n` samples with `seed`, in parallel and deterministically.
pub fn draw(sampler: &EnvSampler, n: usize, seed: u64) -> Vec<EnvSample> {
    let mut out = vec![EnvSample { direction: Vec3::Y, pdf: 0.0 }; n];
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, chunk)| {
        let mut rng = rng_for(seed, c as u64);
        let u: Vec<[f64; 2]> = (0..chunk.len()).map(|_| next_2d(&mut rng)).collect();
        sampler.sample_into(&u, chunk);
    });
    out
}

/// Nearest-texel sanitized luminance of a map in any layout: the integrand of the power
/// estimators, piecewise constant exactly like the sampling distributions.
///
/// It reads the map itself (sanitizing each texel it reads) rather than a luminance copy: a
/// 16K map's copy would be another 512 MB.
pub struct LuminanceLookup<'a> {
    layout: Layout,
    img: &'a HdrImage,
    inf_replacement: f32,
}

impl<'a> LuminanceLookup<'a> {
    pub fn new(img: &'a HdrImage, layout: Layout) -> Self {
        Self { layout, img, inf_replacement: img.inf_replacement() }
    }

    #[inline]
    pub fn at(&self, d: Vec3) -> f32 {
        let (x, y) = self.layout.texel_of_dir(self.img.width(), self.img.height(), d);
        let p = self.img.get(x, y);
        crate::image::luminance(p.map(|c| crate::image::sanitize_channel(c, self.inf_replacement)))
    }
}

/// A Monte Carlo estimate with its error and cost.
#[derive(Clone, Debug, Serialize)]
pub struct Estimate {
    pub strategy: Strategy,
    pub n: usize,
    pub mean: f64,
    /// Sample variance of one sample's contribution.
    pub variance: f64,
    /// Standard error of the mean.
    pub std_error: f64,
    /// Exact value, when known.
    pub reference: Option<f64>,
    /// `(mean - reference) / reference`.
    pub relative_error: Option<f64>,
    /// Wall time of drawing and evaluating the samples (table building excluded; see the
    /// sampler's build report).
    pub seconds: f64,
    /// `1 / (relative variance x seconds)`: higher is better at equal time.
    pub efficiency: Option<f64>,
}

/// Estimate the map's total power (integral of sanitized luminance over the sphere) with `n`
/// samples. `env-compensated` is not unbiased on its own (it never draws texels below the
/// mean), so it is combined with uniform sphere sampling as a one-sample MIS mixture (each
/// sample picks one of the two with probability 1/2, balance heuristic), which is how
/// compensation is meant to be used.
pub fn estimate_power(
    sampler: &EnvSampler,
    lookup: &LuminanceLookup,
    n: usize,
    seed: u64,
    reference: Option<f64>,
) -> Estimate {
    let t0 = Instant::now();
    let compensated = sampler.report().used == Strategy::EnvCompensated;
    let chunks = n.div_ceil(CHUNK);
    let (sum, sum_sq) = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let mut rng = rng_for(seed, c as u64);
            let count = CHUNK.min(n - c * CHUNK);
            let mut s = 0.0f64;
            let mut s2 = 0.0f64;
            for _ in 0..count {
                let u = next_2d(&mut rng);
                let (d, pdf) = if compensated {
                    let d = if rng.random::<f64>() < 0.5 {
                        sampler.sample(u).direction
                    } else {
                        warp::sample_uniform_sphere([u[0] as f32, u[1] as f32])
                    };
                    (d, 0.5 * sampler.pdf(d) as f64 + 0.5 * warp::UNIFORM_SPHERE_PDF as f64)
                } else {
                    let smp = sampler.sample(u);
                    (smp.direction, smp.pdf as f64)
                };
                if pdf > 0.0 {
                    let f = lookup.at(d) as f64 / pdf;
                    s += f;
                    s2 += f * f;
                }
            }
            (s, s2)
        })
        .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let seconds = t0.elapsed().as_secs_f64();
    let nf = n.max(1) as f64;
    let mean = sum / nf;
    let variance = if n > 1 { ((sum_sq - sum * sum / nf) / (nf - 1.0)).max(0.0) } else { 0.0 };
    let std_error = (variance / nf).sqrt();
    let relative_error = reference.filter(|r| *r > 0.0).map(|r| (mean - r) / r);
    let efficiency = reference.filter(|r| *r > 0.0).and_then(|r| {
        let rel_var = variance / nf / (r * r);
        (rel_var > 0.0 && seconds > 0.0).then(|| 1.0 / (rel_var * seconds))
    });
    Estimate {
        strategy: sampler.report().used,
        n,
        mean,
        variance,
        std_error,
        reference,
        relative_error,
        seconds,
        efficiency,
    }
}
