//! The two-level grid: a coarse uniform grid whose dense cells hold finer
//! grids (the lecture's "geschachtelte Gitter"; Jevans and Wyvill,
//! "Adaptive voxel subdivision for ray tracing", GI 1989, with one level of
//! nesting).
//!
//! The coarse level uses [`TOP_FACTOR`] times the density; a coarse cell
//! with more than [`SUB_MIN`] triangles gets a finer grid, at the full
//! density for its count, over the exact bounds of its triangles clipped to
//! the cell (not the whole cell: a small detailed object in one huge cell
//! gets its resolution where it is). The walk over the coarse level enters
//! a cell's fine grid over the ray's interval in both; the mailbox and the
//! closest hit are shared by the two levels.

use super::{
    GRID_MAILBOX, GridOptions, Level, WORK_PER_TRI, check_copy, check_level, covered, finite_ids,
    listed, lower, overlap, resolution, test_list,
};
use crate::accel::clip::copy_triangles;
use crate::accel::clip::{clip_bounds, f32_down, f32_up};
use crate::accel::mailbox::{Mailbox, fmin, widen};
use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::{Aabb, Hit, Ray};
use crate::trace::Intersector;
use glam::Vec3;
use std::marker::PhantomData;

/// Coarse cells with more triangles than this hold a finer grid (measured
/// on the bunny: 4 and 12 alike, 24 slower).
pub const SUB_MIN: usize = 4;

/// The coarse level's density relative to the options' density: a quarter
/// of the uniform grid's cells per axis (measured on the bunny: 1/64 and
/// 1/125 alike, 1/8 about 10 % slower, 1/2 about 25 %).
pub const TOP_FACTOR: f32 = 1.0 / 64.0;

const NO_SUB: u32 = u32::MAX;

/// The least share of insertion work per coarse list entry for which the
/// fine grids are built.
const SUB_WORK_MIN: f64 = 4.0;

/// A two-level grid over a triangle mesh, with triangle test `T`. Owns a
/// copy of the triangles.
#[derive(Clone, Debug)]
pub struct Grid2<T: TriangleTest> {
    pub(crate) top: Level,
    /// Per coarse cell: [`NO_SUB`] (its own list) or the index of its fine grid.
    pub(crate) sub_of: Vec<u32>,
    pub(crate) subs: Vec<Level>,
    /// The corners of triangle `i` (the mesh's, exactly), the non-finite ones
    /// included (no cell lists them).
    pub tris: Vec<[Vec3; 3]>,
    /// Whether the kernels use the stack mailbox.
    pub mailbox: bool,
    _t: PhantomData<T>,
}

/// `b` grown by `d` on each side, rounded outward to `f32`.
fn grow_f32(b: &Aabb, d: f64) -> Aabb {
    let (lo, hi) = overlap::grown(b, d);
    Aabb::new(
        Vec3::new(f32_down(lo[0]), f32_down(lo[1]), f32_down(lo[2])),
        Vec3::new(f32_up(hi[0]), f32_up(hi[1]), f32_up(hi[2])),
    )
}

impl<T: TriangleTest> Grid2<T> {
    /// Build over `mesh`. Triangles with a non-finite corner are left out.
    /// `opts.max_cells` bounds the cells of both levels together.
    pub fn build(mesh: &TriangleMesh, opts: &GridOptions) -> crate::Result<Self> {
        Self::build_levels(mesh, opts, TOP_FACTOR, SUB_MIN)
    }

    /// [`build`](Self::build) with the coarse level at `top_factor` times
    /// the density and fine grids in the cells with more than `sub_min`
    /// triangles.
    pub fn build_levels(
        mesh: &TriangleMesh,
        opts: &GridOptions,
        top_factor: f32,
        sub_min: usize,
    ) -> crate::Result<Self> {
        opts.check()?;
        if !(top_factor.is_finite() && top_factor > 0.0) {
            return Err(crate::Error::invalid(format!(
                "coarse density factor {top_factor} must be finite and positive"
            )));
        }
        let tris = copy_triangles(mesh, u32::MAX as usize - 1)?;
        let (ids, bounds) = finite_ids(&tris);
        let res = resolution(
            ids.len(),
            &bounds,
            opts.density * top_factor,
            opts.max_cells,
        );
        let mut top = Level::build(bounds, res, &tris, &ids, WORK_PER_TRI * ids.len() as u64)?;
        let cells = top.cells();
        // The fine grids together get the coarse level's budget of work,
        // each in proportion to its list: at most `WORK_PER_TRI` per
        // triangle and one per cell in all, however many coarse cells each
        // triangle lies in. Ordinary meshes lie in about 1.3 coarse cells per
        // triangle, and their fine grids cost less than their share; where
        // the share is below `SUB_WORK_MIN` per entry (slivers across many
        // coarse cells), fine grids would be a few cells each, and the
        // coarse level is left as it is.
        let per_ref = WORK_PER_TRI as f64 * ids.len() as f64 / top.refs.len().max(1) as f64;
        let sub_min = if per_ref < SUB_WORK_MIN {
            usize::MAX
        } else {
            sub_min
        };
        let mut budget = opts.max_cells.saturating_sub(cells);
        let mut sub_of = vec![NO_SUB; cells];
        let mut subs = Vec::new();
        for (c, sub) in sub_of.iter_mut().enumerate() {
            let list = top.list(c);
            if list.len() <= sub_min || budget < 2 {
                continue;
            }
            // -- the exact bounds of the cell's triangles inside the cell
            let cell = grow_f32(&top.cell_box(top.coords(c)), top.slack);
            let tight = list
                .iter()
                .filter_map(|&id| clip_bounds(&tris[id as usize], &cell))
                .fold(Aabb::EMPTY, Aabb::union);
            if tight.is_empty() {
                continue;
            }
            let res = resolution(list.len(), &tight, opts.density, budget);
            if res.iter().map(|&r| r as usize).product::<usize>() < 2 {
                continue;
            }
            let list = list.to_vec();
            let share = (per_ref * list.len() as f64) as u64;
            let fine = Level::build(tight, res, &tris, &list, share)?;
            let n = fine.cells();
            if n < 2 {
                continue;
            }
            budget -= n;
            *sub = subs.len() as u32;
            subs.push(fine);
        }
        // -- the coarse lists of cells with a fine grid are not needed
        if !subs.is_empty() {
            let mut start = Vec::with_capacity(cells + 1);
            let mut refs = Vec::new();
            for (c, &s) in sub_of.iter().enumerate() {
                start.push(refs.len() as u32);
                if s == NO_SUB {
                    refs.extend_from_slice(top.list(c));
                }
            }
            start.push(refs.len() as u32);
            top.start = start;
            top.refs = refs;
        }
        Ok(Grid2 {
            top,
            sub_of,
            subs,
            tris,
            mailbox: true,
            _t: PhantomData,
        })
    }

    /// Cells of the coarse level per axis.
    pub fn resolution(&self) -> [u32; 3] {
        self.top.res
    }

    /// Cells of both levels.
    pub fn cell_count(&self) -> usize {
        self.top.cells() + self.subs.iter().map(Level::cells).sum::<usize>()
    }

    /// The number of fine grids.
    pub fn sub_count(&self) -> usize {
        self.subs.len()
    }

    /// Entries in the cells' lists, both levels.
    pub fn ref_count(&self) -> usize {
        self.top.refs.len() + self.subs.iter().map(|s| s.refs.len()).sum::<usize>()
    }

    /// Bytes of both levels' cell offsets, headers and fine-grid slots.
    pub fn node_bytes(&self) -> usize {
        self.top.bytes() + self.sub_of.len() * 4 + self.subs.iter().map(Level::bytes).sum::<usize>()
            - self.ref_count() * 4
    }

    /// Bytes of the cells' lists and the copied triangles.
    pub fn leaf_bytes(&self) -> usize {
        self.ref_count() * 4 + self.tris.len() * std::mem::size_of::<[Vec3; 3]>()
    }

    /// Bytes of both levels and the copied triangles.
    pub fn bytes(&self) -> usize {
        self.node_bytes() + self.leaf_bytes()
    }

    /// The insertion work of the kept lists of both levels, as
    /// [`Grid::build_work`](super::Grid::build_work): the coarse level
    /// within twice [`WORK_PER_TRI`] per finite triangle and one per cell,
    /// the fine grids together within twice that budget again and one per
    /// fine cell.
    pub fn build_work(&self) -> u64 {
        self.top.work + self.subs.iter().map(|s| s.work).sum::<u64>()
    }

    /// The insertion work of the whole build, both levels, as
    /// [`Grid::build_work_spent`](super::Grid::build_work_spent).
    pub fn build_work_spent(&self) -> u64 {
        self.top.spent + self.subs.iter().map(|s| s.spent).sum::<u64>()
    }

    /// Check both levels against `mesh`: as [`Grid::validate`](super::Grid::validate)
    /// for each, every fine grid inside its coarse cell and holding the
    /// whole part of every triangle inside the cell, and each fine grid
    /// used by one cell.
    pub fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        check_copy(&self.tris, mesh)?;
        let (ids, bounds) = finite_ids(&self.tris);
        if bounds != self.top.bounds {
            return Err(format!(
                "grid2 box {:?}, the triangles' {bounds:?}",
                self.top.bounds
            ));
        }
        check_level(&self.top, &self.tris, "grid2 coarse")?;
        if self.sub_of.len() != self.top.cells() {
            return Err("grid2: one fine-grid slot per coarse cell expected".into());
        }
        let mut used = vec![false; self.subs.len()];
        for (c, &s) in self.sub_of.iter().enumerate() {
            if s == NO_SUB {
                continue;
            }
            let sub = self
                .subs
                .get(s as usize)
                .ok_or(format!("grid2: cell {c} has fine grid {s}"))?;
            if std::mem::replace(&mut used[s as usize], true) {
                return Err(format!("grid2: fine grid {s} used twice"));
            }
            if !self.top.list(c).is_empty() {
                return Err(format!("grid2: cell {c} has a fine grid and a list"));
            }
            let cell = grow_f32(&self.top.cell_box(self.top.coords(c)), 2.0 * self.top.slack);
            if !cell.contains(&sub.bounds) {
                return Err(format!(
                    "grid2: fine grid {s} {:?} leaves its cell {cell:?}",
                    sub.bounds
                ));
            }
            check_level(sub, &self.tris, "grid2 fine")?;
        }
        if let Some(s) = used.iter().position(|&u| !u) {
            return Err(format!("grid2: fine grid {s} is used by no cell"));
        }
        for &id in &ids {
            let t = &self.tris[id as usize];
            covered(&self.top, t, |c| {
                let s = self.sub_of[c];
                if s == NO_SUB {
                    return listed(&self.top, c, id, "grid2 coarse");
                }
                let sub = &self.subs[s as usize];
                let cell = grow_f32(&self.top.cell_box(self.top.coords(c)), -self.top.slack);
                if let Some(part) = clip_bounds(t, &cell)
                    && !grow_f32(&sub.bounds, sub.slack).contains(&part)
                {
                    return Err(format!(
                        "grid2: triangle {id} in cell {c} reaches {part:?}, outside its fine grid {:?}",
                        sub.bounds
                    ));
                }
                covered(sub, t, |c2| listed(sub, c2, id, "grid2 fine"))
            })?;
        }
        Ok(())
    }

    #[inline(always)]
    fn trace_mb<const ANY_HIT: bool, const MB: usize>(&self, r: &T::Ray1, t0: f32) -> Hit {
        let mut best = Hit::MISS;
        let mut tmax = r.tmax;
        let mut mb = Mailbox::<MB>::new();
        self.top.walk(r, t0, |cell, t_enter, t_exit| {
            let s = self.sub_of[cell];
            if s == NO_SUB {
                if test_list::<T, ANY_HIT, MB>(
                    &self.tris,
                    self.top.list(cell),
                    r,
                    &mut best,
                    &mut tmax,
                    &mut mb,
                ) {
                    return true;
                }
            } else {
                // -- the fine grid, over the ray's interval in it and in the cell
                let sub = &self.subs[s as usize];
                let clip = sub.bounds.intersect(
                    r.org,
                    r.inv_dir,
                    widen(t_enter).0,
                    fmin(tmax, widen(t_exit).1),
                );
                if let Some((a, _)) = clip {
                    let stop = sub.walk(r, a, |c, _, t_out| {
                        if test_list::<T, ANY_HIT, MB>(
                            &self.tris,
                            sub.list(c),
                            r,
                            &mut best,
                            &mut tmax,
                            &mut mb,
                        ) {
                            return true;
                        }
                        tmax < lower(fmin(t_out, t_exit))
                    });
                    if stop {
                        return true;
                    }
                }
            }
            tmax < lower(t_exit)
        });
        best
    }
}

impl<T: TriangleTest> Intersector for Grid2<T> {
    type Test = T;

    #[inline]
    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        if !ray.is_valid() {
            return Hit::MISS;
        }
        let r = T::setup(ray);
        let Some((t0, _)) = self.top.bounds.intersect(r.org, r.inv_dir, r.tmin, r.tmax) else {
            return Hit::MISS;
        };
        if self.mailbox {
            self.trace_mb::<ANY_HIT, GRID_MAILBOX>(&r, t0)
        } else {
            self.trace_mb::<ANY_HIT, 0>(&r, t0)
        }
    }
}
