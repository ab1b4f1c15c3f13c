//! Uniform and storage structs shared with the WGSL (`shaders/common.wgsl`), as `bytemuck::Pod`
//! with their sizes and field offsets asserted at compile time so the two sides cannot drift.

use bytemuck::{Pod, Zeroable};
use std::mem::{offset_of, size_of};

/// Mirror: `struct Params` in shaders/common.wgsl (bound twice, as `params` (uniform) and
/// `view` (storage): the shaders read the camera and the frame from `view`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    pub origin_half_x: [f32; 4],
    pub forward_half_y: [f32; 4],
    pub right_width: [f32; 4],
    pub up_height: [f32; 4],
    /// cos, sin of the env rotation, env scale, hide (1.0 = hidden from the camera).
    pub env: [f32; 4],
    /// sphere count, has disk, max_depth, strategy (0 bsdf, 1 env, 2 uniform, 3 mis, 4 mis-compensated, 5 ris).
    pub counts: [u32; 4],
    /// env width, env height, light table width, light table height.
    pub dims: [u32; 4],
    /// seed, first sample index of this pass, samples this pass, light kind (0 none, 1 uniform, 2 table).
    pub frame: [u32; 4],
    /// disk centre xyz, radius^2.
    pub disk: [f32; 4],
    /// disk material, env filter (0 bilinear, 1 nearest), masking (0 separable, 1 height-correlated, 2 karis), shading.
    pub flags: [u32; 4],
    /// sun count, unused x3.
    pub sun_info: [u32; 4],
    pub suns: [GpuSun; crate::scene::MAX_LIGHTS],
}

/// Mirror: `struct SunLight` in shaders/common.wgsl; one `trace::sun::Sun`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuSun {
    /// unit direction toward the sun (world), cos of the half-angle.
    pub dir_cos: [f32; 4],
    /// radiance rgb, density of sampling it (1 / solid angle).
    pub radiance_pdf: [f32; 4],
    /// 1 - cos of the half-angle, unused x3.
    pub one_minus_cos: [f32; 4],
}

const _: () = assert!(size_of::<GpuSun>() == 48);
const _: () = assert!(size_of::<GpuParams>() == 176 + 48 * crate::scene::MAX_LIGHTS);
const _: () = assert!(offset_of!(GpuParams, sun_info) == 160);
const _: () = assert!(offset_of!(GpuParams, suns) == 176);
const _: () = assert!(offset_of!(GpuParams, env) == 64);
const _: () = assert!(offset_of!(GpuParams, counts) == 80);
const _: () = assert!(offset_of!(GpuParams, frame) == 112);
const _: () = assert!(offset_of!(GpuParams, flags) == 144);

/// Mirror: `struct Sphere` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuSphere {
    pub center_radius: [f32; 4],
    /// material index, unused x3.
    pub material: [u32; 4],
}

const _: () = assert!(size_of::<GpuSphere>() == 32);
const _: () = assert!(offset_of!(GpuSphere, material) == 16);

/// Mirror: `struct Material` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    /// albedo (diffuse) or f0 (conductors).
    pub color: [f32; 4],
    /// alpha, unused x3.
    pub params: [f32; 4],
    /// kind (0 diffuse, 1 glossy, 2 mirror), unused x3.
    pub kind: [u32; 4],
}

const _: () = assert!(size_of::<GpuMaterial>() == 48);
const _: () = assert!(offset_of!(GpuMaterial, params) == 16);
const _: () = assert!(offset_of!(GpuMaterial, kind) == 32);

/// Mirror: `struct Display` in shaders/tonemap.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuDisplay {
    /// 2^ev, offset, tone map (0 clamp, 1 reinhard, 2 aces), unused.
    pub params: [f32; 4],
}

const _: () = assert!(size_of::<GpuDisplay>() == 16);

const _: () = assert!(size_of::<crate::gpu::light::GpuAliasBin>() == 16);
const _: () = assert!(offset_of!(crate::gpu::light::GpuAliasBin, pmf) == 8);
const _: () = assert!(size_of::<crate::gpu::light::GpuLightRow>() == 16);
const _: () = assert!(offset_of!(crate::gpu::light::GpuLightRow, inv_omega) == 8);
