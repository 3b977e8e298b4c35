//! Does 512-bit work lower the clock here? A fixed loop of fused
//! multiply-adds timed in 8-lane (`f32x8`, 256-bit) and 16-lane (`f32x16`,
//! 512-bit on AVX-512) vectors, on one thread and on all of them at once
//! (the frequency licence of wide vectors depends on how many cores run
//! them), interleaved round by round; `strahl bench --simd-clock` prints it.
//!
//! Two loops per width, one generic body ([`chains`]):
//! - **latency**: one dependent chain; a step takes the FMA's latency (4
//!   cycles on the Intel cores seen here), so its time is a clock reading:
//!   `implied GHz = 4 / ns per step`. Equal step times in both widths mean
//!   the 512-bit work runs at the same clock.
//! - **throughput**: 12 independent chains (enough to fill two FMA ports of
//!   4-cycle latency), reported in GFLOP/s (2 flops per lane per FMA).
//!   16 lanes giving twice the 8 lanes' rate means two 512-bit FMA ports
//!   at full clock; less means one port, or a lower clock.

use rayon::prelude::*;
use std::time::Instant;
use wide::{f32x8, f32x16};

/// An FMA vector type of the probe.
pub trait FmaLanes: Copy + Send + Sync {
    /// Lanes per vector.
    const LANES: usize;
    /// All lanes `x`.
    fn splat(x: f32) -> Self;
    /// `self * a + b`, fused.
    fn fma(self, a: Self, b: Self) -> Self;
    /// The lanes' sum.
    fn sum(self) -> f32;
}

impl FmaLanes for f32x8 {
    const LANES: usize = 8;
    #[inline(always)]
    fn splat(x: f32) -> Self {
        f32x8::splat(x)
    }
    #[inline(always)]
    fn fma(self, a: Self, b: Self) -> Self {
        self.mul_add(a, b)
    }
    fn sum(self) -> f32 {
        self.reduce_add()
    }
}

impl FmaLanes for f32x16 {
    const LANES: usize = 16;
    #[inline(always)]
    fn splat(x: f32) -> Self {
        f32x16::splat(x)
    }
    #[inline(always)]
    fn fma(self, a: Self, b: Self) -> Self {
        self.mul_add(a, b)
    }
    fn sum(self) -> f32 {
        self.reduce_add()
    }
}

/// The step of every chain: `x -> x * A + B`, which converges to
/// `B / (1 - A)` and stays finite for any number of steps.
pub const A: f32 = 0.999_9;
/// See [`A`].
pub const B: f32 = 1e-4;

/// `C` independent chains of `steps` FMAs each, from `x0`; the sum of every
/// lane of every chain (so that no step can be left out).
#[inline(never)]
pub fn chains<V: FmaLanes, const C: usize>(x0: f32, steps: u64) -> f32 {
    let (a, b) = (V::splat(A), V::splat(B));
    let mut x = [V::splat(std::hint::black_box(x0)); C];
    // no fast-math: the chains' FMAs cannot be reassociated or folded
    for _ in 0..std::hint::black_box(steps) {
        for v in x.iter_mut() {
            *v = v.fma(a, b);
        }
    }
    x.iter().map(|v| v.sum()).sum()
}

/// One probe's figures for one width and thread count.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ClockLine {
    /// Vector width in bits (256 or 512).
    pub bits: usize,
    /// Threads running the loop at once.
    pub threads: usize,
    /// Median nanoseconds per step of the dependent chain.
    pub latency_ns: f64,
    /// `4 / latency_ns`: the clock if an FMA takes 4 cycles.
    pub implied_ghz: f64,
    /// Median GFLOP/s of one thread over 12 independent chains.
    pub gflops_per_thread: f64,
}

const THROUGHPUT_CHAINS: usize = 12;

/// Seconds to run `f` on `threads` threads at once (the slowest thread).
fn timed(threads: usize, f: impl Fn() -> f32 + Sync) -> f64 {
    if threads <= 1 {
        let t = Instant::now();
        std::hint::black_box(f());
        return t.elapsed().as_secs_f64();
    }
    (0..threads)
        .into_par_iter()
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64()
        })
        .reduce(|| 0.0, f64::max)
}

/// Measure both widths on 1 thread and on `all` threads: `rounds` rounds,
/// the widths interleaved within each, `steps` steps per loop.
pub fn probe(all: usize, rounds: usize, steps: u64) -> Vec<ClockLine> {
    let mut out = Vec::new();
    let mut counts = vec![1];
    if all > 1 {
        counts.push(all);
    }
    for &threads in &counts {
        let mut lat = [Vec::new(), Vec::new()];
        let mut thr = [Vec::new(), Vec::new()];
        for _ in 0..rounds {
            lat[0].push(timed(threads, || chains::<f32x8, 1>(0.5, steps)));
            lat[1].push(timed(threads, || chains::<f32x16, 1>(0.5, steps)));
            thr[0].push(timed(threads, || {
                chains::<f32x8, THROUGHPUT_CHAINS>(0.5, steps)
            }));
            thr[1].push(timed(threads, || {
                chains::<f32x16, THROUGHPUT_CHAINS>(0.5, steps)
            }));
        }
        for (w, lanes) in [(0usize, 8usize), (1, 16)] {
            let l = super::quantile(&lat[w], 0.5) * 1e9 / steps as f64;
            let t = super::quantile(&thr[w], 0.5);
            out.push(ClockLine {
                bits: lanes * 32,
                threads,
                latency_ns: l,
                implied_ghz: 4.0 / l,
                gflops_per_thread: (THROUGHPUT_CHAINS * lanes * 2) as f64 * steps as f64 / t / 1e9,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The loops compute what they say: every lane of every chain follows
    /// the scalar recurrence (fused, as `f32::mul_add`).
    #[test]
    fn chains_follow_the_scalar_recurrence() {
        let mut x = 0.5f32;
        for _ in 0..1000 {
            x = x.mul_add(A, B);
        }
        let close = |got: f32, want: f32| (got - want).abs() <= 1e-6 * want;
        assert!(close(chains::<f32x8, 1>(0.5, 1000), x * 8.0));
        assert!(close(chains::<f32x16, 3>(0.5, 1000), x * 48.0));
        // and not the start value: the steps ran
        assert!(!close(chains::<f32x8, 1>(0.5, 1000), 0.5 * 8.0));
    }

    #[test]
    fn probe_reports_both_widths_and_thread_counts() {
        let lines = probe(2, 1, 1000);
        assert_eq!(lines.len(), 4);
        assert_eq!(
            lines
                .iter()
                .map(|l| (l.bits, l.threads))
                .collect::<Vec<_>>(),
            [(256, 1), (512, 1), (256, 2), (512, 2)]
        );
        assert!(
            lines
                .iter()
                .all(|l| l.latency_ns > 0.0 && l.gflops_per_thread > 0.0)
        );
    }
}
