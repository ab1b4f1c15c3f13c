//! Rays against the tracer's primitives: spheres and the ground disk (facing +Y).
//!
//! Every primitive reports its outward (front) normal; whether a hit is on the front is the
//! integrator's business (materials are one-sided). Secondary rays start a small,
//! scale-relative distance off the surface along the normal ([`offset_origin`]) rather than
//! relying on a `t_min`, so grazing rays neither self-intersect nor skip thin gaps.

use crate::scene::{Material, Scene};
use glam::Vec3;

/// A ray with a unit direction.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

/// The nearest intersection along a ray.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub point: Vec3,
    /// Outward unit normal of the primitive (front side).
    pub normal: Vec3,
    /// Index into [`Geometry::materials`].
    pub material: usize,
}

/// A sphere with outward normals.
#[derive(Clone, Copy, Debug)]
pub struct Sphere {
    pub center: Vec3,
    pub radius: f32,
    pub material: usize,
}

/// A disk in the plane `y = center.y`, facing +Y.
#[derive(Clone, Copy, Debug)]
pub struct Disk {
    pub center: Vec3,
    pub radius2: f32,
    pub material: usize,
}

/// The scene's primitives and materials.
#[derive(Clone, Debug)]
pub struct Geometry {
    spheres: Vec<Sphere>,
    /// The spheres in spatially compact groups of at most [`GROUP_SIZE`], each behind a
    /// bounding sphere (see [`SphereGroup`]).
    groups: Vec<SphereGroup>,
    disk: Option<Disk>,
    pub materials: Vec<Material>,
    /// Human-readable name of each material's owner (`spheres[2]`, `ground`).
    pub owners: Vec<String>,
}

impl Geometry {
    pub fn from_scene(scene: &Scene) -> Geometry {
        let mut materials = Vec::new();
        let mut owners = Vec::new();
        let mut spheres = Vec::new();
        for (i, s) in scene.spheres.iter().enumerate() {
            if let Ok(m) = s.material.resolve() {
                spheres.push(Sphere { center: Vec3::from(s.center), radius: s.radius, material: materials.len() });
                materials.push(m);
                owners.push(format!("spheres[{i}]"));
            }
        }
        let disk = scene.ground.as_ref().and_then(|g| {
            let m = g.material.resolve().ok()?;
            materials.push(m);
            owners.push("ground".into());
            Some(Disk { center: Vec3::from(g.center), radius2: g.radius * g.radius, material: materials.len() - 1 })
        });
        let groups = SphereGroup::partition(&spheres);
        Geometry { spheres, groups, disk, materials, owners }
    }

    pub fn spheres(&self) -> &[Sphere] {
        &self.spheres
    }

    pub fn disk(&self) -> Option<&Disk> {
        self.disk.as_ref()
    }

    /// Nearest hit with `t > 0`.
    /// Mirror: `fn intersect` in shaders/common.wgsl.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let mut best_t = f32::INFINITY;
        let mut best: Option<(usize, bool)> = None; // (index, is_disk)
                                                    // The groups visit the spheres out of index order: a hit at the same t as the best
                                                    // goes to the lower index, so the result is the index-order scan's (`sphere_t(s, ray,
                                                    // best_t)` sphere by sphere: the nearest, the first among equals).
        for group in self.groups.iter().filter(|g| g.may_hit(ray)) {
            for &i in &group.members {
                let i = i as usize;
                if let Some(t) = sphere_t(&self.spheres[i], ray, f32::INFINITY) {
                    if t < best_t || (t == best_t && best.is_some_and(|(b, _)| i < b)) {
                        best_t = t;
                        best = Some((i, false));
                    }
                }
            }
        }
        if let Some(d) = &self.disk {
            if let Some(t) = disk_t(d, ray, best_t) {
                best_t = t;
                best = Some((0, true));
            }
        }
        let (i, is_disk) = best?;
        let point = ray.origin + best_t * ray.dir;
        if is_disk {
            let d = self.disk.as_ref().expect("disk");
            Some(Hit {
                t: best_t,
                point: Vec3::new(point.x, d.center.y, point.z),
                normal: Vec3::Y,
                material: d.material,
            })
        } else {
            let s = &self.spheres[i];
            // Re-project onto the sphere so the offset origin of the next ray is exact.
            let normal = (point - s.center).normalize_or(Vec3::Y);
            Some(Hit { t: best_t, point: s.center + normal * s.radius, normal, material: s.material })
        }
    }

    /// Whether anything lies along `ray` closer than `t_max`.
    #[inline]
    pub fn occluded_before(&self, ray: &Ray, t_max: f32) -> bool {
        self.groups.iter().any(|g| {
            g.may_hit(ray) && g.members.iter().any(|&i| sphere_t(&self.spheres[i as usize], ray, t_max).is_some())
        }) || self.disk.as_ref().is_some_and(|d| disk_t(d, ray, t_max).is_some())
    }

    /// Whether anything blocks `ray` (the environment is at infinity).
    /// Mirror: `fn occluded` in shaders/common.wgsl.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluded_before(ray, f32::INFINITY)
    }
}

/// Most spheres in a [`SphereGroup`].
const GROUP_SIZE: usize = 4;

/// Spheres tested together behind one bounding sphere: a ray that misses the bound skips
/// them all (a grid of 15 spheres: 4 bound tests for a ray to the sky instead of 15).
#[derive(Clone, Debug)]
struct SphereGroup {
    /// Bounding sphere of the members, enlarged so that no member hit is ever rejected by
    /// rounding; `None` when the group holds every sphere (a bound would only add a test).
    bound: Option<(Vec3, f32)>,
    members: Vec<u32>,
}

impl SphereGroup {
    /// Groups of nearby spheres: the centres split at the median along their longest extent
    /// until a part holds at most [`GROUP_SIZE`].
    fn partition(spheres: &[Sphere]) -> Vec<SphereGroup> {
        if spheres.len() <= GROUP_SIZE {
            return vec![SphereGroup { bound: None, members: (0..spheres.len() as u32).collect() }];
        }
        fn split(spheres: &[Sphere], mut members: Vec<u32>, out: &mut Vec<SphereGroup>) {
            if members.len() <= GROUP_SIZE {
                out.push(SphereGroup { bound: Some(SphereGroup::bound_of(spheres, &members)), members });
                return;
            }
            let (lo, hi) = bounds(members.iter().map(|&i| (spheres[i as usize].center, 0.0)));
            let extent = hi - lo;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            members.sort_by(|&a, &b| spheres[a as usize].center[axis].total_cmp(&spheres[b as usize].center[axis]));
            let upper = members.split_off(members.len() / 2);
            split(spheres, members, out);
            split(spheres, upper, out);
        }
        let mut out = Vec::new();
        split(spheres, (0..spheres.len() as u32).collect(), &mut out);
        out
    }

    /// Centre and squared radius of a sphere holding `members`, with a margin of 1% of its
    /// radius plus 1e-4 of its distance from the origin: far above the f32 rounding of
    /// [`sphere_t`] and of the bound test itself.
    fn bound_of(spheres: &[Sphere], members: &[u32]) -> (Vec3, f32) {
        let (lo, hi) = bounds(members.iter().map(|&i| (spheres[i as usize].center, spheres[i as usize].radius)));
        let center = 0.5 * (lo + hi);
        let radius = members
            .iter()
            .map(|&i| {
                let s = &spheres[i as usize];
                (s.center - center).length() + s.radius.abs()
            })
            .fold(0.0f32, f32::max);
        let radius = radius * 1.01 + 1e-4 * center.length().max(1.0);
        (center, radius * radius)
    }

    /// False only where the ray's line misses the bound or the bound lies wholly behind the
    /// origin: then no member can be hit at `t > 0`.
    #[inline]
    fn may_hit(&self, ray: &Ray) -> bool {
        let Some((center, radius2)) = self.bound else { return true };
        let f = ray.origin - center;
        let b = -f.dot(ray.dir);
        let closest = f + b * ray.dir;
        let f2 = f.length_squared();
        // The closest approach cancels digits when the origin is far: widen by its rounding.
        let disc = radius2 - closest.length_squared() + 1e-6 * f2;
        // Where `disc` is NaN (a NaN ray) the members decide, as the index-order scan would.
        let missed = disc < 0.0;
        let behind = b + disc.max(0.0).sqrt() < 0.0;
        !(missed || behind)
    }
}

/// Sphere intersection in the numerically robust form of Haines et al. (Ray Tracing Gems,
/// ch. 7): the discriminant from the ray's closest approach, not `b^2 - c`, which cancels
/// catastrophically for small spheres far away.
/// Corners of the box around balls given as `(centre, radius)`.
fn bounds(balls: impl Iterator<Item = (Vec3, f32)>) -> (Vec3, Vec3) {
    balls.fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), (c, r)| {
        (lo.min(c - Vec3::splat(r)), hi.max(c + Vec3::splat(r)))
    })
}

/// Mirror: `fn sphere_t` in shaders/common.wgsl.
#[inline]
pub fn sphere_t(s: &Sphere, ray: &Ray, t_max: f32) -> Option<f32> {
    let f = ray.origin - s.center;
    let b = -f.dot(ray.dir);
    let closest = f + b * ray.dir;
    let r2 = s.radius * s.radius;
    let disc = r2 - closest.length_squared();
    if disc < 0.0 {
        return None;
    }
    let c = f.length_squared() - r2;
    let q = b + b.signum() * disc.sqrt();
    let (t0, t1) = if q == 0.0 { (0.0, 0.0) } else { (c / q, q) };
    let (near, far) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
    let t = if near > 0.0 { near } else { far };
    (t > 0.0 && t < t_max).then_some(t)
}

/// Mirror: `fn disk_t` in shaders/common.wgsl.
#[inline]
pub fn disk_t(d: &Disk, ray: &Ray, t_max: f32) -> Option<f32> {
    if ray.dir.y.abs() < 1e-12 {
        return None;
    }
    let t = (d.center.y - ray.origin.y) / ray.dir.y;
    if !(t > 0.0 && t < t_max) {
        return None;
    }
    let p = ray.origin + t * ray.dir;
    let (dx, dz) = (p.x - d.center.x, p.z - d.center.z);
    (dx * dx + dz * dz <= d.radius2).then_some(t)
}

/// Origin for a ray leaving `point` on the side of `normal` that `dir` points to: a step of
/// `1e-4 x max(1, |point|)` along the normal, large enough to clear f32 rounding of the hit.
/// Mirror: `fn offset_origin` in shaders/common.wgsl.
#[inline]
pub fn offset_origin(point: Vec3, normal: Vec3, dir: Vec3) -> Vec3 {
    let eps = 1e-4 * point.abs().max_element().max(1.0);
    if dir.dot(normal) >= 0.0 {
        point + normal * eps
    } else {
        point - normal * eps
    }
}
