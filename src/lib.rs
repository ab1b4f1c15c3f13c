//! # envscope
//!
//! An explorer and debugger for HDR environment maps (image-based lighting).
//!
//! ## Module map
//! Listed bottom-up; a module imports only modules above it in this list (the graph is one
//! way), and the core never imports egui or wgpu.
//! - [`error`]: typed errors ([`Error`] = path + [`ErrorKind`]); [`progress`]: progress and
//!   cancellation; [`alloc`]: large buffers on transparent huge pages (Linux); [`plot`]:
//!   log-log PNG plots.
//! - [`image`]: [`image::HdrImage`] (linear RGB f32), the sanitized view, special-value counts.
//! - [`scene`]: the scene JSON (camera, spheres, ground, materials, environment) and the
//!   built-in scenes, validated with the JSON path of any bad value.
//! - [`tonemap`]: exposure, tone maps, sRGB, colour maps.
//! - [`mapping`]: equirect, cube and octahedral layouts (direction <-> uv, exact texel solid
//!   angles) and conversion between them; [`io`]: load/save `.hdr`, `.exr`, `.png`/`.jpg`,
//!   KTX2 and DDS writers, with size limits.
//! - [`stats`]: a map's statistics in its layout (luminance range, total power, brightest
//!   texel, special texels).
//! - [`brdf`]: GGX `D`, Smith masking variants, Schlick Fresnel; [`sampling`]: distributions,
//!   alias tables, warps, QMC points, the environment samplers (`env`, `env-classic`,
//!   `env-compensated`, `uniform`) and the weight rule they share, the chi-square harness and
//!   power estimators that report error against time.
//! - [`lights`]: the lights of a map (sun, softboxes): detection, strength, colour
//!   temperature, clipping, extraction into a residual plus sun lights, the glTF fragment.
//! - [`bake`]: split-sum products (prefiltered specular cube, BRDF LUT, SH9, irradiance
//!   cube), the bake plan for a scene, export.
//! - [`trace`]: the CPU reference path tracer (BSDFs, env and sun-light NEE + MIS, split-sum
//!   shading, image metrics, error against time).
//! - [`gpu`] (feature `gpu`): the wgpu/WGSL tracer, its light table, the WGSL integer codes
//!   generated from the Rust enums, formula parity.
//! - [`model`]: what the app computes, without egui (map loading, display copy, pdf, samples,
//!   bakes, LUT, convergence, the preview worker, the job registry).
//! - [`app`] (feature `gui`): the desktop explorer (eframe/egui): Viewer, PDF, Samples, Mips,
//!   BRDF LUT, Preview and Convergence panels over [`model`].
//! - [`cli`]: the `envscope` command line, a thin layer over the above.
//!
//! `cargo test --no-default-features` builds and tests everything but [`gpu`] and [`app`].
//!
//! ## Conventions
//! Right-handed, +Y up. Equirect `u = atan2(d.z, d.x) / (2 pi) + 0.5`, `v = acos(d.y) / pi`,
//! `v = 0` on the top row, texel `(i, j)` centred at `((i+0.5)/W, (j+0.5)/H)`. Radiance is
//! linear RGB in Rec. 709 primaries; luminance is `0.2126 R + 0.7152 G + 0.0722 B`. Solid
//! angles are in steradians; "total power" is the integral of luminance over the sphere.
//!
//! ## Failures
//! Functions that touch files return [`error::Error`] (path + [`error::ErrorKind`]), whose
//! `Display` is `"<file>: <reason>"`. Bad input never panics: sizes are checked against
//! [`io::Limits`] before allocation, and decoders report truncation, bad magic and garbage.

pub mod alloc;
#[cfg(feature = "gui")]
pub mod app;
pub mod bake;
pub mod brdf;
pub mod cli;
pub mod error;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod image;
pub mod io;
pub mod lights;
pub mod mapping;
pub mod model;
pub mod plot;
pub mod progress;
pub mod sampling;
pub mod scene;
pub mod stats;
pub mod tonemap;
pub mod trace;

pub use error::{Error, ErrorKind};

/// When the process started (the first call; `main` makes it first thing): what the app's
/// "on screen after start" times count from.
pub fn process_start() -> std::time::Instant {
    static START: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    *START.get_or_init(std::time::Instant::now)
}
pub use image::{luminance, HdrImage, Rgb};
