//! The bake as a glTF 2.0 image-based light: `ibl.gltf`, a complete minimal asset whose scene
//! uses the `EXT_lights_image_based` light, and the specular cube as one 4-channel RGBD PNG per
//! face per mip (`ibl_specular_m{m}_{face}.png`).
//!
//! Conventions, from the extension's text and from Babylon.js, the runtime it names:
//! - **Faces** in the order `+X, -X, +Y, -Y, +Z, -Z`, each in the standard cube orientation of
//!   [`crate::mapping::cube`] (KTX2 / OpenGL) and then flipped top to bottom (row `y` is written
//!   at `N - 1 - y`): the extension's "flipped about its vertical axis ... to correspond with
//!   glTF's texture space", read as Babylon.js reads it (its WebGL upload flips each face
//!   back). Checked in headless Chromium with Babylon.js 9.35: faces flipped this way load as
//!   an upright, seamless environment; mirrored left to right (the other reading of the text)
//!   they load upside down with visible seams between faces.
//! - **Mips**: level `m` of `N` holds GGX roughness `m / (N - 1)`, so the levels map evenly to
//!   roughness 0..1 and the last one holds roughness 1, which is how Babylon reads them
//!   (`lodGenerationScale = (N - 1) / log2(specularImageSize)`). A chain that does not reach
//!   roughness 1, or that skipped levels, is not written (an engine would read wrong lobes).
//! - **RGBD** exactly as Babylon's `toRGBD` / `fromRGBD`: with `m` the largest channel,
//!   `D = min(floor(max(255 / m, 1)), 255) / 255` goes in alpha and the colour is stored as
//!   `(c D)^(1/2.2)` in 8 bits; it reads back as `c = rgb^2.2 / D`. The range is 0..255 (a sun
//!   above that is clamped, and [`GltfReport`] counts it). Where the largest channel is at least
//!   1, it is stored in the top half of the 8-bit range and reads back within 0.6%.
//! - **`irradianceCoefficients`**: 9 RGB coefficients of *irradiance*, `E(n) = sum c_i Y_i(n)`
//!   (Babylon divides by pi for Lambertian radiance), real SH in the order
//!   `[L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22]` with `Y00 = 0.282095`,
//!   `Y1-1 = 0.488603 y`, `Y10 = 0.488603 z`, `Y11 = 0.488603 x`, `Y2-2 = 1.092548 xy`,
//!   `Y2-1 = 1.092548 yz`, `Y20 = 0.315392 (3z^2 - 1)`, `Y21 = 1.092548 xz`,
//!   `Y22 = 0.546274 (x^2 - y^2)`, in glTF's axes (right-handed, +Y up: envscope's own), with
//!   the bake's SH deringing window applied (see `sh9.json`).

use super::prefilter::Mip;
use super::sh::ShIrradiance;
use crate::error::{Error, ErrorKind, WithPath};
use crate::image::{luminance, HdrImage, Rgb};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The glTF file a bake writes.
pub const GLTF_NAME: &str = "ibl.gltf";
/// The largest value RGBD holds (`D = 1/255`).
pub const RGBD_MAX: f32 = 255.0;
const GAMMA: f32 = 2.2;
const FACE_NAMES: [&str; 6] = ["px", "nx", "py", "ny", "pz", "nz"];

/// The PNG holding face `face` of mip `level`.
pub fn image_name(level: usize, face: usize) -> String {
    format!("ibl_specular_m{level}_{}.png", FACE_NAMES[face])
}

/// One colour as RGBD bytes (Babylon's `toRGBD`, quantised to 8 bits), and whether it was
/// clamped to [`RGBD_MAX`]. Negative and NaN channels read as 0.
pub fn rgbd_encode(c: Rgb) -> ([u8; 4], bool) {
    let clamped = c.iter().any(|&v| v > RGBD_MAX);
    let c = c.map(|v| if v.is_nan() { 0.0 } else { v.clamp(0.0, RGBD_MAX) });
    let m = c[0].max(c[1]).max(c[2]).max(1e-7);
    let d_int = (RGBD_MAX / m).max(1.0).floor().min(255.0);
    let d = d_int / 255.0;
    let q = |v: f32| ((v * d).powf(1.0 / GAMMA).clamp(0.0, 1.0) * 255.0).round() as u8;
    ([q(c[0]), q(c[1]), q(c[2]), d_int as u8], clamped)
}

/// RGBD bytes back to linear colour (Babylon's `fromRGBD`). Alpha 0 (no valid RGBD texel) reads
/// as black rather than dividing by zero.
pub fn rgbd_decode(p: [u8; 4]) -> Rgb {
    if p[3] == 0 {
        return [0.0; 3];
    }
    let d = p[3] as f32 / 255.0;
    let f = |v: u8| (v as f32 / 255.0).powf(GAMMA) / d;
    [f(p[0]), f(p[1]), f(p[2])]
}

/// The largest relative error of the largest channel `m` after an RGBD round trip (half an
/// 8-bit step of the gamma-encoded value), for `m` in `(0, 255]`.
pub fn rgbd_error_bound(m: f32) -> f32 {
    let d = (RGBD_MAX / m.max(1e-7)).max(1.0).floor().min(255.0) / 255.0;
    GAMMA * (0.5 / 255.0) / (m * d).powf(1.0 / GAMMA)
}

/// Face `img` as an RGBD PNG (flipped top to bottom), and what the encoding did; the read-back
/// error counts the texels above `floor` luminance that RGBD's range holds.
fn encode_face(img: &HdrImage, floor: f64) -> Result<(Vec<u8>, FaceStats), ErrorKind> {
    let (w, h) = (img.width(), img.height());
    let mut bytes = vec![0u8; w * h * 4];
    let mut stats = FaceStats::default();
    for y in 0..h {
        for x in 0..w {
            let c = img.get(x, y);
            let (p, clamped) = rgbd_encode(c);
            let o = ((h - 1 - y) * w + x) * 4;
            bytes[o..o + 4].copy_from_slice(&p);
            let lum = luminance(c).max(0.0) as f64;
            let back = luminance(rgbd_decode(p)) as f64;
            stats.power += lum;
            if clamped {
                stats.clamped_texels += 1;
                stats.clamped_power += lum - back;
            } else if lum > floor {
                let rel = (back - lum).abs() / lum;
                stats.rel_sum += rel;
                stats.rel_n += 1;
                stats.rel_max = stats.rel_max.max(rel);
            }
            stats.brightest = stats.brightest.max(c[0].max(c[1]).max(c[2]));
        }
    }
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &bytes,
        w as u32,
        h as u32,
        image::ExtendedColorType::Rgba8,
    )
    .map_err(|e| ErrorKind::Invalid(format!("PNG encoding failed: {e}")))?;
    Ok((png, stats))
}

#[derive(Default)]
struct FaceStats {
    power: f64,
    clamped_texels: usize,
    clamped_power: f64,
    brightest: f32,
    /// Relative luminance error of the read-back texels counted: sum, count, largest.
    rel_sum: f64,
    rel_n: usize,
    rel_max: f64,
}

/// What the glTF export wrote, what it cost and the error RGBD adds, read back as Babylon reads it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GltfReport {
    pub file: String,
    /// The PNGs it references (6 per level), all written.
    pub images: Vec<String>,
    pub levels: usize,
    pub specular_image_size: usize,
    pub lowest_face: usize,
    /// Splitting, mirroring, RGBD and PNG encoding of every face.
    pub encode_seconds: f64,
    /// Mean and largest relative luminance error of the read-back texels that RGBD's range holds
    /// (those above 1e-3 of their level's mean luminance).
    pub mean_relative_error: f64,
    pub max_relative_error: f64,
    /// Texels with a channel above [`RGBD_MAX`], clamped to it, and the share of the chain's
    /// luminance they lose.
    pub clamped_texels: usize,
    pub clamped_power_share: f64,
    /// The largest channel value in the chain.
    pub brightest: f32,
}

/// Why a bake can't be written as an `EXT_lights_image_based` light, if it can't.
pub fn unwritable(mips: &[Option<Mip>], size: usize, sh: Option<&ShIrradiance>) -> Option<String> {
    if sh.is_none() {
        return Some("the extension requires irradianceCoefficients and the plan skipped SH9".into());
    }
    if mips.iter().all(Option::is_none) {
        return Some("the extension requires specular images and the plan skipped every specular level".into());
    }
    let skipped: Vec<String> =
        mips.iter().enumerate().filter(|(_, m)| m.is_none()).map(|(i, _)| i.to_string()).collect();
    if !skipped.is_empty() {
        return Some(format!(
            "the extension maps its levels evenly to roughness 0..1 and the plan skipped level(s) {} (the \
             scene's materials do not use them); bake without --scene for an engine-readable chain",
            skipped.join(", ")
        ));
    }
    if mips.len() < 2 {
        return Some("a one-level chain holds roughness 0 only; the extension's last level is roughness 1".into());
    }
    if !size.is_power_of_two() {
        return Some(format!("the extension requires power-of-two faces and --size is {size}"));
    }
    None
}

/// Write `ibl.gltf` and its PNGs into `dir`: `faces` is the whole chain, every level baked
/// (the caller checked [`unwritable`]), `size` its level-0 face. `extras` goes into the asset's
/// `extras.envscope` (bake id, source hash).
pub fn export(
    faces: &[[HdrImage; 6]],
    size: usize,
    sh: &ShIrradiance,
    dir: &Path,
    extras: serde_json::Value,
    files: &mut Vec<PathBuf>,
) -> Result<GltfReport, Error> {
    let t0 = Instant::now();
    // The error counts texels above 1e-3 of their level's mean luminance.
    let floors: Vec<f64> = faces
        .iter()
        .map(|level| {
            let texels = level.iter().map(|f| f.pixels().len()).sum::<usize>().max(1);
            let sum: f64 = level.iter().flat_map(|f| f.pixels()).map(|c| luminance(*c).max(0.0) as f64).sum();
            1e-3 * sum / texels as f64
        })
        .collect();
    let jobs: Vec<(usize, usize)> = (0..faces.len()).flat_map(|m| (0..6).map(move |f| (m, f))).collect();
    let encoded: Vec<(Vec<u8>, FaceStats)> =
        jobs.par_iter().map(|&(m, f)| encode_face(&faces[m][f], floors[m])).collect::<Result<_, _>>().with_path(dir)?;
    let encode_seconds = t0.elapsed().as_secs_f64();
    let mut images = Vec::new();
    for (&(m, f), (png, _)) in jobs.iter().zip(&encoded) {
        let name = image_name(m, f);
        let path = dir.join(&name);
        crate::io::write_atomic(&path, png)?;
        files.push(path);
        images.push(name);
    }
    let stats = || encoded.iter().map(|e| &e.1);
    let power: f64 = stats().map(|s| s.power).sum();
    let clamped_power: f64 = stats().map(|s| s.clamped_power).sum();
    let rel_n: usize = stats().map(|s| s.rel_n).sum();
    let rel_sum: f64 = stats().map(|s| s.rel_sum).sum();
    let levels = faces.len();
    let light = json!({
        "name": "envscope",
        "rotation": [0.0, 0.0, 0.0, 1.0],
        "intensity": 1.0,
        "irradianceCoefficients": sh.irradiance_coefficients(),
        "specularImageSize": size,
        "specularImages": (0..levels).map(|m| (0..6).map(|f| m * 6 + f).collect::<Vec<_>>()).collect::<Vec<_>>(),
    });
    let doc = json!({
        "asset": {
            "version": "2.0",
            "generator": concat!("envscope ", env!("CARGO_PKG_VERSION")),
            "extras": {"envscope": extras},
        },
        "extensionsUsed": ["EXT_lights_image_based"],
        "extensions": {"EXT_lights_image_based": {"lights": [light]}},
        "scene": 0,
        "scenes": [{"name": "image-based light", "extensions": {"EXT_lights_image_based": {"light": 0}}}],
        "images": images.iter().map(|n| json!({"uri": n, "mimeType": "image/png"})).collect::<Vec<_>>(),
    });
    let path = dir.join(GLTF_NAME);
    crate::io::write_atomic(&path, serde_json::to_string_pretty(&doc).expect("json").as_bytes())?;
    files.push(path);
    Ok(GltfReport {
        file: GLTF_NAME.to_string(),
        images,
        levels,
        specular_image_size: size,
        lowest_face: faces.last().map_or(0, |f| f[0].width()),
        encode_seconds,
        mean_relative_error: rel_sum / rel_n.max(1) as f64,
        max_relative_error: stats().map(|s| s.rel_max).fold(0.0, f64::max),
        clamped_texels: stats().map(|s| s.clamped_texels).sum(),
        clamped_power_share: if power > 0.0 { clamped_power / power } else { 0.0 },
        brightest: stats().map(|s| s.brightest).fold(0.0, f32::max),
    })
}

/// Read one of the PNGs back as linear colour in the cube's own orientation (the flip
/// undone): what an engine that follows the extension gets.
pub fn read_face(path: &Path) -> Result<HdrImage, Error> {
    let img =
        image::open(path).map_err(|e| Error::new(path, ErrorKind::Invalid(format!("not a PNG: {e}"))))?.to_rgba8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(HdrImage::from_fn(w, h, |x, y| rgbd_decode(img.get_pixel(x as u32, (h - 1 - y) as u32).0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgbd_round_trip_stays_within_its_bound() {
        for &m in &[1e-3f32, 0.01, 0.1, 0.5, 0.999, 1.0, 1.5, 7.3, 63.9, 128.0, 200.0, 255.0] {
            for mix in [[1.0, 0.5, 0.25], [0.2, 1.0, 0.9], [0.0, 0.0, 1.0]] {
                let c = mix.map(|k: f32| k * m);
                let (p, clamped) = rgbd_encode(c);
                assert!(!clamped);
                let back = rgbd_decode(p);
                let bound = rgbd_error_bound(m);
                for i in 0..3 {
                    assert!((back[i] - c[i]).abs() <= bound * m * 1.01 + 1e-9, "{c:?} -> {back:?} (bound {bound})");
                }
            }
        }
        assert!(rgbd_error_bound(1.0) < 0.006 && rgbd_error_bound(254.0) < 0.006);
    }

    #[test]
    fn rgbd_clamps_the_sun_and_never_makes_nan() {
        let (p, clamped) = rgbd_encode([3.3e4, 2.0e4, 1.0e4]);
        assert!(clamped);
        assert_eq!(p[3], 1);
        assert!((rgbd_decode(p)[0] - 255.0).abs() < 1e-3);
        for c in [[f32::NAN, 1.0, 2.0], [-1e-3, 0.5, 0.0], [0.0; 3], [f32::INFINITY, 0.0, 0.0]] {
            let back = rgbd_decode(rgbd_encode(c).0);
            assert!(back.iter().all(|v| v.is_finite() && *v >= 0.0), "{c:?} -> {back:?}");
        }
        assert_eq!(rgbd_decode([10, 20, 30, 0]), [0.0; 3]);
    }
}
