//! Properties of the sphere mappings: conventions, round trips (poles, seam, cube edges and
//! corners), exact texel solid angles summing to 4 pi and matching numerical integration.

use envscope::mapping::{cube, equirect, octahedral, Layout};
use glam::{Vec2, Vec3};
use proptest::prelude::*;
use std::f64::consts::PI;

fn unit(v: Vec3) -> Vec3 {
    v.normalize()
}

fn close_dir(a: Vec3, b: Vec3, tol: f32) -> bool {
    (a - b).length() <= tol
}

fn dir_strategy() -> impl Strategy<Value = Vec3> {
    (-1.0f32..1.0, 0.0f32..std::f32::consts::TAU).prop_map(|(z, phi)| {
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), z, r * phi.sin())
    })
}

/// Directions that sit on the places mappings get wrong.
fn special_dirs() -> Vec<Vec3> {
    let mut v = vec![
        Vec3::X,
        -Vec3::X,
        Vec3::Y,
        -Vec3::Y,
        Vec3::Z,
        -Vec3::Z,
        unit(Vec3::new(1.0, 1.0, 1.0)),
        unit(Vec3::new(-1.0, 1.0, -1.0)),
        unit(Vec3::new(1.0, -1.0, -1.0)),
        unit(Vec3::new(-1.0, -1.0, 1.0)),
        unit(Vec3::new(1.0, 1.0, 0.0)),
        unit(Vec3::new(0.0, 1.0, -1.0)),
        unit(Vec3::new(-1.0, 0.0, 1.0)),
        // near the poles
        unit(Vec3::new(1e-4, 1.0, 2e-4)),
        unit(Vec3::new(-3e-4, -1.0, 1e-4)),
        // on and next to the seam (u = 0 / 1 is the -X half-plane z = 0)
        unit(Vec3::new(-1.0, 0.3, 1e-6)),
        unit(Vec3::new(-1.0, -0.3, -1e-6)),
        unit(Vec3::new(-1.0, 0.5, 0.0)),
    ];
    // cube edges and corners
    for s in [-1.0f32, 1.0] {
        for t in [-1.0f32, 1.0] {
            v.push(unit(Vec3::new(s, t, 0.5)));
            v.push(unit(Vec3::new(0.5, s, t)));
            v.push(unit(Vec3::new(s, 0.5, t)));
        }
    }
    v
}

#[test]
fn equirect_conventions() {
    let uv = |d: Vec3| equirect::dir_to_uv(d);
    assert!((uv(Vec3::X) - Vec2::new(0.5, 0.5)).length() < 1e-6);
    assert!((uv(Vec3::Z) - Vec2::new(0.75, 0.5)).length() < 1e-6);
    assert!((uv(-Vec3::Z) - Vec2::new(0.25, 0.5)).length() < 1e-6);
    assert!(uv(Vec3::Y).y.abs() < 1e-6, "v = 0 is the top row (+Y)");
    assert!((uv(-Vec3::Y).y - 1.0).abs() < 1e-6);
    // The seam: -X is at u = 0 (never 1, so u stays in [0, 1)).
    assert!(uv(-Vec3::X).x.abs() < 1e-6);
    assert!(close_dir(equirect::uv_to_dir(Vec2::new(0.0, 0.5)), -Vec3::X, 1e-6));
    assert!(close_dir(equirect::uv_to_dir(Vec2::new(1.0, 0.5)), -Vec3::X, 1e-6));
    assert!(close_dir(equirect::uv_to_dir(Vec2::new(0.3, 0.0)), Vec3::Y, 1e-6));
}

#[test]
fn cube_conventions() {
    // Face centres and the orientation of each face's top-left corner (uv = (0, 0)).
    let expect = [
        (cube::Face::PosX, Vec3::X, Vec3::new(1.0, 1.0, 1.0)),
        (cube::Face::NegX, -Vec3::X, Vec3::new(-1.0, 1.0, -1.0)),
        (cube::Face::PosY, Vec3::Y, Vec3::new(-1.0, 1.0, -1.0)),
        (cube::Face::NegY, -Vec3::Y, Vec3::new(-1.0, -1.0, 1.0)),
        (cube::Face::PosZ, Vec3::Z, Vec3::new(-1.0, 1.0, 1.0)),
        (cube::Face::NegZ, -Vec3::Z, Vec3::new(1.0, 1.0, -1.0)),
    ];
    for (face, centre, corner) in expect {
        assert!(close_dir(cube::face_uv_to_dir(face, Vec2::splat(0.5)), centre, 1e-6), "{face:?} centre");
        assert!(close_dir(cube::face_uv_to_dir(face, Vec2::ZERO), unit(corner), 1e-6), "{face:?} corner");
        assert_eq!(cube::dir_to_face_uv(centre).0, face);
    }
}

#[test]
fn octahedral_conventions() {
    for uv_of in [octahedral::dir_to_uv as fn(Vec3) -> Vec2, octahedral::equal_area_dir_to_uv] {
        assert!((uv_of(Vec3::Y) - Vec2::splat(0.5)).length() < 1e-6, "centre is +Y");
        assert!((uv_of(Vec3::X) - Vec2::new(1.0, 0.5)).length() < 1e-6, "+X toward u = 1");
        assert!((uv_of(Vec3::Z) - Vec2::new(0.5, 1.0)).length() < 1e-6, "+Z toward v = 1");
        let c = uv_of(-Vec3::Y);
        assert!((c.x - 0.5).abs() > 0.499 && (c.y - 0.5).abs() > 0.499, "-Y at a corner, got {c}");
    }
}

fn roundtrip_dir(layout: Layout, d: Vec3) -> Vec3 {
    let uv = layout.dir_to_uv(d);
    assert!(uv.x >= 0.0 && uv.x <= 1.0 && uv.y >= 0.0 && uv.y <= 1.0, "{layout} uv {uv} out of range for {d}");
    layout.uv_to_dir(uv).unwrap_or_else(|| panic!("{layout}: no texel at uv {uv} for {d}"))
}

#[test]
fn special_directions_round_trip_in_every_layout() {
    for layout in Layout::ALL {
        for d in special_dirs() {
            let back = roundtrip_dir(layout, d);
            assert!(close_dir(back, d, 2e-5), "{layout}: {d} -> {back}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn dir_uv_dir_round_trip(d in dir_strategy()) {
        for layout in Layout::ALL {
            let back = roundtrip_dir(layout, d);
            prop_assert!(close_dir(back, d, 2e-5), "{} {} -> {}", layout, d, back);
        }
    }

    #[test]
    fn uv_dir_uv_round_trip(u in 0.001f32..0.999, v in 0.001f32..0.999) {
        let uv = Vec2::new(u, v);
        for layout in Layout::ALL {
            let Some(d) = layout.uv_to_dir(uv) else { continue };
            prop_assert!((d.length() - 1.0).abs() < 1e-5);
            let back = layout.dir_to_uv(d);
            // Cube atlases: uv on a shared face edge may come back on the neighbouring face;
            // compare through the direction there.
            if layout.is_cube() {
                let d2 = layout.uv_to_dir(back).unwrap();
                prop_assert!(close_dir(d, d2, 2e-5));
            } else {
                prop_assert!((back - uv).length() < 2e-4, "{} {} -> {}", layout, uv, back);
            }
        }
    }
}

fn total_solid_angle(layout: Layout, w: usize, h: usize) -> f64 {
    layout.solid_angles(w, h).iter().sum()
}

#[test]
fn texel_solid_angles_sum_to_4pi() {
    let cases = [
        (Layout::Equirect, 1, 1),
        (Layout::Equirect, 3, 2),
        (Layout::Equirect, 1000, 300),
        (Layout::Equirect, 64, 32),
        (Layout::CubeCross, 4 * 7, 3 * 7),
        (Layout::CubeVcross, 3 * 16, 4 * 16),
        (Layout::CubeStrip, 6 * 5, 5),
        (Layout::CubeVstrip, 1, 6),
        (Layout::Octahedral, 1, 1),
        (Layout::Octahedral, 7, 7),
        (Layout::Octahedral, 64, 64),
        (Layout::EqualArea, 33, 33),
    ];
    for (layout, w, h) in cases {
        let total = total_solid_angle(layout, w, h);
        assert!((total - 4.0 * PI).abs() < 1e-9, "{layout} {w}x{h}: {total}");
    }
}

/// Solid angle of a uv rectangle by midpoint quadrature of the layout's Jacobian.
fn quadrature(layout: Layout, u0: f32, u1: f32, v0: f32, v1: f32, n: usize) -> f64 {
    let mut sum = 0.0f64;
    for a in 0..n {
        for b in 0..n {
            let uv =
                Vec2::new(u0 + (u1 - u0) * (a as f32 + 0.5) / n as f32, v0 + (v1 - v0) * (b as f32 + 0.5) / n as f32);
            sum += layout.jacobian(uv) as f64;
        }
    }
    sum * ((u1 - u0) * (v1 - v0)) as f64 / (n * n) as f64
}

#[test]
fn exact_solid_angles_match_jacobian_quadrature() {
    for (layout, w, h) in
        [(Layout::Equirect, 16, 8), (Layout::CubeCross, 32, 24), (Layout::Octahedral, 9, 9), (Layout::EqualArea, 8, 8)]
    {
        for y in 0..h {
            for x in 0..w {
                let exact = layout.texel_solid_angle(w, h, x, y);
                let (u0, u1) = (x as f32 / w as f32, (x + 1) as f32 / w as f32);
                let (v0, v1) = (y as f32 / h as f32, (y + 1) as f32 / h as f32);
                let numeric = quadrature(layout, u0, u1, v0, v1, 64);
                assert!(
                    (exact - numeric).abs() <= 2e-4 * exact.max(1e-3),
                    "{layout} texel ({x},{y}): exact {exact} vs quadrature {numeric}"
                );
            }
        }
    }
}

#[test]
fn equal_area_map_is_equal_area() {
    // Numerical Jacobian of the map itself (not the layout's claimed constant).
    let h = 1e-3f64;
    for i in 1..20 {
        for j in 1..20 {
            let uv = glam::DVec2::new(i as f64 / 20.0 + 0.013, j as f64 / 20.0 + 0.007);
            let p = octahedral::equal_area_uv_to_dir_f64(uv);
            let du = (octahedral::equal_area_uv_to_dir_f64(uv + glam::DVec2::new(h, 0.0)) - p) / h;
            let dv = (octahedral::equal_area_uv_to_dir_f64(uv + glam::DVec2::new(0.0, h)) - p) / h;
            let area = du.cross(dv).length();
            assert!((area - 4.0 * PI).abs() < 0.02 * 4.0 * PI, "uv {uv}: dOmega/dudv = {area}");
        }
    }
}

#[test]
fn cross_neighbours_are_sphere_neighbours() {
    // Across every shared edge inside a cross, adjacent texels look in nearby directions.
    for layout in [Layout::CubeCross, Layout::CubeVcross] {
        let n = 16;
        let atlas = layout.atlas().unwrap();
        let (w, h) = (atlas.cols * n, atlas.rows * n);
        let max_step = 2.5 * (2.0 / n as f32); // about two texel widths at a face centre
        for y in 0..h {
            for x in 0..w {
                let Some(d) = layout.texel_dir(w, h, x, y) else { continue };
                for (dx, dy) in [(1usize, 0usize), (0, 1)] {
                    let (x2, y2) = (x + dx, y + dy);
                    if x2 >= w || y2 >= h {
                        continue;
                    }
                    if let Some(d2) = layout.texel_dir(w, h, x2, y2) {
                        assert!((d - d2).length() < max_step, "{layout}: ({x},{y}) and ({x2},{y2}) far apart");
                    }
                }
            }
        }
    }
}

#[test]
fn cube_face_texel_mapping_round_trips() {
    for layout in [Layout::CubeCross, Layout::CubeVcross, Layout::CubeStrip, Layout::CubeVstrip] {
        let atlas = layout.atlas().unwrap();
        let n = 5;
        for face in cube::Face::ALL {
            for j in 0..n {
                for i in 0..n {
                    let (x, y) = atlas.face_texel_to_atlas_texel(n, face, i, j);
                    assert_eq!(atlas.atlas_texel_to_face_texel(n, x, y), Some((face, i, j)));
                }
            }
        }
    }
}

#[test]
fn layout_detection_by_aspect() {
    assert_eq!(Layout::detect(2048, 1024), Layout::Equirect);
    assert_eq!(Layout::detect(1024, 768), Layout::CubeCross);
    assert_eq!(Layout::detect(768, 1024), Layout::CubeVcross);
    assert_eq!(Layout::detect(1536, 256), Layout::CubeStrip);
    assert_eq!(Layout::detect(256, 1536), Layout::CubeVstrip);
    assert_eq!(Layout::detect(1000, 300), Layout::Equirect);
    assert_eq!(Layout::detect(1, 1), Layout::Equirect);
    assert!(Layout::CubeCross.validate(1002, 750).is_err(), "faces must be whole texels");
    assert!(Layout::Octahedral.validate(64, 32).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(20000))]

    /// The fast texel classification agrees with a pure f64 classification everywhere,
    /// including right at texel edges.
    #[test]
    fn dir_to_texel_matches_f64(d in dir_strategy(), edge in 0u32..4, wi in 0usize..4) {
        let (w, h) = [(8192usize, 4096usize), (1024, 512), (37, 23), (1, 1)][wi];
        // Half of the cases are pushed onto a texel edge in u or v.
        let mut d = d;
        if edge > 1 {
            let uv = equirect::dir_to_uv_f64(d.as_dvec3());
            let u = if edge == 2 { (uv.x * w as f64).round() / w as f64 } else { uv.x };
            let v = if edge == 3 { ((uv.y * h as f64).round() / h as f64).clamp(0.0, 1.0) } else { uv.y };
            d = equirect::uv_to_dir_f64(u + 1e-9, v).as_vec3();
        }
        let uv = equirect::dir_to_uv_f64(d.as_dvec3());
        let expect = (((uv.x * w as f64) as usize).min(w - 1), ((uv.y * h as f64) as usize).min(h - 1));
        prop_assert_eq!(equirect::dir_to_texel(d, w, h), expect);
    }
}

#[test]
fn fast_atan2_matches_libm() {
    use envscope::mapping::equirect::{dir_to_uv, dir_to_uv_fast, fast_atan2};
    let mut worst = 0.0f32;
    for i in 0..2000 {
        for j in 0..200 {
            let a = i as f32 / 2000.0 * std::f32::consts::TAU;
            let r = 10f32.powf(j as f32 / 20.0 - 5.0);
            let (y, x) = (r * a.sin(), r * a.cos());
            worst = worst.max((fast_atan2(y, x) - y.atan2(x)).abs());
        }
    }
    assert!(worst < 4e-7, "fast_atan2 max error {worst}");
    for (y, x) in [(0.0f32, 1.0f32), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 0.0), (-0.0, -0.0)] {
        assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 4e-7, "({y}, {x})");
    }
    for d in [
        glam::Vec3::Y,
        -glam::Vec3::Y,
        -glam::Vec3::X,
        glam::Vec3::new(-1.0, 0.0, -1e-9),
        glam::Vec3::new(0.3, -0.2, 0.9),
    ] {
        let (a, b) = (dir_to_uv(d), dir_to_uv_fast(d));
        assert!((a - b).abs().max_element() < 1e-6 || (a.x - b.x).abs() > 0.999, "{d}: {a} vs {b}");
    }
}
