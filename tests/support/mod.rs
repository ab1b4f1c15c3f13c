//! Shared test helpers: maps made in code and small numeric utilities.
#![allow(dead_code)]

use envscope::HdrImage;

pub fn constant(w: usize, h: usize, v: f32) -> HdrImage {
    HdrImage::filled(w, h, [v, v, v])
}

/// A shipped scene (`assets/scenes/NAME.json`).
pub fn scene(name: &str) -> envscope::scene::Scene {
    envscope::scene::Scene::load(format!("{}/assets/scenes/{name}.json", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// `s` rendered at `w x h`.
pub fn small(mut s: envscope::scene::Scene, w: u32, h: u32) -> envscope::scene::Scene {
    s.image.width = w;
    s.image.height = h;
    s
}

/// Sky gradient with a 3x2-texel sun 100x brighter than the sky's mean.
pub fn sun_map() -> HdrImage {
    let mut img = gradient(64, 32);
    for (x, y) in [(40, 9), (41, 9), (42, 9), (40, 10), (41, 10), (42, 10)] {
        img.set(x, y, [150.0, 140.0, 120.0]);
    }
    img
}

/// Smooth sky: brighter toward +Y, coloured, with variation in u so orientation bugs show.
pub fn gradient(w: usize, h: usize) -> HdrImage {
    HdrImage::from_fn(w, h, |x, y| {
        let u = (x as f32 + 0.5) / w as f32;
        let v = (y as f32 + 0.5) / h as f32;
        [0.2 + 2.0 * (1.0 - v), 0.5 + u, 0.3 + 0.5 * (u * std::f32::consts::TAU).sin().abs()]
    })
}

/// Constant sky of `sky` with one texel `(x, y)` of `sun`.
pub fn hot_texel(w: usize, h: usize, x: usize, y: usize, sky: f32, sun: f32) -> HdrImage {
    let mut img = constant(w, h, sky);
    img.set(x, y, [sun, sun, sun]);
    img
}

/// Deterministic pseudo-random image (xorshift), values in [0, scale).
pub fn noise(w: usize, h: usize, seed: u64, scale: f32) -> HdrImage {
    let mut s = seed.max(1);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    let pixels = (0..w * h).map(|_| [next() * scale, next() * scale, next() * scale]).collect();
    HdrImage::from_pixels(w, h, pixels).unwrap()
}

pub fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-30)
}

/// PSNR in dB of two images after clamp + sRGB display encoding at exposure `ev`.
pub fn psnr_display(a: &HdrImage, b: &HdrImage, ev: f32) -> f64 {
    use envscope::tonemap::ToneMap;
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    let mut se = 0.0f64;
    for (p, q) in a.pixels().iter().zip(b.pixels()) {
        let p = ToneMap::Clamp.apply(*p, ev, 0.0);
        let q = ToneMap::Clamp.apply(*q, ev, 0.0);
        for k in 0..3 {
            se += ((p[k] - q[k]) as f64).powi(2);
        }
    }
    let mse = se / (3 * a.pixels().len()) as f64;
    10.0 * (1.0 / mse.max(1e-20)).log10()
}

pub fn temp_dir() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("envscope-test").tempdir().unwrap()
}

/// Independent reference for the equirect samplers: each texel's intended probability,
/// computed here from the map rather than read from the sampler's tables.
pub fn intended_texel_probs(img: &HdrImage, strategy: envscope::sampling::Strategy) -> Vec<f64> {
    use envscope::mapping::equirect::texel_solid_angle;
    use envscope::sampling::Strategy;
    let (w, h) = (img.width(), img.height());
    let (clean, _) = img.sanitized();
    let lum: Vec<f64> = clean.pixels().iter().map(|p| envscope::luminance(*p) as f64).collect();
    let omega: Vec<f64> = (0..h).map(|y| texel_solid_angle(w, h, y)).collect();
    let power: f64 = (0..w * h).map(|i| lum[i] * omega[i / w]).sum();
    let mean = power / (4.0 * std::f64::consts::PI);
    let weights: Vec<f64> = (0..w * h)
        .map(|i| {
            let y = i / w;
            match strategy {
                Strategy::Env | Strategy::Uniform => lum[i] * omega[y],
                Strategy::EnvClassic => lum[i] * (std::f64::consts::PI * (y as f64 + 0.5) / h as f64).sin(),
                Strategy::EnvCompensated => (lum[i] - mean).max(0.0) * omega[y],
            }
        })
        .collect();
    let total: f64 = weights.iter().sum();
    weights.iter().map(|x| x / total).collect()
}

/// Chi-square of `dirs` against the intended equirect texel distribution of `strategy`.
pub fn chi2_equirect(
    img: &HdrImage,
    strategy: envscope::sampling::Strategy,
    dirs: &[glam::Vec3],
    tests: usize,
) -> envscope::sampling::chi2::Chi2Result {
    use envscope::sampling::chi2::{self, Grid, WithinTexel};
    use envscope::sampling::Strategy;
    let grid = Grid::default();
    let probs = intended_texel_probs(img, strategy);
    let w = img.width();
    let within = if strategy == Strategy::EnvClassic { WithinTexel::Uv } else { WithinTexel::SolidAngle };
    let expected = chi2::expected_equirect_texels(&grid, w, img.height(), within, |x, y| probs[y * w + x]);
    chi2::test(&chi2::histogram(&grid, dirs), &expected, 0.01, tests)
}

/// Per-region means of a render (4x4-pixel regions, channels averaged; edge regions as large
/// as the image allows).
pub fn region_means(img: &HdrImage) -> Vec<f64> {
    let (w, h) = (img.width(), img.height());
    let mut out = Vec::new();
    for ry in (0..h).step_by(4) {
        for rx in (0..w).step_by(4) {
            let mut s = 0.0;
            let mut n = 0.0;
            for y in ry..(ry + 4).min(h) {
                for x in rx..(rx + 4).min(w) {
                    let p = img.get(x, y);
                    s += (p[0] + p[1] + p[2]) as f64 / 3.0;
                    n += 1.0;
                }
            }
            out.push(s / n);
        }
    }
    out
}

/// Means and variances (of one render) per region over several renders.
pub fn region_stats(renders: &[HdrImage]) -> (Vec<f64>, Vec<f64>) {
    let per: Vec<Vec<f64>> = renders.iter().map(region_means).collect();
    let k = per.len() as f64;
    let regions = per[0].len();
    let mean: Vec<f64> = (0..regions).map(|r| per.iter().map(|v| v[r]).sum::<f64>() / k).collect();
    let var: Vec<f64> =
        (0..regions).map(|r| per.iter().map(|v| (v[r] - mean[r]).powi(2)).sum::<f64>() / (k - 1.0)).collect();
    (mean, var)
}

/// The worst |z| and the sum of z^2 over regions of two sets of `k` renders each, from their
/// [`region_stats`].
pub fn region_z(
    a: &(Vec<f64>, Vec<f64>),
    b: &(Vec<f64>, Vec<f64>),
    k: usize,
    se_floor: impl Fn(f64) -> f64,
) -> (f64, f64) {
    let ((ma, va), (mb, vb)) = (a, b);
    let (mut worst, mut sum_z2) = (0.0f64, 0.0);
    for r in 0..ma.len() {
        let se = ((va[r] + vb[r]) / k as f64).sqrt().max(se_floor(ma[r]));
        let z = (ma[r] - mb[r]) / se;
        worst = worst.max(z.abs());
        sum_z2 += z * z;
    }
    (worst, sum_z2)
}
