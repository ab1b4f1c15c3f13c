//! Shared test helpers: maps made in code and small numeric utilities.
#![allow(dead_code)]

use envscope::HdrImage;

pub fn constant(w: usize, h: usize, v: f32) -> HdrImage {
    HdrImage::filled(w, h, [v, v, v])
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
