//! Uniform grids: one level ([`Grid`]) and two levels ([`Grid2`], in
//! `two_level`); the 3D-DDA walk and the cell test are in `dda`.
//!
//! - Resolution: the lecture's rule, about `∛n` cells per axis, here
//!   `density · n` cells in all, shared out by the box's aspect (per axis
//!   `e_a · ∛(density · n / V)`; flat axes get one cell and the rule is
//!   applied to the others), capped at `max_cells` before anything is
//!   allocated, then lowered where inserting the triangles would cost more
//!   than [`WORK_PER_TRI`] per triangle (and one per cell), so that a build
//!   takes time and memory in proportion to its triangles whatever their
//!   shape (`Level::build`).
//! - Insertion: a triangle goes into every cell that it really overlaps
//!   (Akenine-Möller's separating-axis test, `overlap`, against the cell
//!   grown by a hair), not every cell of its bounding box; a bounding box
//!   of more than a few cells is narrowed slab by slab and row by row to
//!   the triangle's clipped parts first, so that a triangle costs about the
//!   cells it overlaps and the rows it crosses (`Level::candidates`).
//!   Cells are a compressed list (offsets and one array of triangle
//!   numbers), filled in two passes (count, then fill) so that the
//!   reference count is checked before it is allocated.
//! - Traversal: the 3D-DDA of Amanatides and Woo ("A Fast Voxel Traversal
//!   Algorithm for Ray Tracing", Eurographics 1987): per axis the cell
//!   index, the step and the `t` of the next crossing, always the nearest
//!   crossing next. The crossing `t` is recomputed from the cell index (no
//!   accumulated `t += Δt` drift), and the start cell, found from the entry
//!   point, is moved back where the `t` of its planes says the ray may not
//!   be in it yet. A cell's triangles are tested with the mailbox; the walk
//!   stops when the closest hit (or the ray's end) lies before the cell's
//!   exit, the exit rounded down a few ulps.
//! - Mailboxing: the lecture's mailbox keeps a ray id per triangle, which
//!   is shared state and breaks with threads; here each query keeps a small
//!   direct-mapped table of the triangles it tested, on its own stack
//!   (32 entries): correct with any number of threads, no allocation.
//! - Two levels ([`Grid2`]): the lecture's remedy for "a football in a
//!   stadium". A coarse grid at 1/64 of the density (a quarter of the cells
//!   per axis), and each coarse cell with more than [`SUB_MIN`] triangles
//!   holds a finer grid over the exact bounds of its triangles clipped to
//!   the cell, at the full density for its count; the walk descends into it
//!   over the ray's interval in the cell.
//!
//! Measured on the bunny (one thread, best of 7 interleaved passes on a
//! 2-core machine shared with other builds; Mrays/s on the standard sets,
//! primary / shadow / diffuse / random):
//! - At 512²: the grid 1.8 / 0.9 / 0.9 / 1.2, the two-level grid
//!   3.8 / 1.7 / 1.7 / 2.1; the mailbox gains 2–4 % on one level (2.3 list
//!   entries per triangle: few repeated tests) and 2–6 % on two.
//! - At 192², primary: the density 2 is the best of 0.5, 1, 2, 4, 8 (1.26,
//!   1.45, 1.54, 1.49, 1.37); for the two-level grid the coarse level at
//!   1/64 of the density (2.9) against the dead ends 1/8 (2.6) and 1/2
//!   (2.1), and fine grids above 4 or 12 triangles alike, above 24 slower.

mod dda;
pub(crate) mod overlap;
mod two_level;

pub(crate) use dda::{lower, test_list};
pub use two_level::{Grid2, SUB_MIN, TOP_FACTOR};

use crate::accel::clip::{clip_bounds, f32_down, f32_up};
use crate::accel::clip::{copy_triangles, finite};
use crate::accel::mailbox::Mailbox;
use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::{Aabb, Hit, Ray};
use crate::trace::Intersector;
use glam::Vec3;
use overlap::tri_box_overlap64;
use std::marker::PhantomData;

/// The mailbox of the grid kernels (entries; a power of two).
pub(crate) const GRID_MAILBOX: usize = 32;

/// The most cells a grid may have at all.
pub const MAX_GRID_CELLS: usize = 1 << 30;

/// A grid holds at most `REF_LIMIT_FACTOR · (cells + triangles)` list
/// entries, or [`REF_LIMIT_MIN`] where that is more (ordinary meshes need
/// 2–8 per triangle); past it the build is an error, found while counting,
/// before the lists are allocated.
const REF_LIMIT_FACTOR: usize = 64;
/// 2^27 entries: 512 MiB of lists.
const REF_LIMIT_MIN: usize = 1 << 27;

/// The insertion work (cells offered, slabs and rows clipped) that a
/// level's build may spend (`Level::build`): `WORK_PER_TRI` per triangle
/// and one per cell. At the default density ordinary meshes cost 2–10 per
/// triangle (the bunny 2.6, Sponza 4.3, the degenerate mix 10) and the
/// random soup of large triangles 22, and keep their resolution; 2^20
/// slivers from a shared corner cost 264 at the rule's 128³ cells and get
/// 17³, 2^20 copies of one triangle cost 25 000 at 161 × 161 × 81 and get
/// 4 × 4 × 1 (a build of a few seconds either way, where visiting every
/// cell of the bounding boxes took minutes).
pub const WORK_PER_TRI: u64 = 32;

/// Triangles sampled for the estimate of a level's insertion work.
const SAMPLE: usize = 4096;

/// Bounding boxes of more cells than this are narrowed row by row before
/// the cells are tested (`Level::candidates`).
const NARROW_MIN: u64 = 8;

/// The slabs and rows that narrowed insertion clips a triangle to are the
/// cells' grown by this many slacks: more than the one slack of the
/// overlap test (no point of the triangle in a grown cell is lost to a
/// rounding), less than the two that validation allows.
const BAND_GROWTH: f64 = 1.5;

/// Options of the grid builds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridOptions {
    /// Cells per triangle (the rule's factor): `density · n` cells in all.
    pub density: f32,
    /// The cap on the number of cells (at most [`MAX_GRID_CELLS`]).
    pub max_cells: usize,
}

impl Default for GridOptions {
    fn default() -> Self {
        GridOptions {
            density: 2.0,
            max_cells: 1 << 24,
        }
    }
}

impl GridOptions {
    /// Bad options are errors.
    pub fn check(&self) -> crate::Result<()> {
        if !(self.density.is_finite() && self.density > 0.0) {
            return Err(crate::Error::invalid(format!(
                "grid density {} must be finite and positive",
                self.density
            )));
        }
        if self.max_cells == 0 || self.max_cells > MAX_GRID_CELLS {
            return Err(crate::Error::invalid(format!(
                "grid cell limit {} is out of range 1..={MAX_GRID_CELLS}",
                self.max_cells
            )));
        }
        Ok(())
    }
}

/// The resolution for `n` triangles in `b`: about `density · n` cells in
/// all (at least 1, at most `max_cells`), shared by the box's aspect.
pub fn resolution(n: usize, b: &Aabb, density: f32, max_cells: usize) -> [u32; 3] {
    let max_cells = max_cells.max(1);
    if b.is_empty() || n == 0 {
        return [1; 3];
    }
    let e = b.extent();
    let e = [e.x as f64, e.y as f64, e.z as f64];
    if !e.iter().all(|x| x.is_finite()) {
        return [1; 3];
    }
    let target = (density as f64 * n as f64).clamp(1.0, max_cells as f64);
    let mut res = [1u32; 3];
    let mut active: Vec<usize> = (0..3).filter(|&a| e[a] > 0.0).collect();
    // Axes the rule gives less than one cell get one; the rule is then
    // applied to the others.
    loop {
        if active.is_empty() {
            break;
        }
        let vol: f64 = active.iter().map(|&a| e[a]).product();
        let s = (target / vol).powf(1.0 / active.len() as f64);
        let thin: Vec<usize> = active.iter().copied().filter(|&a| e[a] * s < 1.0).collect();
        if thin.is_empty() {
            for &a in &active {
                res[a] = (e[a] * s).round().clamp(1.0, max_cells as f64) as u32;
            }
            break;
        }
        active.retain(|a| !thin.contains(a));
    }
    // Rounding may overshoot the cap: shrink the largest axis until it fits.
    while res.iter().map(|&r| r as u64).product::<u64>() > max_cells as u64 {
        let a = (0..3).max_by_key(|&a| res[a]).unwrap_or(0);
        res[a] = (res[a] - (res[a] / 8).max(1)).max(1);
    }
    res
}

/// One grid level: its box and resolution, and per cell a list of
/// triangle numbers (`refs[start[c]..start[c + 1]]`, ascending).
#[derive(Clone, Debug)]
pub(crate) struct Level {
    pub bounds: Aabb,
    pub res: [u32; 3],
    pub cell: Vec3,
    pub inv_cell: Vec3,
    pub start: Vec<u32>,
    pub refs: Vec<u32>,
    /// How much the cells are grown for insertion (and shrunk by validate).
    pub slack: f64,
    /// The insertion work of the kept lists' counting pass (`fill`, as
    /// [`candidates`](Self::candidates) counts it): within twice the
    /// build's budget and one per cell (`Level::build`).
    pub work: u64,
    /// The insertion work of the whole build: the estimates and counting
    /// passes of every resolution tried, the kept one included.
    pub spent: u64,
}

impl Level {
    /// A level over `bounds` with resolution `res` and no lists yet.
    pub fn new(bounds: Aabb, res: [u32; 3]) -> Self {
        let e = if bounds.is_empty() {
            Vec3::ZERO
        } else {
            bounds.extent()
        };
        let r = Vec3::new(res[0] as f32, res[1] as f32, res[2] as f32);
        // An extent that overflows (corners near ±f32::MAX) has one cell;
        // a finite stand-in keeps `min + 0 · cell` from being NaN.
        let cell = (e / r).min(Vec3::splat(f32::MAX));
        let inv_cell = Vec3::select(cell.cmpgt(Vec3::ZERO), r / e, Vec3::ZERO);
        let scale = if bounds.is_empty() {
            0.0
        } else {
            bounds.min.abs().max(bounds.max.abs()).max_element() as f64
        };
        let slack = e.max_element().min(f32::MAX) as f64 * (2f64).powi(-16)
            + scale * (2f64).powi(-22)
            + 1e-30;
        Level {
            bounds,
            res,
            cell,
            inv_cell,
            start: Vec::new(),
            refs: Vec::new(),
            slack,
            work: 0,
            spent: 0,
        }
    }

    pub fn cells(&self) -> usize {
        self.res.iter().map(|&r| r as usize).product()
    }

    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.start.len() * 4 + self.refs.len() * 4
    }

    /// Plane `i` of axis `a`: the lower face of cell `i` (`res` is the
    /// upper face of the last cell, the box's face exactly).
    #[inline(always)]
    pub fn plane(&self, a: usize, i: u32) -> f32 {
        if i >= self.res[a] {
            self.bounds.max[a]
        } else if i == 0 {
            self.bounds.min[a]
        } else {
            self.bounds.min[a] + i as f32 * self.cell[a]
        }
    }

    #[inline(always)]
    pub fn index(&self, c: [u32; 3]) -> usize {
        (c[2] as usize * self.res[1] as usize + c[1] as usize) * self.res[0] as usize
            + c[0] as usize
    }

    pub fn coords(&self, i: usize) -> [u32; 3] {
        let (rx, ry) = (self.res[0] as usize, self.res[1] as usize);
        [
            (i % rx) as u32,
            (i / rx % ry) as u32,
            (i / (rx * ry)) as u32,
        ]
    }

    pub fn cell_box(&self, c: [u32; 3]) -> Aabb {
        let lo = Vec3::new(
            self.plane(0, c[0]),
            self.plane(1, c[1]),
            self.plane(2, c[2]),
        );
        let hi = Vec3::new(
            self.plane(0, c[0] + 1),
            self.plane(1, c[1] + 1),
            self.plane(2, c[2] + 1),
        );
        Aabb::new(lo, hi)
    }

    #[inline(always)]
    pub fn list(&self, cell: usize) -> &[u32] {
        &self.refs[self.start[cell] as usize..self.start[cell + 1] as usize]
    }

    /// The cells of axis `a` whose closed extent meets `[lo, hi]`.
    pub fn range(&self, a: usize, lo: f32, hi: f32) -> (u32, u32) {
        let n = self.res[a];
        let guess = |x: f32| {
            let f = ((x - self.bounds.min[a]) * self.inv_cell[a]).floor();
            if f >= 0.0 { (f as u32).min(n - 1) } else { 0 }
        };
        let mut i = guess(lo);
        while i > 0 && self.plane(a, i) >= lo {
            i -= 1;
        }
        while i + 1 < n && self.plane(a, i + 1) < lo {
            i += 1;
        }
        let mut j = guess(hi).max(i);
        while j + 1 < n && self.plane(a, j + 1) <= hi {
            j += 1;
        }
        while j > i && self.plane(a, j) > hi {
            j -= 1;
        }
        (i, j)
    }

    /// The cells a triangle is inserted into: those of its bounds (grown by
    /// the slack) that it overlaps, grown by the slack.
    pub fn for_each_cell(&self, t: &[Vec3; 3], mut f: impl FnMut(usize)) {
        self.candidates(t, u64::MAX, |y, z, (x0, x1), test| {
            for x in x0..=x1 {
                if self.overlaps(t, [x, y, z], test) {
                    f(self.index([x, y, z]));
                }
            }
        });
    }

    /// Whether `t` overlaps cell `c` grown by the slack (`true` without the
    /// test unless `test`).
    #[inline]
    fn overlaps(&self, t: &[Vec3; 3], c: [u32; 3], test: bool) -> bool {
        !test || {
            let (lo, hi) = overlap::grown(&self.cell_box(c), self.slack);
            tri_box_overlap64(t, lo, hi)
        }
    }

    /// The cells of a triangle's bounds (grown by the slack) that it may
    /// overlap, by rows: `row(y, z, (x0, x1), test)`, where `test` says
    /// whether the cells still need the overlap test. Returns the work:
    /// cells offered and bands clipped; stops once it passes `limit`.
    ///
    /// Bounds of one cell need no test. Bounds of up to [`NARROW_MIN`]
    /// cells are offered whole, for the test. Larger bounds are not walked
    /// cell by cell: the triangle is clipped to each z slab, that polygon to
    /// each y row, and the row's cells are those of the clipped polygon's x
    /// extent (grown by the slack), the slab and row grown by
    /// [`BAND_GROWTH`] slacks. Every point of the triangle in a cell grown
    /// by one slack is kept (so every cell the triangle overlaps is listed),
    /// and every cell offered holds a point of the triangle within
    /// `BAND_GROWTH` slacks of it, the polygon being convex (so within the
    /// two slacks that validation allows), without a test. A sliver across
    /// the box or a large tilted triangle costs the cells it overlaps and
    /// the rows it crosses, not the cells of its bounds.
    fn candidates(
        &self,
        t: &[Vec3; 3],
        limit: u64,
        mut row: impl FnMut(u32, u32, (u32, u32), bool),
    ) -> u64 {
        let b = Aabb::from_points(t);
        let s = self.slack as f32;
        let r = [0, 1, 2].map(|a| self.range(a, b.min[a] - s, b.max[a] + s));
        let n = r.map(|(i, j)| (j - i) as u64 + 1);
        if n == [1; 3] {
            row(r[1].0, r[2].0, r[0], false);
            return 1;
        }
        if n[0] * n[1] * n[2] <= NARROW_MIN {
            for z in r[2].0..=r[2].1 {
                for y in r[1].0..=r[1].1 {
                    row(y, z, r[0], true);
                }
            }
            return n[0] * n[1] * n[2];
        }
        let g = BAND_GROWTH * self.slack;
        let clips = std::cell::Cell::new(0u64);
        // `p` cut to the band of cell `i` of axis `a` (grown by `g`), where
        // it reaches out of the band
        let narrow = |p: &Poly, a: usize, i: u32| {
            let (lo, hi) = (self.plane(a, i) as f64 - g, self.plane(a, i + 1) as f64 + g);
            match p.extent(a) {
                Some((l, h)) if l < lo || h > hi => {
                    clips.set(clips.get() + 1);
                    p.band(a, (lo, hi))
                }
                _ => *p,
            }
        };
        // the cells of axis `a` whose extent meets `p`'s, grown by the slack
        // (none where `p` is empty or, beyond the box, meets none)
        let cells = |p: &Poly, a: usize| {
            let (lo, hi) = p.extent(a)?;
            let (lo, hi) = (f32_down(lo) - s, f32_up(hi) + s);
            (lo <= self.bounds.max[a] && hi >= self.bounds.min[a]).then(|| self.range(a, lo, hi))
        };
        let whole = Poly::triangle(t);
        let mut offered = 0u64;
        for z in r[2].0..=r[2].1 {
            let slab = narrow(&whole, 2, z);
            let Some((y0, y1)) = cells(&slab, 1) else {
                continue;
            };
            for y in y0..=y1 {
                let part = narrow(&slab, 1, y);
                let Some(x) = cells(&part, 0) else {
                    continue;
                };
                row(y, z, x, part.loose);
                offered += (x.1 - x.0) as u64 + 1;
                if offered + clips.get() > limit {
                    return offered + clips.get();
                }
            }
        }
        offered + clips.get()
    }

    /// The insertion work of `ids` ([`candidates`](Self::candidates)),
    /// estimated from every triangle or, past [`SAMPLE`] triangles, from
    /// `SAMPLE` of them at a fixed stride; counting stops once the sample
    /// passes its share of twice `cap` (the estimate is then a lower bound
    /// above `cap`).
    /// Returns the estimate and the work the sample itself cost.
    fn estimate(&self, tris: &[[Vec3; 3]], ids: &[u32], cap: u64) -> (u64, u64) {
        let stride = ids.len().div_ceil(SAMPLE).max(1);
        let sample = ids.len().div_ceil(stride);
        let allowed = (2.0 * cap as f64 * sample as f64 / ids.len().max(1) as f64) as u64;
        let (mut work, mut seen) = (0u64, 0u64);
        for &id in ids.iter().step_by(stride) {
            work += self.candidates(
                &tris[id as usize],
                allowed - work.min(allowed),
                |_, _, _, _| {},
            );
            seen += 1;
            if work > allowed {
                break;
            }
        }
        (
            (work as f64 * ids.len() as f64 / seen.max(1) as f64) as u64,
            work,
        )
    }

    /// A level over `bounds` for the triangles `ids`, at resolution `res`
    /// or coarser, with its lists: while inserting the triangles would cost
    /// more than `budget` and one per cell (estimated first, then counted
    /// exactly while filling, where more than twice that stops the fill),
    /// every axis is scaled down by one factor, from the overshoot (at most
    /// 0.9, so that each round shrinks). One cell costs one per triangle,
    /// so a budget of at least one per triangle always ends.
    pub fn build(
        bounds: Aabb,
        mut res: [u32; 3],
        tris: &[[Vec3; 3]],
        ids: &[u32],
        budget: u64,
    ) -> crate::Result<Self> {
        let shrink = |res: [u32; 3], cap: u64, work: f64| {
            let axes = res.iter().filter(|&&r| r > 1).count().max(1);
            let f = (cap as f64 / work).powf(1.0 / axes.min(2) as f64).min(0.9);
            res.map(|r| ((r as f64 * f) as u32).max(1))
        };
        let mut spent = 0u64;
        loop {
            let mut level = Level::new(bounds, res);
            let cap = budget.saturating_add(level.cells() as u64);
            if res != [1; 3] {
                let (est, sampled) = level.estimate(tris, ids, cap);
                spent = spent.saturating_add(sampled);
                if est > cap {
                    res = shrink(res, cap, est as f64);
                    continue;
                }
            }
            match level.fill(tris, ids, cap.saturating_mul(2))? {
                Ok(work) => {
                    level.work = work;
                    level.spent = spent.saturating_add(work);
                    return Ok(level);
                }
                Err((work, seen)) => {
                    spent = spent.saturating_add(work);
                    let est = work as f64 * ids.len() as f64 / seen.max(1) as f64;
                    res = shrink(res, cap, est);
                }
            }
        }
    }

    /// Fill the lists with `ids` (ascending), in two passes so that the
    /// number of references is checked before the list is allocated. When
    /// the first pass's work passes `work_cap`, it stops and returns the
    /// work and the triangles counted so far as `Err` (the level stays
    /// empty); a filled level returns its first pass's work as `Ok`.
    fn fill(
        &mut self,
        tris: &[[Vec3; 3]],
        ids: &[u32],
        work_cap: u64,
    ) -> crate::Result<Result<u64, (u64, usize)>> {
        let cells = self.cells();
        let mut count = vec![0u32; cells + 1];
        let mut total = 0usize;
        let mut work = 0u64;
        let limit = REF_LIMIT_FACTOR
            .saturating_mul(cells + ids.len())
            .max(REF_LIMIT_MIN)
            .min(u32::MAX as usize);
        for (k, &id) in ids.iter().enumerate() {
            let t = &tris[id as usize];
            work += self.candidates(t, u64::MAX, |y, z, (x0, x1), test| {
                for x in x0..=x1 {
                    if self.overlaps(t, [x, y, z], test) {
                        count[self.index([x, y, z])] += 1;
                        total += 1;
                    }
                }
            });
            if work > work_cap && self.res != [1; 3] {
                return Ok(Err((work, k + 1)));
            }
            if total > limit {
                return Err(crate::Error::invalid(format!(
                    "the grid would hold more than {limit} triangle references; lower the density"
                )));
            }
        }
        // prefix sums: start[c] is the first entry of cell c
        let mut acc = 0u32;
        for c in count.iter_mut() {
            let n = *c;
            *c = acc;
            acc += n;
        }
        let mut refs = vec![0u32; total];
        let mut cursor = count.clone();
        for &id in ids {
            self.for_each_cell(&tris[id as usize], |c| {
                refs[cursor[c] as usize] = id;
                cursor[c] += 1;
            });
        }
        self.start = count;
        self.refs = refs;
        Ok(Ok(work))
    }
}

/// Corners a [`Poly`] may hold: a convex polygon clipped by four planes
/// has at most 7; roundings may add a few.
const POLY_MAX: usize = 12;

/// A convex polygon in `f64`: a triangle clipped by up to four planes.
#[derive(Clone, Copy)]
struct Poly {
    n: usize,
    p: [[f64; 3]; POLY_MAX],
    /// A clip was skipped (too many corners): the polygon holds the part
    /// it stands for, and more, and its cells need the overlap test.
    loose: bool,
}

impl Poly {
    fn triangle(t: &[Vec3; 3]) -> Self {
        let mut p = [[0.0; 3]; POLY_MAX];
        for (q, v) in p.iter_mut().zip(t) {
            *q = [v.x as f64, v.y as f64, v.z as f64];
        }
        Poly {
            n: 3,
            p,
            loose: false,
        }
    }

    /// The part with `lo <= p[a] <= hi` (Sutherland–Hodgman on the two
    /// planes; a crossing point is within a few `f64` ulps of the exact one).
    fn band(&self, a: usize, (lo, hi): (f64, f64)) -> Self {
        self.half(a, lo, false).half(a, hi, true)
    }

    /// The part with `p[a] <= plane` (`upper`) or `p[a] >= plane`.
    fn half(&self, a: usize, plane: f64, upper: bool) -> Self {
        let inside = |q: &[f64; 3]| if upper { q[a] <= plane } else { q[a] >= plane };
        let mut out = Poly {
            n: 0,
            p: [[0.0; 3]; POLY_MAX],
            loose: self.loose,
        };
        for i in 0..self.n {
            let (u, v) = (self.p[i], self.p[(i + 1) % self.n]);
            let (iu, iv) = (inside(&u), inside(&v));
            let cross = iu != iv && u[a] != plane && v[a] != plane;
            if out.n + iu as usize + cross as usize > POLY_MAX {
                return Poly {
                    loose: true,
                    ..*self
                };
            }
            if iu {
                out.p[out.n] = u;
                out.n += 1;
            }
            if cross {
                // strictly on both sides: the denominator is not zero
                let f = (plane - u[a]) / (v[a] - u[a]);
                let mut q = [0.0; 3];
                for k in 0..3 {
                    q[k] = u[k] + f * (v[k] - u[k]);
                }
                q[a] = plane;
                out.p[out.n] = q;
                out.n += 1;
            }
        }
        out
    }

    /// The extent on axis `a`, or `None` for the empty polygon.
    fn extent(&self, a: usize) -> Option<(f64, f64)> {
        (self.n > 0).then(|| {
            self.p[..self.n]
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
                    (lo.min(q[a]), hi.max(q[a]))
                })
        })
    }
}

/// The finite triangles' numbers and their bounds.
pub(crate) fn finite_ids(tris: &[[Vec3; 3]]) -> (Vec<u32>, Aabb) {
    let mut ids = Vec::with_capacity(tris.len());
    let mut b = Aabb::EMPTY;
    for (i, t) in tris.iter().enumerate() {
        if finite(t) {
            ids.push(i as u32);
            b = b.union(Aabb::from_points(t));
        }
    }
    (ids, b)
}

/// A uniform grid over a triangle mesh, with triangle test `T`. Owns a copy
/// of the triangles.
#[derive(Clone, Debug)]
pub struct Grid<T: TriangleTest> {
    pub(crate) level: Level,
    /// The corners of triangle `i` (the mesh's, exactly), the non-finite ones
    /// included (no cell lists them).
    pub tris: Vec<[Vec3; 3]>,
    /// Whether the kernels use the stack mailbox.
    pub mailbox: bool,
    _t: PhantomData<T>,
}

impl<T: TriangleTest> Grid<T> {
    /// Build over `mesh`. Triangles with a non-finite corner are left out.
    pub fn build(mesh: &TriangleMesh, opts: &GridOptions) -> crate::Result<Self> {
        opts.check()?;
        let tris = copy_triangles(mesh, u32::MAX as usize - 1)?;
        let (ids, bounds) = finite_ids(&tris);
        let res = resolution(ids.len(), &bounds, opts.density, opts.max_cells);
        let level = Level::build(bounds, res, &tris, &ids, WORK_PER_TRI * ids.len() as u64)?;
        Ok(Grid {
            level,
            tris,
            mailbox: true,
            _t: PhantomData,
        })
    }

    /// Cells per axis.
    pub fn resolution(&self) -> [u32; 3] {
        self.level.res
    }

    /// Cells in all: the product of [`Grid::resolution`].
    pub fn cell_count(&self) -> usize {
        self.level.cells()
    }

    /// Entries in the cells' lists.
    pub fn ref_count(&self) -> usize {
        self.level.refs.len()
    }

    /// Bytes of the cell offsets (and the level's header).
    pub fn node_bytes(&self) -> usize {
        self.level.bytes() - self.level.refs.len() * 4
    }

    /// Bytes of the cells' lists and the copied triangles.
    pub fn leaf_bytes(&self) -> usize {
        self.level.refs.len() * 4 + self.tris.len() * std::mem::size_of::<[Vec3; 3]>()
    }

    /// Bytes of the cell offsets, the lists and the copied triangles.
    pub fn bytes(&self) -> usize {
        self.node_bytes() + self.leaf_bytes()
    }

    /// The insertion work of the kept lists (cells offered, slabs and rows
    /// clipped, as counted while filling them): at most twice
    /// [`WORK_PER_TRI`] per finite triangle and one per cell (the budget of
    /// `Level::build`). A count, not a time, for tests to bound.
    pub fn build_work(&self) -> u64 {
        self.level.work
    }

    /// The insertion work of the whole build: the kept lists'
    /// ([`build_work`](Self::build_work)) and that of every coarser
    /// resolution tried first (estimates and abandoned counting passes).
    pub fn build_work_spent(&self) -> u64 {
        self.level.spent
    }

    /// Check the grid against `mesh`: lists well formed and ascending, no
    /// triangle listed in a cell it misses, every triangle listed in every
    /// cell it overlaps (cells shrunk by the insertion slack).
    pub fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        check_copy(&self.tris, mesh)?;
        let (ids, bounds) = finite_ids(&self.tris);
        if bounds != self.level.bounds {
            return Err(format!(
                "grid box {:?}, the triangles' {bounds:?}",
                self.level.bounds
            ));
        }
        check_level(&self.level, &self.tris, "grid")?;
        for &id in &ids {
            let t = &self.tris[id as usize];
            covered(&self.level, t, |c| listed(&self.level, c, id, "grid"))?;
        }
        Ok(())
    }

    #[inline(always)]
    fn trace_mb<const ANY_HIT: bool, const MB: usize>(&self, r: &T::Ray1, t0: f32) -> Hit {
        let mut best = Hit::MISS;
        let mut tmax = r.tmax;
        let mut mb = Mailbox::<MB>::new();
        self.level.walk(r, t0, |cell, _, t_exit| {
            if test_list::<T, ANY_HIT, MB>(
                &self.tris,
                self.level.list(cell),
                r,
                &mut best,
                &mut tmax,
                &mut mb,
            ) {
                return true;
            }
            tmax < lower(t_exit)
        });
        best
    }
}

impl<T: TriangleTest> Intersector for Grid<T> {
    type Test = T;

    #[inline]
    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        if !ray.is_valid() {
            return Hit::MISS;
        }
        let r = T::setup(ray);
        let Some((t0, _)) = self
            .level
            .bounds
            .intersect(r.org, r.inv_dir, r.tmin, r.tmax)
        else {
            return Hit::MISS;
        };
        if self.mailbox {
            self.trace_mb::<ANY_HIT, GRID_MAILBOX>(&r, t0)
        } else {
            self.trace_mb::<ANY_HIT, 0>(&r, t0)
        }
    }
}

// ---------------------------------------------------------------------------
// validation helpers, shared with the two-level grid
// ---------------------------------------------------------------------------

pub(crate) fn check_copy(tris: &[[Vec3; 3]], mesh: &TriangleMesh) -> Result<(), String> {
    if tris.len() != mesh.len() {
        return Err(format!("{} triangles copied of {}", tris.len(), mesh.len()));
    }
    for (i, t) in tris.iter().enumerate() {
        let m = mesh.triangle(i);
        if t.iter()
            .zip(&m)
            .any(|(a, b)| a.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits))
        {
            return Err(format!("triangle {i} is not the mesh's"));
        }
    }
    Ok(())
}

/// Offsets and lists well formed, lists ascending, every entry a finite
/// triangle that overlaps its cell (grown by twice the slack).
pub(crate) fn check_level(l: &Level, tris: &[[Vec3; 3]], what: &str) -> Result<(), String> {
    let cells = l.cells();
    if l.start.len() != cells + 1 || l.start[0] != 0 || l.start[cells] as usize != l.refs.len() {
        return Err(format!("{what}: cell offsets malformed"));
    }
    if l.res.contains(&0) {
        return Err(format!("{what}: resolution {:?}", l.res));
    }
    for c in 0..cells {
        if l.start[c] > l.start[c + 1] {
            return Err(format!("{what}: offsets of cell {c} decrease"));
        }
        let ids = l.list(c);
        let (lo, hi) = overlap::grown(&l.cell_box(l.coords(c)), 2.0 * l.slack);
        for (j, &id) in ids.iter().enumerate() {
            if j > 0 && ids[j - 1] >= id {
                return Err(format!("{what}: cell {c}: list not strictly ascending"));
            }
            let t = tris
                .get(id as usize)
                .ok_or(format!("{what}: cell {c} lists triangle {id}"))?;
            if !finite(t) {
                return Err(format!(
                    "{what}: cell {c} lists the non-finite triangle {id}"
                ));
            }
            if !tri_box_overlap64(t, lo, hi) {
                return Err(format!(
                    "{what}: cell {c} lists triangle {id}, which misses it"
                ));
            }
        }
    }
    Ok(())
}

/// Call `f` for every cell of `l` that `t` overlaps with the cell shrunk by
/// the slack. Bounds of more than [`NARROW_MIN`] cells are narrowed to the
/// triangle's part in each slab and row first, by the kd-tree's clipping
/// (`clip_bounds`, whose bounds contain the exact part), not by the
/// insertion's own polygons: a check independent of what it checks.
pub(crate) fn covered(
    l: &Level,
    t: &[Vec3; 3],
    mut f: impl FnMut(usize) -> Result<(), String>,
) -> Result<(), String> {
    let b = Aabb::from_points(t);
    let r = [0, 1, 2].map(|a| l.range(a, b.min[a], b.max[a]));
    let mut test = |c: [u32; 3]| {
        let (lo, hi) = overlap::grown(&l.cell_box(c), -l.slack);
        if tri_box_overlap64(t, lo, hi) {
            f(l.index(c))
        } else {
            Ok(())
        }
    };
    let n: u64 = r.iter().map(|&(i, j)| (j - i) as u64 + 1).product();
    if n <= NARROW_MIN {
        for z in r[2].0..=r[2].1 {
            for y in r[1].0..=r[1].1 {
                for x in r[0].0..=r[0].1 {
                    test([x, y, z])?;
                }
            }
        }
        return Ok(());
    }
    let with = |b: &Aabb, a: usize, i: u32| {
        let mut out = *b;
        out.min[a] = l.plane(a, i);
        out.max[a] = l.plane(a, i + 1);
        out
    };
    for z in r[2].0..=r[2].1 {
        let Some(slab) = clip_bounds(t, &with(&b, 2, z)) else {
            continue;
        };
        let (y0, y1) = l.range(1, slab.min.y, slab.max.y);
        for y in y0..=y1 {
            let Some(part) = clip_bounds(t, &with(&slab, 1, y)) else {
                continue;
            };
            let (x0, x1) = l.range(0, part.min.x, part.max.x);
            for x in x0..=x1 {
                test([x, y, z])?;
            }
        }
    }
    Ok(())
}

pub(crate) fn listed(l: &Level, c: usize, id: u32, what: &str) -> Result<(), String> {
    if l.list(c).binary_search(&id).is_ok() {
        Ok(())
    } else {
        Err(format!(
            "{what}: triangle {id} overlaps cell {c} {:?} but is not listed there",
            l.cell_box(l.coords(c))
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rng::SplitMix64;

    /// The narrowed insertion against the plain walk over the bounding
    /// box: every cell the triangle overlaps grown by the slack is listed,
    /// and every listed cell is overlapped grown by two slacks, for large,
    /// sliver and zero-area triangles that meet the box and reach out of it.
    #[test]
    fn narrowed_insertion_lists_what_the_box_walk_does() {
        let mut rng = SplitMix64::new(3);
        let l = Level::new(Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0)), [13, 9, 11]);
        let mut narrowed = 0;
        for k in 0..3000 {
            let size = [2.0, 0.6, 0.1][k % 3];
            let c = rng.point_in(Vec3::splat(-1.5), Vec3::splat(1.5));
            let mut t = [0; 3].map(|_| c + rng.point_in(Vec3::splat(-size), Vec3::splat(size)));
            match k % 5 {
                0 => t[2] = t[1],                             // a segment
                1 => t[2] = t[0] + (t[1] - t[0]) * 0.5,       // collinear
                2 => t[1] = t[0] + Vec3::new(1e-6, 0.0, 0.0), // a sliver
                _ => {}
            }
            // (a level holds triangles that meet its box)
            if !tri_box_overlap64(&t, [-1.0; 3], [1.0; 3]) {
                continue;
            }
            let mut got = Vec::new();
            l.for_each_cell(&t, |c| got.push(c));
            let b = Aabb::from_points(&t);
            let s = l.slack as f32;
            let r = [0, 1, 2].map(|a| l.range(a, b.min[a] - s, b.max[a] + s));
            let cells: u32 = r.iter().map(|&(i, j)| j - i + 1).product();
            narrowed += (cells as u64 > NARROW_MIN) as usize;
            for z in r[2].0..=r[2].1 {
                for y in r[1].0..=r[1].1 {
                    for x in r[0].0..=r[0].1 {
                        let (lo, hi) = overlap::grown(&l.cell_box([x, y, z]), l.slack);
                        if tri_box_overlap64(&t, lo, hi) {
                            assert!(
                                got.contains(&l.index([x, y, z])),
                                "{t:?} overlaps cell {:?} but is not listed",
                                [x, y, z]
                            );
                        }
                    }
                }
            }
            for &c in &got {
                let (lo, hi) = overlap::grown(&l.cell_box(l.coords(c)), 2.0 * l.slack);
                assert!(
                    tri_box_overlap64(&t, lo, hi),
                    "{t:?} listed in cell {c}, which it misses"
                );
            }
        }
        assert!(narrowed > 500, "{narrowed} triangles narrowed");
    }

    /// A level's build stays within its budget: 2^14 slivers across the
    /// box and 2^14 copies of one big triangle get coarser grids whose
    /// insertion costs at most twice the budget, and are valid.
    #[test]
    fn builds_are_held_to_their_work_budget() {
        let mut rng = SplitMix64::new(5);
        let n = 1 << 14;
        let fan: Vec<[Vec3; 3]> = (0..n)
            .map(|_| {
                let a = rng.point_in(Vec3::splat(-1.0), Vec3::splat(1.0));
                [Vec3::ZERO, a, a * 1.01 + Vec3::splat(0.001)]
            })
            .collect();
        let copies = vec![
            [
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, 0.25),
                Vec3::new(0.0, 1.0, 0.5)
            ];
            n
        ];
        for tris in [fan, copies] {
            let (ids, bounds) = finite_ids(&tris);
            let rule = resolution(ids.len(), &bounds, 2.0, 1 << 24);
            let budget = WORK_PER_TRI * n as u64;
            let l = Level::build(bounds, rule, &tris, &ids, budget).unwrap();
            let work: u64 = ids
                .iter()
                .map(|&id| l.candidates(&tris[id as usize], u64::MAX, |_, _, _, _| {}))
                .sum();
            assert!(l.cells() < rule.iter().map(|&r| r as usize).product::<usize>());
            assert!(
                work <= 2 * (budget + l.cells() as u64),
                "{:?}: work {work} for budget {budget}",
                l.res
            );
            // the recorded work is the kept lists' work, and the whole
            // build (coarser resolutions tried first) spent more
            assert_eq!(l.work, work);
            assert!(l.spent > l.work, "{} spent, {} kept", l.spent, l.work);
            check_level(&l, &tris, "level").unwrap();
        }
    }

    /// `build_work` is the kept lists' insertion work, counted again here
    /// triangle by triangle, within twice the budget; an ordinary mesh's
    /// build keeps its first resolution (all it spent is the kept work and
    /// the estimate's sample).
    #[test]
    fn build_work_is_exposed_and_bounded() {
        let mesh = crate::geometry::procedural::icosphere(3, 1.0);
        let n = mesh.len() as u64;
        let g = Grid::<crate::geometry::Watertight>::build(&mesh, &GridOptions::default()).unwrap();
        let l = &g.level;
        let (ids, _) = finite_ids(&g.tris);
        let again: u64 = ids
            .iter()
            .map(|&id| l.candidates(&g.tris[id as usize], u64::MAX, |_, _, _, _| {}))
            .sum();
        assert_eq!(g.build_work(), again);
        assert!(g.build_work() >= n, "every triangle is offered a cell");
        assert!(g.build_work() <= 2 * (WORK_PER_TRI * n + g.cell_count() as u64));
        assert!(g.build_work_spent() >= g.build_work());
        assert!(g.build_work_spent() <= 2 * g.build_work());
        let g2 =
            Grid2::<crate::geometry::Watertight>::build(&mesh, &GridOptions::default()).unwrap();
        assert!(g2.build_work() >= n);
        assert!(g2.build_work() <= 2 * (2 * WORK_PER_TRI * n + g2.cell_count() as u64));
        assert!(g2.build_work_spent() >= g2.build_work());
    }

    #[test]
    fn resolution_follows_the_aspect() {
        let b = Aabb::new(Vec3::ZERO, Vec3::new(4.0, 2.0, 1.0));
        let r = resolution(1000, &b, 1.0, 1 << 20);
        // 1000 cells for a 4:2:1 box: 20 x 10 x 5
        assert_eq!(r, [20, 10, 5]);
        // a flat box: one cell across, the rule in 2D
        let flat = Aabb::new(Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0));
        assert_eq!(resolution(100, &flat, 1.0, 1 << 20), [10, 10, 1]);
        // the cap
        let r = resolution(1_000_000, &b, 4.0, 1000);
        assert!(
            r.iter().map(|&x| x as usize).product::<usize>() <= 1000,
            "{r:?}"
        );
        assert_eq!(resolution(0, &b, 1.0, 100), [1, 1, 1]);
    }

    #[test]
    fn range_is_exact() {
        let mut l = Level::new(Aabb::new(Vec3::ZERO, Vec3::splat(4.0)), [4, 4, 4]);
        l.start = vec![0; 65];
        assert_eq!(l.range(0, 0.5, 0.7), (0, 0));
        assert_eq!(
            l.range(0, 1.0, 1.0),
            (0, 1),
            "a point on a plane touches both cells"
        );
        assert_eq!(l.range(0, -3.0, 9.0), (0, 3));
        assert_eq!(l.range(0, 2.5, 3.0), (2, 3));
    }
}
