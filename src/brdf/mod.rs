//! BRDF building blocks shared by the sampling warps, the bakes and the tracers.
//!
//! Shading frame: the normal is +Z of the local frame (`cos theta = w.z`), both directions
//! point away from the surface.

pub mod ggx;
