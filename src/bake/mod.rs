//! Split-sum IBL products: the GGX-prefiltered specular cube and its mips ([`prefilter`]), the
//! BRDF integration LUT ([`brdf_lut`]), spherical-harmonic irradiance ([`sh`]) and the
//! irradiance cube by exact convolution ([`irradiance`], over texel sets from [`texels`]); what a
//! scene needs baked and why the rest is left out ([`plan`]); a whole bake with its reports and
//! its export ([`run`]); where the heavy passes run ([`device`]: the CPU, or the GPU through
//! wgpu compute with feature `gpu`); the map's lights split off as exact disks ([`suns`],
//! `bake --split-lights`). Every product reports the time it took and its error against a
//! reference computed in the same module.
//!
//! Conventions: world axes right-handed, +Y up, as everywhere in the crate; `roughness` is the
//! perceptual roughness and `alpha = roughness^2` the GGX width.

pub mod brdf_lut;
pub mod device;
pub mod gltf;
pub mod grade;
pub mod irradiance;
pub mod plan;
pub mod prefilter;
pub mod run;
pub mod sh;
pub mod split;
pub mod suns;
pub mod texels;
