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

    #[test]
    fn touching_counts() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let b = Aabb::new(Vec3::new(1.0, -1.0, -1.0), Vec3::new(2.0, 1.0, 1.0));
        let c = clip_bounds(&tri, &b).unwrap();
        assert_eq!(c.min, Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(c.max, Vec3::new(1.0, 0.0, 0.0));
    }
}
