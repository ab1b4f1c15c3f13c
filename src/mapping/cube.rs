//! Cube map faces and the atlases that pack them into one image.
//!
//! Face order and axes follow KTX2 / Vulkan (identical to OpenGL's cube map selection):
//! faces `+X, -X, +Y, -Y, +Z, -Z` (indices 0..6). On a face with major axis `ma`, the face
//! coordinates are `s = sc/|ma|`, `t = tc/|ma|` in `[-1, 1]` with
//!
//! | face | sc  | tc  |
//! |------|-----|-----|
//! | +X   | -z  | -y  |
//! | -X   | +z  | -y  |
//! | +Y   | +x  | +z  |
//! | -Y   | +x  | -z  |
//! | +Z   | +x  | -y  |
//! | -Z   | -x  | -y  |
//!
//! and face uv `= ((s+1)/2, (t+1)/2)`, `v = 0` at the face's top row. Texel `(i, j)` of an
//! `N x N` face is centred at `((i+0.5)/N, (j+0.5)/N)`.
//!
//! Atlases: a horizontal cross (4:3) puts `+Y` above `+Z` and the row `-X +Z +X -Z` in the
//! middle with `-Y` below `+Z`; a vertical cross (3:4) has `+Y`, `-X +Z +X`, `-Y`, and `-Z`
//! rotated by 180 degrees at the bottom, so that every shared edge in the cross is a real cube
//! edge. Strips (6:1 / 1:6) hold the faces in order, unrotated.

use glam::{DVec3, Vec2, Vec3};

/// One cube face, in KTX2 / Vulkan order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Face {
    PosX = 0,
    NegX = 1,
    PosY = 2,
    NegY = 3,
    PosZ = 4,
    NegZ = 5,
}

impl Face {
    pub const ALL: [Face; 6] = [Face::PosX, Face::NegX, Face::PosY, Face::NegY, Face::PosZ, Face::NegZ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> Face {
        Face::ALL[i]
    }

    /// File-name suffix used for six-file cube output: `px, nx, py, ny, pz, nz`.
    pub fn suffix(self) -> &'static str {
        ["px", "nx", "py", "ny", "pz", "nz"][self as usize]
    }
}

/// Direction (non-zero) to face and face uv in `[0,1]^2`. Ties between axes go to X, then Y.
/// Mirror: `fn dir_to_face_uv` in shaders/common.wgsl.
#[inline]
pub fn dir_to_face_uv(d: Vec3) -> (Face, Vec2) {
    let (face, uv) = dir_to_face_uv_f64(d.as_dvec3());
    (face, uv.as_vec2())
}

/// f64 twin of [`dir_to_face_uv`].
#[inline]
pub fn dir_to_face_uv_f64(d: DVec3) -> (Face, glam::DVec2) {
    let a = d.abs();
    let (face, sc, tc, ma) = if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 {
            (Face::PosX, -d.z, -d.y, a.x)
        } else {
            (Face::NegX, d.z, -d.y, a.x)
        }
    } else if a.y >= a.z {
        if d.y >= 0.0 {
            (Face::PosY, d.x, d.z, a.y)
        } else {
            (Face::NegY, d.x, -d.z, a.y)
        }
    } else if d.z >= 0.0 {
        (Face::PosZ, d.x, -d.y, a.z)
    } else {
        (Face::NegZ, -d.x, -d.y, a.z)
    };
    let inv = if ma > 0.0 { 1.0 / ma } else { 0.0 };
    (face, glam::DVec2::new((sc * inv + 1.0) * 0.5, (tc * inv + 1.0) * 0.5))
}

/// Face coordinates `(s, t)` in `[-1,1]^2` to the (unnormalized) point on the unit cube.
/// Mirror: `fn face_st_to_cube_point` in shaders/common.wgsl.
#[inline]
pub(crate) fn face_st_to_cube_point(face: Face, s: f64, t: f64) -> DVec3 {
    match face {
        Face::PosX => DVec3::new(1.0, -t, -s),
        Face::NegX => DVec3::new(-1.0, -t, s),
        Face::PosY => DVec3::new(s, 1.0, t),
        Face::NegY => DVec3::new(s, -1.0, -t),
        Face::PosZ => DVec3::new(s, -t, 1.0),
        Face::NegZ => DVec3::new(-s, -t, -1.0),
    }
}

/// Face uv to a unit direction.
/// Mirror: `fn strip_texel_dir` in shaders/bake.wgsl (at texel centres).
#[inline]
pub fn face_uv_to_dir(face: Face, uv: Vec2) -> Vec3 {
    face_uv_to_dir_f64(face, uv.x as f64, uv.y as f64).as_vec3()
}

/// f64 twin of [`face_uv_to_dir`].
#[inline]
pub fn face_uv_to_dir_f64(face: Face, u: f64, v: f64) -> DVec3 {
    face_st_to_cube_point(face, 2.0 * u - 1.0, 2.0 * v - 1.0).normalize()
}

/// Solid angle subtended by the face region `[-1, s] x [-1, t]` measured from the face
/// corner: the antiderivative `atan2(s t, sqrt(s^2 + t^2 + 1))`.
#[inline]
fn area_element(s: f64, t: f64) -> f64 {
    (s * t).atan2((s * s + t * t + 1.0).sqrt())
}

/// Exact solid angle of texel `(i, j)` on an `n x n` face (the same for all six faces).
pub fn texel_solid_angle(n: usize, i: usize, j: usize) -> f64 {
    let inv = 2.0 / n as f64;
    let s0 = i as f64 * inv - 1.0;
    let s1 = (i + 1) as f64 * inv - 1.0;
    let t0 = j as f64 * inv - 1.0;
    let t1 = (j + 1) as f64 * inv - 1.0;
    area_element(s1, t1) - area_element(s0, t1) - area_element(s1, t0) + area_element(s0, t0)
}

/// Solid angle per unit face-uv area: `dOmega / (du dv) = 4 / (1 + s^2 + t^2)^(3/2)`.
#[inline]
pub fn jacobian(uv: Vec2) -> f32 {
    let s = 2.0 * uv.x - 1.0;
    let t = 2.0 * uv.y - 1.0;
    let r2 = 1.0 + s * s + t * t;
    4.0 / (r2 * r2.sqrt())
}

/// How six faces are packed into one image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CubeAtlas {
    /// Atlas size in face units.
    pub cols: usize,
    pub rows: usize,
    /// For each face (KTX2 order): column, row, and whether it is rotated by 180 degrees.
    pub placement: [(usize, usize, bool); 6],
}

impl CubeAtlas {
    pub const HORIZONTAL_CROSS: CubeAtlas = CubeAtlas {
        cols: 4,
        rows: 3,
        placement: [(2, 1, false), (0, 1, false), (1, 0, false), (1, 2, false), (1, 1, false), (3, 1, false)],
    };
    pub const VERTICAL_CROSS: CubeAtlas = CubeAtlas {
        cols: 3,
        rows: 4,
        placement: [(2, 1, false), (0, 1, false), (1, 0, false), (1, 2, false), (1, 1, false), (1, 3, true)],
    };
    pub const HORIZONTAL_STRIP: CubeAtlas = CubeAtlas {
        cols: 6,
        rows: 1,
        placement: [(0, 0, false), (1, 0, false), (2, 0, false), (3, 0, false), (4, 0, false), (5, 0, false)],
    };
    pub const VERTICAL_STRIP: CubeAtlas = CubeAtlas {
        cols: 1,
        rows: 6,
        placement: [(0, 0, false), (0, 1, false), (0, 2, false), (0, 3, false), (0, 4, false), (0, 5, false)],
    };

    /// Face and face uv at atlas uv (whole image in `[0,1]^2`); `None` in the unused cells.
    pub fn atlas_uv_to_face_uv(&self, uv: Vec2) -> Option<(Face, Vec2)> {
        let x = uv.x * self.cols as f32;
        let y = uv.y * self.rows as f32;
        let col = (x.floor().max(0.0) as usize).min(self.cols - 1);
        let row = (y.floor().max(0.0) as usize).min(self.rows - 1);
        let fi = self.placement.iter().position(|&(c, r, _)| c == col && r == row)?;
        let mut local = Vec2::new(x - col as f32, y - row as f32);
        if self.placement[fi].2 {
            local = Vec2::ONE - local;
        }
        Some((Face::from_index(fi), local))
    }

    /// f64 twin of [`Self::atlas_uv_to_face_uv`].
    pub fn atlas_uv_to_face_uv_f64(&self, uv: glam::DVec2) -> Option<(Face, glam::DVec2)> {
        let x = uv.x * self.cols as f64;
        let y = uv.y * self.rows as f64;
        let col = (x.floor().max(0.0) as usize).min(self.cols - 1);
        let row = (y.floor().max(0.0) as usize).min(self.rows - 1);
        let fi = self.placement.iter().position(|&(c, r, _)| c == col && r == row)?;
        let mut local = glam::DVec2::new(x - col as f64, y - row as f64);
        if self.placement[fi].2 {
            local = glam::DVec2::ONE - local;
        }
        Some((Face::from_index(fi), local))
    }

    /// f64 twin of [`Self::face_uv_to_atlas_uv`].
    pub fn face_uv_to_atlas_uv_f64(&self, face: Face, uv: glam::DVec2) -> glam::DVec2 {
        let (col, row, rot) = self.placement[face.index()];
        let local = if rot { glam::DVec2::ONE - uv } else { uv };
        let local = local.clamp(glam::DVec2::ZERO, glam::DVec2::splat(1.0 - 1e-12));
        glam::DVec2::new((col as f64 + local.x) / self.cols as f64, (row as f64 + local.y) / self.rows as f64)
    }

    /// Atlas uv of a face uv. The face's far edges are pulled in by 2^-20 so that the atlas
    /// uv still lands in this face's cell (a cube corner at uv = (1, 1) on +X would otherwise
    /// fall into an empty cell of a cross).
    pub fn face_uv_to_atlas_uv(&self, face: Face, uv: Vec2) -> Vec2 {
        let (col, row, rot) = self.placement[face.index()];
        let local = if rot { Vec2::ONE - uv } else { uv };
        let local = local.clamp(Vec2::ZERO, Vec2::splat(1.0 - 1.0 / (1 << 20) as f32));
        Vec2::new((col as f32 + local.x) / self.cols as f32, (row as f32 + local.y) / self.rows as f32)
    }

    /// Face and texel on that face for atlas texel `(x, y)` with face size `n`.
    pub fn atlas_texel_to_face_texel(&self, n: usize, x: usize, y: usize) -> Option<(Face, usize, usize)> {
        let (col, row) = (x / n, y / n);
        let fi = self.placement.iter().position(|&(c, r, _)| c == col && r == row)?;
        let (mut i, mut j) = (x % n, y % n);
        if self.placement[fi].2 {
            i = n - 1 - i;
            j = n - 1 - j;
        }
        Some((Face::from_index(fi), i, j))
    }

    /// Atlas texel of face texel `(i, j)`.
    pub fn face_texel_to_atlas_texel(&self, n: usize, face: Face, i: usize, j: usize) -> (usize, usize) {
        let (col, row, rot) = self.placement[face.index()];
        let (i, j) = if rot { (n - 1 - i, n - 1 - j) } else { (i, j) };
        (col * n + i, row * n + j)
    }
}
