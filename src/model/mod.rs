//! What the explorer app computes, without a UI: loading a map and what is derived from it
//! ([`map`]), the display copy, tone mapping, projections and the probe ([`display`]), a
//! strategy's pdf ([`pdf`]), drawn samples with their checks ([`samples`]), bakes ([`bake`]),
//! the BRDF LUT ([`lut`]), the lights of the map ([`lights`](mod@lights)), the convergence study ([`converge`]), the live preview worker
//! ([`preview`]) and the registry of background jobs they all run on ([`jobs`]).
//!
//! Nothing here imports egui: the app ([`crate::app`]) draws these results, the CLI's
//! `bench app` times them, and `cargo test --no-default-features` builds and tests them (the
//! preview worker then runs the CPU tracer only).

pub mod bake;
pub mod compare;
pub mod converge;
pub mod display;
pub mod jobs;
pub mod lights;
pub mod lut;
pub mod map;
pub mod pdf;
pub mod preview;
pub mod samples;
