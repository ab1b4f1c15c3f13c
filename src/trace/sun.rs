//! Sun lights: disks of uniform radiance at infinity ([`crate::scene::SunDesc`]), each sampled
//! uniformly in its cone with an exact pdf.
//!
//! The suns are lights beside the map: radiance from a direction is the map's plus every sun's
//! whose cone holds it. Each light has its own estimator: the map's next-event estimation by its
//! sampler, and one shadow ray per sun per shading point (every sun, not one picked: with a few
//! softboxes on all sides, picking one by power wasted most draws on lights behind the surface).
//! Under `mis` each sun is weighted against BSDF sampling with the power heuristic on its own
//! pdf `1 / Omega`; the lights carry different radiance, so their estimates add without a
//! weight between them.
//!
//! Conventions: a sun's `direction` is in the map's frame, turned with `env.rotation_y_deg`
//! and scaled by `env.scale` like the map. A cone of half-angle `a` has solid angle
//! `2 pi (1 - cos a)`, with `1 - cos a = 2 sin^2(a / 2)` computed in f64 so that a 0.01-degree
//! sun keeps its digits.

use crate::sampling::warp::cone_direction;
use crate::scene::SunDesc;
use glam::Vec3;

/// One sun in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sun {
    /// Unit vector toward the sun's centre (world).
    pub dir: Vec3,
    pub cos_max: f32,
    /// `1 - cos_max`, computed without cancellation.
    pub one_minus_cos: f32,
    pub radiance: Vec3,
}

impl Sun {
    #[inline]
    pub fn solid_angle(&self) -> f32 {
        std::f32::consts::TAU * self.one_minus_cos
    }

    /// Whether `d` (unit, world) is inside the cone. The cone's edge is compared on
    /// `1 - cos`, since for a small sun `cos` sits within a few ulps of 1.
    /// Mirror: `fn sun_contains` in shaders/common.wgsl.
    #[inline]
    pub fn contains(&self, d: Vec3) -> bool {
        // |d - c|^2 = 2 (1 - cos): exact where the dot product rounds to 1.
        let chord2 = (d - self.dir).length_squared();
        0.5 * chord2 <= self.one_minus_cos
    }

    /// Density over solid angle of [`Self::sample`]: `1 / Omega`.
    #[inline]
    pub fn pdf(&self) -> f32 {
        1.0 / self.solid_angle()
    }

    /// A direction uniformly in the cone (`cos theta = 1 - u0 (1 - cos a)`, so `1 - cos theta`
    /// is exact for small cones).
    /// Mirror: `fn sun_sample` in shaders/common.wgsl.
    pub fn sample(&self, u: [f32; 2]) -> Vec3 {
        cone_direction(self.dir, u[0] * self.one_minus_cos, std::f32::consts::TAU * u[1])
    }
}

/// The scene's suns, ready to evaluate and sample.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SunLights {
    pub suns: Vec<Sun>,
}

impl SunLights {
    /// Suns of `descs` (in the map's frame) turned to world space by `to_world` and scaled.
    /// Suns with no radiance are left out.
    pub fn new(descs: &[SunDesc], scale: f32, to_world: impl Fn(Vec3) -> Vec3) -> SunLights {
        let scale = if scale.is_finite() { scale.max(0.0) } else { 0.0 };
        let suns: Vec<Sun> = descs
            .iter()
            .filter_map(|s| {
                let dir = to_world(Vec3::from(s.direction).try_normalize()?);
                let one_minus_cos = s.one_minus_cos();
                let radiance = Vec3::from(s.radiance).max(Vec3::ZERO) * scale;
                let radiance = radiance.min(Vec3::splat(super::env::MAX_RADIANCE));
                (radiance.max_element() > 0.0).then_some(Sun {
                    dir,
                    cos_max: (1.0 - one_minus_cos) as f32,
                    one_minus_cos: one_minus_cos as f32,
                    radiance,
                })
            })
            .collect();
        SunLights { suns }
    }

    /// The suns of `scene`, turned by `env.rotation_y_deg` as [`super::env::EnvLight::to_world`]
    /// turns the map, and scaled by `env.scale` (the CPU and GPU tracers both build them here).
    pub fn of_scene(scene: &crate::scene::Scene) -> SunLights {
        let (sin_r, cos_r) = scene.env.rotation_y_deg.to_radians().sin_cos();
        SunLights::new(&scene.suns(), scene.env.scale, |d| super::env::rotate_to_world(cos_r, sin_r, d))
    }

    pub fn is_empty(&self) -> bool {
        self.suns.is_empty()
    }

    /// Radiance of the suns from world direction `d` (unit).
    /// Mirror: `fn suns_eval` in shaders/common.wgsl.
    #[inline]
    pub fn eval(&self, d: Vec3) -> Vec3 {
        self.eval_weighted(d, |_| 1.0)
    }

    /// Radiance of the suns from `d` found by a BSDF-sampled ray, each sun's weighted by
    /// `weight(its pdf)` (the power heuristic against the BSDF's density under `mis`).
    /// Mirror: `fn suns_eval_mis` in shaders/common.wgsl.
    #[inline]
    pub fn eval_weighted(&self, d: Vec3, weight: impl Fn(f32) -> f32) -> Vec3 {
        let mut l = Vec3::ZERO;
        for s in &self.suns {
            if s.contains(d) {
                l += s.radiance * weight(s.pdf());
            }
        }
        l
    }
}
