//! Light tracing of caustics, a third way (next to BSDF and light sampling) to find the paths
//! a unidirectional path tracer samples worst: light from the environment reflected by a glossy
//! or mirror sphere (a *caster*) onto a diffuse surface the camera sees. The path tracer finds
//! such a path only when the diffuse point's cosine-sampled ray happens to hit the part of the
//! caster that reflects a small bright light toward it (a firefly); the light tracer starts at
//! the light, so it finds the caustic where it falls and connects it to the camera.
//!
//! The family: paths `camera -> x1 -> x2 -> environment` where `x1`, the camera ray's first
//! hit, is diffuse and `x2` is on a caster. Three strategies sample it, and the power
//! heuristic over all three weights each (Veach 1997), so the estimate stays unbiased and each
//! part of the family goes to the strategy that samples it best:
//! - path tracing, BSDF sampling at `x2`: `n pc(x1) cos1/pi cos2o/d^2 p_bsdf(x2: wo -> w)`,
//! - path tracing, light sampling at `x2`: `n pc(x1) cos1/pi cos2o/d^2 p_env(w)`,
//! - light tracing: `N p_env(w) cos2l/(pi R^2) p_bsdf(x2: w -> wo) cos1/d^2`,
//!
//! with `n` the spp, `N` the render's light paths, `pc` the camera's area density of a pixel
//! sample at `x1` ([`camera_area_density`]), `w` the direction from `x2` to the environment,
//! `wo` from `x2` to `x1`, `cos2l = n2.w`, `cos2o = n2.wo`, `cos1 = n1.(-wo)`, `d = |x1 - x2|`
//! and `R` the radius of the disk the light paths start from (the casters' bounding sphere's,
//! perpendicular to `w`). Relative to the path tracer's common factor the light tracer's
//! density is `p_env(w)` times [`light_tracing_factor`]. A mirror's delta lobe enters both
//! reflections with density 1 (a reflection is an isometry), and light sampling never reaches
//! it. Everything outside the family (longer paths, a glossy `x1`, a second caster bounce) is
//! the path tracer's alone.
//!
//! The light paths draw their own random numbers (PCG32 streams per batch of
//! [`PATHS_PER_BATCH`], independent of the sampler and of the thread count), and their splats
//! are added in batch order, so a render still depends on its seed only.

use super::geometry::Sphere;
use super::material::Bsdf;
use super::render::Camera;
use glam::Vec3;

/// Light paths per camera sample (`N = LIGHT_PATHS_PER_SAMPLE x spp x pixels`). Measured
/// (256 spp, pairs of seeds, variance x seconds against none): balls under sunset 0.025: 1.39x,
/// 0.05: 1.42x, 0.1: 1.41x, 0.25: 1.28x; the f0 = 1 grid under studio 0.025: 1.36x, 0.05: 1.39x,
/// 0.1: 1.37x. A twentieth of a light path per camera path costs 3-8% of the render.
pub const LIGHT_PATHS_PER_SAMPLE: f64 = 0.05;

/// Light paths one batch traces from one random stream.
pub const PATHS_PER_BATCH: u64 = 16384;

/// Entries of the light pool one batch draws its paths' directions from.
pub const POOL_ENTRIES: usize = 1024;

/// Batches traced between two merges of their splats (and two checks for a stop).
pub const BATCHES_PER_ROUND: u64 = 64;

/// Salt of the light paths' random streams.
pub const LIGHT_PATH_SALT: u64 = 0x6361_7573_7469_6373;

/// Which spheres cast caustics and where the light paths start.
#[derive(Clone, Debug, PartialEq)]
pub struct CausticPlan {
    /// Per material: whether it is a caster's (a glossy or mirror sphere's).
    pub casters: Vec<bool>,
    /// Bounding sphere of the casters: light paths start on its disk perpendicular to the
    /// light's direction.
    pub center: Vec3,
    pub radius: f32,
}

impl CausticPlan {
    /// The plan for `spheres` (materials indexed into `bsdfs`), or why there is none: light
    /// tracing needs a sampled environment, a caster, a diffuse surface and paths of at least
    /// three segments (camera, diffuse, caster).
    pub fn new(spheres: &[Sphere], bsdfs: &[Bsdf], max_depth: u32) -> Result<CausticPlan, &'static str> {
        if max_depth < 3 {
            return Err("max_depth below 3: no path reaches a caustic");
        }
        if !bsdfs.iter().any(|b| matches!(b, Bsdf::Diffuse { .. })) {
            return Err("no diffuse surface to receive a caustic");
        }
        let mut casters = vec![false; bsdfs.len()];
        let mut members = Vec::new();
        for s in spheres {
            if !matches!(bsdfs[s.material], Bsdf::Diffuse { .. }) && s.radius > 0.0 && s.center.is_finite() {
                casters[s.material] = true;
                members.push(s);
            }
        }
        if members.is_empty() {
            return Err("no glossy or mirror sphere to cast a caustic");
        }
        let (lo, hi) =
            members.iter().fold((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)), |(lo, hi), s| {
                (lo.min(s.center - s.radius), hi.max(s.center + s.radius))
            });
        let center = (lo + hi) * 0.5;
        // Enlarged by a part in a thousand so no caster's rim falls outside by rounding.
        let radius = members.iter().map(|s| (s.center - center).length() + s.radius).fold(0.0f32, f32::max) * 1.001;
        if !(radius.is_finite() && radius > 0.0) {
            return Err("the casters have no finite bound");
        }
        Ok(CausticPlan { casters, center, radius })
    }

    pub fn is_caster(&self, material: usize) -> bool {
        self.casters.get(material).copied().unwrap_or(false)
    }
}

/// `N / n`: a render's light paths per spp. The camera paths' weights and the light paths'
/// must use the same value, or the three weights of a path no longer sum to one.
#[inline]
pub fn paths_per_spp(light_paths: u64, spp: u32) -> f32 {
    (light_paths as f64 / spp.max(1) as f64) as f32
}

/// The camera's density of one pixel sample's first hit at `point` (normal `normal`) per unit
/// area, and the pixel position it projects to; `None` behind the camera, outside the image or
/// on a face turned away. A pixel sample is uniform over the pixel on the image plane at
/// distance 1 (`dA_plane = dw / cos^3`), so per unit area at the point it is
/// `cos_point / (A_pixel cos_camera^3 dist^2)`.
#[inline]
pub fn camera_area_density(camera: &Camera, point: Vec3, normal: Vec3) -> Option<(f32, f32, f32)> {
    let d = point - camera.origin;
    let depth = d.dot(camera.forward);
    let dist2 = d.length_squared();
    if !(depth > 0.0 && dist2 > 0.0) {
        return None;
    }
    let dist = dist2.sqrt();
    let cos_point = -normal.dot(d) / dist;
    if cos_point <= 0.0 {
        return None;
    }
    let px = (d.dot(camera.right) / depth / camera.half_x + 1.0) * 0.5 * camera.width;
    let py = (1.0 - d.dot(camera.up) / depth / camera.half_y) * 0.5 * camera.height;
    if !(px >= 0.0 && px < camera.width && py >= 0.0 && py < camera.height) {
        return None;
    }
    let density = camera_density(camera, cos_point, depth / dist, dist2);
    (density > 0.0).then_some((px, py, density))
}

/// [`camera_area_density`] from the angles and distance alone (what a camera ray's hit knows):
/// `cos_point / (A_pixel cos_camera^3 dist^2)`; 0 where not finite and positive.
#[inline]
pub fn camera_density(camera: &Camera, cos_point: f32, cos_camera: f32, dist2: f32) -> f32 {
    let pixel_area = 4.0 * camera.half_x * camera.half_y / (camera.width * camera.height);
    let density = cos_point / (pixel_area * cos_camera * cos_camera * cos_camera * dist2);
    if density.is_finite() && density > 0.0 {
        density
    } else {
        0.0
    }
}

/// The light tracer's density of a family path over the path tracer's common factor, per
/// unit of `p_env(w)` (see the module docs): `(N/n) cos2l p_bsdf(w -> wo) / (R^2 pc cos2o)`.
/// `paths_per_spp`: `N/n`; `pdf_adjoint`: the caster's density of reflecting light from `w`
/// toward `x1` (1 for a mirror). Zero where the path tracer's factor is not positive.
#[inline]
pub fn light_tracing_factor(
    paths_per_spp: f32,
    cos_light: f32,
    pdf_adjoint: f32,
    radius: f32,
    camera_density: f32,
    cos_out: f32,
) -> f32 {
    let denominator = radius as f64 * radius as f64 * camera_density as f64 * cos_out as f64;
    if denominator.is_nan() || denominator <= 0.0 {
        return 0.0;
    }
    let f = paths_per_spp as f64 * cos_light.max(0.0) as f64 * pdf_adjoint.max(0.0) as f64 / denominator;
    if f.is_finite() {
        f as f32
    } else {
        f32::MAX
    }
}

/// Power-heuristic weight (exponent 2) of the strategy of density `p_this` against two others,
/// in f64 (a sun's densities reach 1e8 and their squares overflow f32); 0 when all are zero.
#[inline]
pub fn power_heuristic3(p_this: f32, p_other: f32, p_third: f32) -> f32 {
    let (a, b, c) = (p_this as f64, p_other as f64, p_third as f64);
    let (a2, b2, c2) = (a * a, b * b, c * c);
    let sum = a2 + b2 + c2;
    if sum > 0.0 && sum.is_finite() {
        (a2 / sum) as f32
    } else if sum.is_infinite() {
        // Only the largest matters.
        let max = a.max(b).max(c);
        if a == max {
            1.0 / [a, b, c].iter().filter(|&&x| x == max).count() as f32
        } else {
            0.0
        }
    } else {
        0.0
    }
}
