//! Integrators: how radiance is gathered along rays. [`whitted`]: Whitted
//! ray tracing (mirror and refraction rays, point and directional lights,
//! transparent shadows) on wavefronts; the distribution ray tracer of the
//! next issue (area lights, lens, time, several samples per effect) runs
//! on the same wavefronts and buffers.

pub mod whitted;
