//! # envscope
//!
//! An explorer and debugger for HDR environment maps (image-based lighting).
//!
//! ## Module map
//! - [`image`]: [`image::HdrImage`] (linear RGB f32), statistics, the sanitized view.
//! - [`io`]: load/save `.hdr`, `.exr`, `.png`/`.jpg` with size limits and typed errors.
//! - [`mapping`]: equirect, cube and octahedral layouts (direction <-> uv, exact texel solid
//!   angles) and conversion between them.
//! - [`sampling`]: piecewise-constant distributions, alias tables, warps, environment
//!   samplers (`env`, `env-classic`, `env-compensated`, `uniform`), the chi-square harness and
//!   power estimators that report error against time.
//! - [`brdf`]: GGX `D`, Smith masking variants, Schlick Fresnel.
//! - [`bake`]: split-sum products so far: BRDF LUT, SH9 irradiance, irradiance cube map.
//! - [`trace`]: the CPU reference path tracer (scenes, BSDFs, env NEE + MIS, split-sum
//!   shading, image metrics, error against time).
//! - [`plot`]: log-log PNG plots (convergence reports).
//! - [`app`] (feature `gui`): the desktop explorer (eframe/egui): viewer, pdf heatmap, samples.
//! - [`gpu`] (feature `gpu`): the wgpu/WGSL path tracer, its display pass and formula parity.
//! - [`tonemap`]: exposure, tone maps, sRGB, colour maps (PNG export and the viewer).
//! - [`alloc`]: large buffers on transparent huge pages (Linux).
//! - [`progress`]: progress and cancellation for long work.
//! - [`cli`]: the `envscope` command line, a thin layer over the above.
//!
//! The core modules never depend on egui or wgpu: `cargo test --no-default-features` builds
//! and tests them alone. The `gpu` and `gui` features (on by default) gate the wgpu tracer and
//! the desktop app.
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
pub use image::{luminance, HdrImage, Rgb};
