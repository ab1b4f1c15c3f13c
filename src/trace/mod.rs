//! The reference path tracer's inputs (issue "CPU tracer"). So far: the scene description
//! ([`scene`]), shared with the bake planner.

pub mod scene;
