//! Parallel drivers: a ray set traced with rayon, answers in the caller's order.

use super::Intersector;
use crate::math::{Hit, Ray};
use rayon::prelude::*;

/// Rays per rayon task: large enough to amortise scheduling, small enough to
/// balance incoherent sets.
pub const CHUNK: usize = 1024;

/// Closest hits of a ray set, one ray at a time, in parallel.
pub fn first_hits<A: Intersector>(accel: &A, rays: &[Ray], out: &mut [Hit]) {
    assert_eq!(rays.len(), out.len());
    out.par_chunks_mut(CHUNK)
        .zip(rays.par_chunks(CHUNK))
        .for_each(|(o, r)| {
            for (h, ray) in o.iter_mut().zip(r) {
                *h = accel.first_hit(ray);
            }
        });
}

/// Occlusion answers of a ray set, one ray at a time, in parallel.
pub fn any_hits<A: Intersector>(accel: &A, rays: &[Ray], out: &mut [bool]) {
    assert_eq!(rays.len(), out.len());
    out.par_chunks_mut(CHUNK)
        .zip(rays.par_chunks(CHUNK))
        .for_each(|(o, r)| {
            for (h, ray) in o.iter_mut().zip(r) {
                *h = accel.any_hit(ray);
            }
        });
}

/// Run `f` on a rayon pool of `threads` threads (0: all cores).
pub fn with_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> crate::Result<R> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| crate::Error::invalid(format!("cannot start {threads} threads: {e}")))?;
    Ok(pool.install(f))
}

/// Threads that a `--threads 0` pool gets.
pub fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Time `f` once, in seconds.
pub fn time<R>(f: impl FnOnce() -> R) -> (R, f64) {
    let t = std::time::Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64())
}
