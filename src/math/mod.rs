//! Small math types: rays, boxes, intervals.

pub mod aabb;
pub mod packet;
pub mod ray;
pub mod rng;
pub mod simd;

pub use aabb::Aabb;
pub use ray::{Hit, Ray, TravRay};
