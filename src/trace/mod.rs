//! The CPU reference path tracer of a scene ([`crate::scene`]): ray intersection
//! ([`geometry`]), BSDFs ([`material`]), the environment light ([`env`](mod@env)), the integrator and
//! split-sum shading ([`render`], [`split_sum`]), sun lights ([`sun`]), image metrics ([`compare`]) and error
//! against time ([`converge`]).
//!
//! Conventions are the crate's: right-handed, +Y up, equirect maps with `v = 0` at the top;
//! radiance in linear Rec. 709; pixel `(0, 0)` at the top left of the image.

pub mod caustics;
pub mod compare;
pub mod converge;
pub mod env;
pub mod flip;
pub mod geometry;
pub mod material;
pub mod render;
pub mod sampler;
pub mod split_sum;
pub mod sun;

pub use env::EnvFilter;
pub use render::{LightStrategy, Render, TraceOptions, Tracer};
pub use sampler::SamplerKind;
