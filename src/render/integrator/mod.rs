//! Integrators: how radiance is gathered along rays.
//!
//! - [`whitted`]: the integrator ([`whitted::Whitted`]): Whitted ray
//!   tracing (mirror and refraction rays, point and directional lights,
//!   transparent shadows), its image loop and its tiles;
//! - [`wavefront`]: the shared wavefront loop (trace, shade, shadow rays,
//!   the next bounce) and each thread's buffers;
//! - [`distribution`]: the distribution ray tracer's samples (lens, time,
//!   area lights, glossy reflection) on the same wavefronts and buffers;
//! - [`adaptive`]: the lecture's adaptive sampling of a tile;
//! - [`allocate`]: variance allocation: `spp` samples per pixel on average,
//!   shared by the noise a pilot pass measures.
//!
//! One monomorphised path per combination of the const flags
//! `TRANSPARENT`, `TEXTURES` and `DIST`.

pub mod adaptive;
pub mod allocate;
pub mod distribution;
pub mod wavefront;
pub mod whitted;
