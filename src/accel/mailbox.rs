//! What the cell-walking structures (the kd-tree and the grids) share: the
//! outward-rounded plane distances of their walks and the stack mailbox.

use crate::math::aabb::IZE_FAR;

/// A plane's `t` times this is above the exact crossing, ...
pub(crate) const T_UP: f32 = IZE_FAR;
/// ... and times this below it (for `t >= 0`; the other way round below 0).
pub(crate) const T_DOWN: f32 = 2.0 - IZE_FAR;

/// `a < b ? a : b`: `minps`'s semantics (the second operand when either is
/// NaN), so the scalar kernel rounds exactly as the packet kernel.
#[inline(always)]
pub(crate) fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// `a > b ? a : b`, as `maxps`.
#[inline(always)]
pub(crate) fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// A plane distance rounded outward: `(below, above)`; NaN stays NaN.
#[inline(always)]
pub(crate) fn widen(t: f32) -> (f32, f32) {
    if t >= 0.0 {
        (t * T_DOWN, t * T_UP)
    } else {
        (t * T_UP, t * T_DOWN)
    }
}

/// A direct-mapped table of the last triangles a ray tested, on the stack
/// (`N` a power of two; 0: no mailbox, every test is done).
pub(crate) struct Mailbox<const N: usize> {
    ids: [u32; N],
}

impl<const N: usize> Mailbox<N> {
    #[inline(always)]
    pub(crate) fn new() -> Self {
        Mailbox { ids: [u32::MAX; N] }
    }

    /// Whether `id` was tested already; records it otherwise.
    #[inline(always)]
    pub(crate) fn seen(&mut self, id: u32) -> bool {
        if N == 0 {
            return false;
        }
        let slot = &mut self.ids[id as usize & (N - 1)];
        if *slot == id {
            true
        } else {
            *slot = id;
            false
        }
    }
}
