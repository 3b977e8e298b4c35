//! The grids' traversal: the 3D-DDA of Amanatides and Woo over one level
//! (the crossing `t` recomputed from the cell index, the start cell moved
//! back where its planes say the ray may not be in it yet), and the test of
//! one cell's triangles with the mailbox. The build and the cell layout are
//! in the parent module; the two-level grid walks its levels with these.

use super::Level;
use crate::accel::mailbox::{Mailbox, T_UP, widen};
use crate::geometry::TriangleTest;
use crate::math::{Hit, TravRay};
use glam::Vec3;

impl Level {
    /// The `t` at which the ray crosses plane `i` of axis `a` (the box's
    /// upper face as `min + res · cell`, which may differ from `max` by a
    /// rounding: only the last cell's exit, where nothing lies beyond).
    #[inline(always)]
    fn t_plane(&self, r: &TravRay, a: usize, i: u32) -> f32 {
        (self.bounds.min[a] + i as f32 * self.cell[a] - r.org[a]) * r.inv_dir[a]
    }

    /// The 3D-DDA from `t0` (the ray's entry into the box): `visit(cell,
    /// t_enter, t_exit)` for each cell along the ray, front to back, until
    /// it returns `true` (then the walk returns `true`) or the ray leaves
    /// the box (`false`).
    #[inline(always)]
    pub fn walk(
        &self,
        r: &TravRay,
        t0: f32,
        mut visit: impl FnMut(usize, f32, f32) -> bool,
    ) -> bool {
        let p = r.org + r.dir * t0;
        let mut c = [0u32; 3];
        // per axis: +1, -1 or 0 (parallel), the plane ahead is c + ahead
        let mut step = [0i32; 3];
        let mut ahead = [0u32; 3];
        let mut next = [f32::INFINITY; 3];
        for a in 0..3 {
            let n = self.res[a];
            let f = ((p[a] - self.bounds.min[a]) * self.inv_cell[a]).floor();
            let mut ci = if f >= 0.0 { (f as u32).min(n - 1) } else { 0 };
            if r.inv_dir[a].is_infinite() {
                // parallel to the axis's planes: the index stays
            } else if r.dir[a] > 0.0 {
                // back to the cell the ray is in at t0 by the planes' t
                while ci > 0 && widen(self.t_plane(r, a, ci)).1 >= t0 {
                    ci -= 1;
                }
                step[a] = 1;
                ahead[a] = 1;
                next[a] = self.t_plane(r, a, ci + 1);
            } else {
                while ci + 1 < n && widen(self.t_plane(r, a, ci + 1)).1 >= t0 {
                    ci += 1;
                }
                step[a] = -1;
                next[a] = self.t_plane(r, a, ci);
            }
            c[a] = ci;
        }
        let stride = [
            1,
            self.res[0] as isize,
            self.res[0] as isize * self.res[1] as isize,
        ];
        let stride = [0, 1, 2].map(|a| stride[a] * step[a] as isize);
        let mut idx = self.index(c) as isize;
        let mut t_enter = t0;
        loop {
            let a = if next[0] <= next[1] && next[0] <= next[2] {
                0
            } else if next[1] <= next[2] {
                1
            } else {
                2
            };
            let t_exit = next[a];
            if visit(idx as usize, t_enter, t_exit) {
                return true;
            }
            if step[a] == 0 {
                return false;
            }
            c[a] = c[a].wrapping_add_signed(step[a]);
            if c[a] >= self.res[a] {
                // past the last cell, or wrapped below the first
                return false;
            }
            idx += stride[a];
            next[a] = self.t_plane(r, a, c[a] + ahead[a]);
            t_enter = t_exit;
        }
    }
}

/// `t` rounded down by a few ulps (NaN for infinite `t`, which no
/// comparison passes).
#[inline(always)]
pub(crate) fn lower(t: f32) -> f32 {
    t - t.abs() * (T_UP - 1.0)
}

/// Test the triangles of one cell: the closest hit into `best` (`tmax`
/// follows it); `true` when `ANY_HIT` and one was found.
#[inline(always)]
pub(crate) fn test_list<T: TriangleTest, const ANY_HIT: bool, const MB: usize>(
    tris: &[[Vec3; 3]],
    ids: &[u32],
    r: &T::Ray1,
    best: &mut Hit,
    tmax: &mut f32,
    mb: &mut Mailbox<MB>,
) -> bool {
    for &id in ids {
        if mb.seen(id) {
            continue;
        }
        if let Some((t, u, v)) = T::intersect(r, tris[id as usize], *tmax)
            && best.closer(t, id)
        {
            *best = Hit { t, prim: id, u, v };
            *tmax = t;
            if ANY_HIT {
                return true;
            }
        }
    }
    false
}
