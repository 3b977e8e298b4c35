//! What the spatial-subdivision builders (the kd-tree and the grids) share:
//! the mesh's triangles copied with their indices checked, and triangle–box
//! clipping for "perfect splits" (Havran 2000, §4.5; Wald and
//! Havran 2006, §4.3): the exact bounds of the part of a triangle inside a
//! box, so that split candidates are where the clipped triangle really
//! starts and ends, not where its bounding box does.
//!
//! Sutherland–Hodgman against the six planes, in `f64` from the `f32`
//! corners (the clipped vertices are within a few `f64` ulps of the exact
//! ones), then rounded outward to `f32` and clamped to the box: the result
//! contains the exact clipped region, so a triangle is never classified off
//! a side it touches.

use crate::geometry::TriangleMesh;
use crate::math::Aabb;
use glam::Vec3;

/// A triangle clipped by 6 planes has at most 9 corners.
const MAX_POLY: usize = 10;

/// The largest `f32` not above `x`.
#[inline]
pub(crate) fn f32_down(x: f64) -> f32 {
    let f = x as f32;
    if f as f64 > x { f.next_down() } else { f }
}

/// The smallest `f32` not below `x`.
#[inline]
pub(crate) fn f32_up(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x { f.next_up() } else { f }
}

/// The bounds of `tri ∩ b`, or `None` when the triangle misses the (closed)
/// box. The result lies inside `b` and contains the exact intersection.
pub(crate) fn clip_bounds(tri: &[Vec3; 3], b: &Aabb) -> Option<Aabb> {
    let mut poly = [[0f64; 3]; MAX_POLY];
    let mut tmp = [[0f64; 3]; MAX_POLY];
    for (p, v) in poly.iter_mut().zip(tri) {
        *p = [v.x as f64, v.y as f64, v.z as f64];
    }
    let mut n = 3;
    let lo = Vec3::min(tri[0].min(tri[1]), tri[2]);
    let hi = Vec3::max(tri[0].max(tri[1]), tri[2]);
    for axis in 0..3 {
        for upper in [false, true] {
            // The clipped polygon lies in the triangle's bounds: a plane that
            // leaves them all inside clips nothing.
            if (upper && hi[axis] <= b.max[axis]) || (!upper && lo[axis] >= b.min[axis]) {
                continue;
            }
            let plane = if upper { b.max[axis] } else { b.min[axis] } as f64;
            let inside = |p: &[f64; 3]| {
                if upper {
                    p[axis] <= plane
                } else {
                    p[axis] >= plane
                }
            };
            let mut m = 0;
            for i in 0..n {
                let cur = poly[i];
                let next = poly[(i + 1) % n];
                let (ci, ni) = (inside(&cur), inside(&next));
                if ci {
                    tmp[m] = cur;
                    m += 1;
                }
                if ci != ni {
                    // The edge crosses the plane (strictly on both sides of it
                    // at its ends), so the denominator is not zero.
                    let t = (plane - cur[axis]) / (next[axis] - cur[axis]);
                    let mut q = [0f64; 3];
                    for k in 0..3 {
                        q[k] = cur[k] + t * (next[k] - cur[k]);
                    }
                    q[axis] = plane;
                    tmp[m] = q;
                    m += 1;
                }
            }
            if m == 0 {
                return None;
            }
            n = m;
            poly[..n].copy_from_slice(&tmp[..n]);
        }
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &poly[..n] {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let lo = Vec3::new(f32_down(lo[0]), f32_down(lo[1]), f32_down(lo[2]));
    let hi = Vec3::new(f32_up(hi[0]), f32_up(hi[1]), f32_up(hi[2]));
    Some(Aabb::new(lo.max(b.min), hi.min(b.max)))
}

/// The boxes of the two parts of `tri ∩ cur` on either side of the plane
/// `x[axis] = pos` (a spatial split of a reference, Stich et al. 2009;
/// Embree's `splitPrimitive`): each part's box is that of the triangle's
/// corners on its side and the points where the edges cross the plane,
/// cut to `cur` and to its side of the plane; [`Aabb::EMPTY`] for a part
/// that is empty. `cur` must contain the part of the triangle the
/// reference stands for (the box it had before): then each result contains
/// that part's side exactly.
///
/// The crossing points are computed in `f32` and widened by a bound on that
/// arithmetic's error, `6 eps (|p| + |q|)` per coordinate for corners `p`
/// and `q` (the rounded differences, quotient, product and sum give at most
/// `3.5 eps (|p| + |q|)`, and rounding the widened ends at most
/// `eps (|p| + |q|)` more), so the boxes are conservative even where a
/// crossing coordinate is near 0 between corners far from it. (A first
/// version in `f64`, rounded outward, took 60 % of the spatial builder's
/// time on the bunny.)
#[inline]
pub(crate) fn split_bounds(tri: &[Vec3; 3], cur: &Aabb, axis: usize, pos: f32) -> (Aabb, Aabb) {
    let (mut l, mut r) = (Aabb::EMPTY, Aabb::EMPTY);
    for i in 0..3 {
        let (p, q) = (tri[i], tri[(i + 1) % 3]);
        if p[axis] <= pos {
            l = l.grow(p);
        }
        if p[axis] >= pos {
            r = r.grow(p);
        }
        if (p[axis] < pos && q[axis] > pos) || (p[axis] > pos && q[axis] < pos) {
            let t = (pos - p[axis]) / (q[axis] - p[axis]);
            let x = p + t * (q - p);
            let err = (6.0 * f32::EPSILON) * (p.abs() + q.abs());
            let (mut lo, mut hi) = (x - err, x + err);
            lo[axis] = pos;
            hi[axis] = pos;
            let x = Aabb::new(lo, hi);
            l = l.union(x);
            r = r.union(x);
        }
    }
    let cut = |b: Aabb, lo_cap: f32, hi_cap: f32| {
        let mut min = b.min.max(cur.min);
        let mut max = b.max.min(cur.max);
        min[axis] = min[axis].max(lo_cap);
        max[axis] = max[axis].min(hi_cap);
        if min.cmpgt(max).any() {
            Aabb::EMPTY
        } else {
            Aabb::new(min, max)
        }
    };
    (cut(l, f32::NEG_INFINITY, pos), cut(r, pos, f32::INFINITY))
}

/// The boxes of the parts of `tri ∩ cur` in consecutive slabs along `axis`:
/// slab `j` of `out` lies between `planes[j]` and `planes[j + 1]` (the
/// first and last open towards `cur`'s ends), and gets the union of its box
/// (empty ones leave theirs alone). The same boxes as cutting the triangle
/// plane by plane with [`split_bounds`] (the corners in the slab and the
/// edges' crossings of its two planes, widened by the same error bound, cut
/// to `cur` and the slab), computed once per plane instead of twice: the
/// spatial builder's binning.
pub(crate) fn chop_bounds(
    tri: &[Vec3; 3],
    cur: &Aabb,
    axis: usize,
    planes: &[f32],
    out: &mut [Aabb],
) {
    use glam::{BVec3A, Vec3A};
    let m = out.len();
    debug_assert_eq!(planes.len(), m + 1);
    let v = tri.map(Vec3A::from);
    // each corner's coordinate on the axis, and each edge's corners and
    // widening (the axis handled by a mask, not by indexing: indexed
    // stores and reloads of the running boxes stalled on store forwarding)
    let c = tri.map(|p| p[axis]);
    let on = BVec3A::new(axis == 0, axis == 1, axis == 2);
    let err = [0, 1, 2].map(|i| (6.0 * f32::EPSILON) * (v[i].abs() + v[(i + 1) % 3].abs()));
    let (cmin, cmax) = (Vec3A::from(cur.min), Vec3A::from(cur.max));
    let (mut blo, mut bhi) = (Vec3A::INFINITY, Vec3A::NEG_INFINITY);
    for j in 0..m {
        let lo = if j == 0 { f32::NEG_INFINITY } else { planes[j] };
        let hi = if j + 1 == m {
            f32::INFINITY
        } else {
            planes[j + 1]
        };
        // the crossings of the plane above (the next slab's plane below)
        let (mut alo, mut ahi) = (Vec3A::INFINITY, Vec3A::NEG_INFINITY);
        if j + 1 < m {
            for i in 0..3 {
                let k = (i + 1) % 3;
                let (p, q) = (c[i], c[k]);
                if (p < hi && q > hi) || (p > hi && q < hi) {
                    let t = (hi - p) / (q - p);
                    let x = v[i] + t * (v[k] - v[i]);
                    let h = Vec3A::splat(hi);
                    alo = alo.min(Vec3A::select(on, h, x - err[i]));
                    ahi = ahi.max(Vec3A::select(on, h, x + err[i]));
                }
            }
        }
        let (mut lo3, mut hi3) = (blo.min(alo), bhi.max(ahi));
        for i in 0..3 {
            if lo <= c[i] && c[i] <= hi {
                lo3 = lo3.min(v[i]);
                hi3 = hi3.max(v[i]);
            }
        }
        let lo3 = Vec3A::select(on, lo3.max(Vec3A::splat(lo)), lo3).max(cmin);
        let hi3 = Vec3A::select(on, hi3.min(Vec3A::splat(hi)), hi3).min(cmax);
        if lo3.cmple(hi3).all() {
            out[j] = out[j].union(Aabb::new(lo3.into(), hi3.into()));
        }
        (blo, bhi) = (alo, ahi);
    }
}

/// The mesh's triangles, with every index checked.
pub(crate) fn copy_triangles(mesh: &TriangleMesh, max: usize) -> crate::Result<Vec<[Vec3; 3]>> {
    if mesh.len() > max {
        return Err(crate::Error::invalid(format!(
            "{} triangles are more than {max}",
            mesh.len()
        )));
    }
    let np = mesh.positions.len();
    mesh.indices
        .iter()
        .enumerate()
        .map(|(i, t)| {
            if t.iter().any(|&k| k as usize >= np) {
                return Err(crate::Error::invalid(format!(
                    "triangle {i} has a corner index out of range ({t:?}, {np} positions)"
                )));
            }
            Ok(t.map(|k| mesh.positions[k as usize]))
        })
        .collect()
}

/// Whether a triangle can be stored (all corners finite).
#[inline]
pub(crate) fn finite(t: &[Vec3; 3]) -> bool {
    t.iter().all(|p| p.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_is_exact_on_a_diagonal_triangle() {
        let tri = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
        ];
        let b = Aabb::new(Vec3::new(1.0, 0.5, -1.0), Vec3::new(3.0, 3.0, 1.0));
        let c = clip_bounds(&tri, &b).unwrap();
        assert_eq!(c.min, Vec3::new(1.0, 0.5, 0.0));
        assert_eq!(c.max, Vec3::new(1.5, 1.0, 0.0));
        // the bounding boxes overlap, the triangle misses the box
        let far = Aabb::new(Vec3::new(1.5, 1.5, -1.0), Vec3::new(3.0, 3.0, 1.0));
        assert!(clip_bounds(&tri, &far).is_none());
    }

    /// Points of the triangle (in `f64`, from barycentric coordinates) inside
    /// `cur` lie in the box of their side, on triangles whose crossings are
    /// near 0 between far corners too.
    #[test]
    fn split_boxes_hold_their_sides() {
        let mut rng = crate::math::rng::SplitMix64::new(7);
        let mut f = || rng.next_f32() * 2.0 - 1.0;
        for case in 0..2000 {
            let s = if case % 3 == 0 { 1e6 } else { 1.0 };
            let tri = [0, 1, 2].map(|_| Vec3::new(f() * s, f(), f() * s));
            let whole = Aabb::from_points(&tri);
            // a box cut from the triangle's by an earlier split
            let cur = if case % 2 == 0 {
                whole
            } else {
                let (l, _) = split_bounds(&tri, &whole, 1, f() * 0.5);
                if l.is_empty() { whole } else { l }
            };
            let axis = case % 3;
            let pos = whole.min[axis] + (whole.max[axis] - whole.min[axis]) * (0.5 + 0.4 * f());
            let (l, r) = split_bounds(&tri, &cur, axis, pos);
            assert!(l.is_empty() || (l.max[axis] <= pos && cur.contains(&l)));
            assert!(r.is_empty() || (r.min[axis] >= pos && cur.contains(&r)));
            let inside = |b: &Aabb, p: [f64; 3]| {
                (0..3).all(|k| b.min[k] as f64 <= p[k] && p[k] <= b.max[k] as f64)
            };
            for i in 0..=12 {
                for j in 0..=12 - i {
                    let (u, v) = (i as f64 / 12.0, j as f64 / 12.0);
                    let p: [f64; 3] = std::array::from_fn(|k| {
                        tri[0][k] as f64 * (1.0 - u - v)
                            + tri[1][k] as f64 * u
                            + tri[2][k] as f64 * v
                    });
                    if !inside(&cur, p) {
                        continue;
                    }
                    if p[axis] <= pos as f64 {
                        assert!(
                            inside(&l, p),
                            "case {case}: {p:?} not in the left box {l:?}"
                        );
                    }
                    if p[axis] >= pos as f64 {
                        assert!(
                            inside(&r, p),
                            "case {case}: {p:?} not in the right box {r:?}"
                        );
                    }
                }
            }
        }
    }

    /// Chopping into slabs gives the boxes of cutting plane by plane.
    #[test]
    fn chopping_is_splitting_plane_by_plane() {
        let mut rng = crate::math::rng::SplitMix64::new(9);
        let mut f = || rng.next_f32() * 2.0 - 1.0;
        for case in 0..500 {
            let tri = [0, 1, 2].map(|_| Vec3::new(f(), f(), f()));
            let cur = Aabb::from_points(&tri);
            let axis = case % 3;
            let m = 1 + case % 7;
            let (lo, hi) = (cur.min[axis], cur.max[axis]);
            let planes: Vec<f32> = (0..=m)
                .map(|i| lo + (hi - lo) * i as f32 / m as f32)
                .collect();
            let mut chopped = vec![Aabb::EMPTY; m];
            chop_bounds(&tri, &cur, axis, &planes, &mut chopped);
            let mut rest = cur;
            for j in 0..m {
                let want = if j + 1 == m {
                    rest
                } else {
                    let (l, r) = split_bounds(&tri, &rest, axis, planes[j + 1]);
                    rest = r;
                    l
                };
                if want.is_empty() {
                    assert!(chopped[j].is_empty(), "case {case} slab {j}");
                    continue;
                }
                assert!(
                    want.contains(&chopped[j]),
                    "case {case} slab {j}: {:?} not in {want:?}",
                    chopped[j]
                );
                // as tight, to within the widening of a crossing
                let d = (want.min - chopped[j].min)
                    .abs()
                    .max((want.max - chopped[j].max).abs());
                assert!(
                    d.max_element() < 1e-5,
                    "case {case} slab {j}: {:?} against {want:?}",
                    chopped[j]
                );
                if rest.is_empty() {
                    break;
                }
            }
        }
    }

    #[test]
    fn a_split_of_a_diagonal_triangle_is_exact() {
        let tri = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
        ];
        let (l, r) = split_bounds(&tri, &Aabb::from_points(&tri), 0, 1.0);
        assert_eq!(l.min, Vec3::ZERO);
        assert_eq!((l.max.x, l.max.z), (1.0, 0.0));
        assert!(l.max.y >= 2.0 && l.max.y <= 2.0 + 1e-5);
        assert_eq!(r.min.x, 1.0);
        assert!(r.max.x >= 2.0 && r.max.y >= 1.0 && r.max.y <= 1.0 + 1e-5);
        // a plane past the triangle leaves one side empty
        let (l, r) = split_bounds(&tri, &Aabb::from_points(&tri), 0, 3.0);
        assert!(r.is_empty());
        assert_eq!(l, Aabb::from_points(&tri));
    }

    #[test]
    fn touching_counts() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let b = Aabb::new(Vec3::new(1.0, -1.0, -1.0), Vec3::new(2.0, 1.0, 1.0));
        let c = clip_bounds(&tri, &b).unwrap();
        assert_eq!(c.min, Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(c.max, Vec3::new(1.0, 0.0, 0.0));
    }
}
