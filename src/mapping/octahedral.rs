//! Octahedral layouts: the standard octahedral map and Clarberg's equal-area variant.
//!
//! Both use a square `[0,1]^2` uv domain with `o = 2 uv - 1`; `o.x` runs along world +X and
//! `o.y` along world +Z (`v = 0` is the top row, so the top edge is toward -Z). The centre of
//! the square is the zenith +Y, the four corners are the nadir -Y, and the upper hemisphere is
//! the inner diamond `|o.x| + |o.y| <= 1`. The lower hemisphere is folded over the diamond's
//! edges, so the square's border is a seam that wraps onto itself mirrored.
//!
//! The equal-area map is pbrt-v4's `EqualAreaSquareToSphere` / `EqualAreaSphereToSquare`
//! (Clarberg 2008) with pbrt's z-up axes renamed to our y-up: pbrt `(x, y, z)` = ours
//! `(x, z, y)`. Every texel of an equal-area grid of `W x H` texels subtends `4 pi / (W H)`.

use glam::{DVec2, DVec3, Vec2, Vec3};
use std::f64::consts::PI;

#[inline]
fn sign_nonzero(x: f64) -> f64 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Standard octahedral: direction (non-zero) to uv.
pub fn dir_to_uv(d: Vec3) -> Vec2 {
    dir_to_uv_f64(d.as_dvec3()).as_vec2()
}

/// f64 twin of [`dir_to_uv`].
pub fn dir_to_uv_f64(d: DVec3) -> DVec2 {
    let l1 = d.x.abs() + d.y.abs() + d.z.abs();
    let p = if l1 > 0.0 { d / l1 } else { DVec3::Y };
    let o = if p.y >= 0.0 {
        DVec2::new(p.x, p.z)
    } else {
        DVec2::new((1.0 - p.z.abs()) * sign_nonzero(p.x), (1.0 - p.x.abs()) * sign_nonzero(p.z))
    };
    (o + 1.0) * 0.5
}

/// Point on the octahedron `|x| + |y| + |z| = 1` for octahedral coordinates `o in [-1,1]^2`.
#[inline]
fn oct_point(o: DVec2) -> DVec3 {
    let y = 1.0 - o.x.abs() - o.y.abs();
    if y >= 0.0 {
        DVec3::new(o.x, y, o.y)
    } else {
        DVec3::new((1.0 - o.y.abs()) * sign_nonzero(o.x), y, (1.0 - o.x.abs()) * sign_nonzero(o.y))
    }
}

/// Standard octahedral: uv (clamped to `[0,1]^2`) to a unit direction.
pub fn uv_to_dir(uv: Vec2) -> Vec3 {
    uv_to_dir_f64(uv.as_dvec2()).as_vec3()
}

/// f64 twin of [`uv_to_dir`].
pub fn uv_to_dir_f64(uv: DVec2) -> DVec3 {
    let o = uv.clamp(DVec2::ZERO, DVec2::ONE) * 2.0 - 1.0;
    oct_point(o).normalize()
}

/// Standard octahedral: `dOmega / (du dv) = 4 / |P|^3` with `P` the octahedron point. The fold
/// is area-preserving, so the same holds in the lower hemisphere.
pub fn jacobian(uv: Vec2) -> f32 {
    let o = uv.as_dvec2().clamp(DVec2::ZERO, DVec2::ONE) * 2.0 - 1.0;
    let len = oct_point(o).length();
    (4.0 / (len * len * len)) as f32
}

/// Solid angle of the spherical triangle with unit vertices `a, b, c` (Van Oosterom and
/// Strackee 1983).
fn spherical_triangle_area(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let triple = a.dot(b.cross(c)).abs();
    let denom = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
    2.0 * triple.atan2(denom)
}

/// Keep the part of convex polygon `poly` with `n . p <= c` (Sutherland-Hodgman, one plane).
fn clip_half_plane(poly: &[DVec2], n: DVec2, c: f64) -> Vec<DVec2> {
    let mut out = Vec::with_capacity(poly.len() + 2);
    for k in 0..poly.len() {
        let a = poly[k];
        let b = poly[(k + 1) % poly.len()];
        let da = n.dot(a) - c;
        let db = n.dot(b) - c;
        if da <= 0.0 {
            out.push(a);
        }
        if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
            out.push(a + (b - a) * (da / (da - db)));
        }
    }
    out
}

fn polygon_solid_angle(poly: &[DVec2]) -> f64 {
    if poly.len() < 3 {
        return 0.0;
    }
    let verts: Vec<DVec3> = poly.iter().map(|&o| oct_point(o).normalize()).collect();
    (1..verts.len() - 1).map(|k| spherical_triangle_area(verts[0], verts[k], verts[k + 1])).sum()
}

/// Exact solid angle of texel `(i, j)` of a standard octahedral `w x h` grid.
///
/// Inside each quadrant and on each side of the fold line the map from `o` to the octahedron
/// is affine, so straight texel edges become great-circle arcs after projection: the texel is
/// split into such pieces and each is measured as a spherical polygon.
pub fn texel_solid_angle(w: usize, h: usize, i: usize, j: usize) -> f64 {
    let x0 = 2.0 * i as f64 / w as f64 - 1.0;
    let x1 = 2.0 * (i + 1) as f64 / w as f64 - 1.0;
    let z0 = 2.0 * j as f64 / h as f64 - 1.0;
    let z1 = 2.0 * (j + 1) as f64 / h as f64 - 1.0;
    let mut total = 0.0;
    for (sx, sz) in [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
        let (qx0, qx1) = if sx > 0.0 { (x0.max(0.0), x1.max(0.0)) } else { (x0.min(0.0), x1.min(0.0)) };
        let (qz0, qz1) = if sz > 0.0 { (z0.max(0.0), z1.max(0.0)) } else { (z0.min(0.0), z1.min(0.0)) };
        if qx1 - qx0 <= 0.0 || qz1 - qz0 <= 0.0 {
            continue;
        }
        let rect = [DVec2::new(qx0, qz0), DVec2::new(qx1, qz0), DVec2::new(qx1, qz1), DVec2::new(qx0, qz1)];
        let n = DVec2::new(sx, sz);
        let inner = clip_half_plane(&rect, n, 1.0);
        let outer = clip_half_plane(&rect, -n, -1.0);
        total += polygon_solid_angle(&inner) + polygon_solid_angle(&outer);
    }
    total
}

/// Equal-area octahedral (Clarberg 2008): uv to a unit direction.
pub fn equal_area_uv_to_dir(uv: Vec2) -> Vec3 {
    equal_area_uv_to_dir_f64(uv.as_dvec2()).as_vec3()
}

/// f64 twin of [`equal_area_uv_to_dir`].
pub fn equal_area_uv_to_dir_f64(uv: DVec2) -> DVec3 {
    let uv = uv.clamp(DVec2::ZERO, DVec2::ONE);
    let u = 2.0 * uv.x - 1.0;
    let v = 2.0 * uv.y - 1.0;
    let up = u.abs();
    let vp = v.abs();
    let signed_distance = 1.0 - (up + vp);
    let d = signed_distance.abs();
    let r = 1.0 - d;
    let phi = if r == 0.0 { 1.0 } else { (vp - up) / r + 1.0 } * PI / 4.0;
    let up_axis = (1.0 - r * r).copysign(signed_distance);
    let cos_phi = phi.cos().copysign(u);
    let sin_phi = phi.sin().copysign(v);
    let s = r * (2.0 - r * r).max(0.0).sqrt();
    DVec3::new(cos_phi * s, up_axis, sin_phi * s)
}

/// Equal-area octahedral: direction (non-zero) to uv.
pub fn equal_area_dir_to_uv(d: Vec3) -> Vec2 {
    equal_area_dir_to_uv_f64(d.as_dvec3()).as_vec2()
}

/// f64 twin of [`equal_area_dir_to_uv`].
pub fn equal_area_dir_to_uv_f64(d: DVec3) -> DVec2 {
    let len = d.length();
    let d = if len > 0.0 { d / len } else { DVec3::Y };
    // pbrt axes: (x, y, z_up) = (d.x, d.z, d.y).
    let (px, py, pz) = (d.x, d.z, d.y);
    let x = px.abs();
    let y = py.abs();
    let z = pz.abs().min(1.0);
    let r = (1.0 - z).max(0.0).sqrt();
    let a = x.max(y);
    let b = x.min(y);
    let b = if a == 0.0 { 0.0 } else { b / a };
    let mut phi = b.atan() * 2.0 / PI;
    if x < y {
        phi = 1.0 - phi;
    }
    let mut v = phi * r;
    let mut u = r - v;
    if pz < 0.0 {
        std::mem::swap(&mut u, &mut v);
        u = 1.0 - u;
        v = 1.0 - v;
    }
    let u = u.copysign(px);
    let v = v.copysign(py);
    DVec2::new(0.5 * (u + 1.0), 0.5 * (v + 1.0))
}

/// Equal-area octahedral: solid angle per unit uv area, `4 pi` everywhere.
pub fn equal_area_jacobian(_uv: Vec2) -> f32 {
    4.0 * std::f32::consts::PI
}

/// Equal-area octahedral: solid angle of any texel of a `w x h` grid.
pub fn equal_area_texel_solid_angle(w: usize, h: usize) -> f64 {
    4.0 * PI / (w as f64 * h as f64)
}
