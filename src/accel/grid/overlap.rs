//! Triangle–box overlap by the separating axis theorem (Akenine-Möller,
//! "Fast 3D Triangle-Box Overlap Testing", JGT 6(1), 2001): the triangle and
//! the box are disjoint exactly when one of 13 axes separates them: the
//! three box normals, the triangle's normal, and the nine cross products of
//! a box normal with a triangle edge.
//!
//! In `f64` from `f32` data, with closed comparisons: a triangle that
//! touches the box counts as overlapping it, and a zero-area triangle
//! degenerates to the tests of its segment or point without NaN.

use crate::math::Aabb;
use glam::Vec3;

type V = [f64; 3];

#[inline]
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
fn v64(p: Vec3) -> V {
    [p.x as f64, p.y as f64, p.z as f64]
}

/// Whether `tri` overlaps the closed box `[lo, hi]` (given in `f64`, so
/// that callers can widen or shrink a cell exactly).
pub(crate) fn tri_box_overlap64(tri: &[Vec3; 3], lo: V, hi: V) -> bool {
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let h = [0, 1, 2].map(|k| 0.5 * (hi[k] - lo[k]));
    if h.iter().any(|&x| x < 0.0) {
        return false;
    }
    let v = tri.map(|p| sub(v64(p), c));
    // -- the box normals: the bounding boxes overlap
    for k in 0..3 {
        let mn = v[0][k].min(v[1][k]).min(v[2][k]);
        let mx = v[0][k].max(v[1][k]).max(v[2][k]);
        if mn > h[k] || mx < -h[k] {
            return false;
        }
    }
    // -- the nine edge × box-normal axes
    let e = [sub(v[1], v[0]), sub(v[2], v[1]), sub(v[0], v[2])];
    for ei in e {
        for k in 0..3 {
            let mut unit = [0.0; 3];
            unit[k] = 1.0;
            let a = cross(unit, ei);
            let p = v.map(|q| dot(a, q));
            let r = h[0] * a[0].abs() + h[1] * a[1].abs() + h[2] * a[2].abs();
            let mn = p[0].min(p[1]).min(p[2]);
            let mx = p[0].max(p[1]).max(p[2]);
            if mn > r || mx < -r {
                return false;
            }
        }
    }
    // -- the triangle's plane
    let n = cross(e[0], e[1]);
    let d = dot(n, v[0]);
    let r = h[0] * n[0].abs() + h[1] * n[1].abs() + h[2] * n[2].abs();
    d.abs() <= r
}

/// Whether `tri` overlaps the closed box `b`.
#[cfg(test)]
pub(crate) fn tri_box_overlap(tri: &[Vec3; 3], b: &Aabb) -> bool {
    tri_box_overlap64(tri, v64(b.min), v64(b.max))
}

/// `b` grown (`d > 0`) or shrunk (`d < 0`) by `d` on every side, in `f64`.
pub(crate) fn grown(b: &Aabb, d: f64) -> (V, V) {
    let lo = v64(b.min).map(|x| x - d);
    let hi = v64(b.max).map(|x| x + d);
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separating_axes() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        // inside
        let t = [
            Vec3::splat(0.2),
            Vec3::new(0.8, 0.2, 0.2),
            Vec3::new(0.2, 0.8, 0.5),
        ];
        assert!(tri_box_overlap(&t, &b));
        // bounding boxes overlap, but the diagonal triangle passes the corner
        let t = [
            Vec3::new(1.2, -0.5, 0.5),
            Vec3::new(-0.5, 1.2, 0.5),
            Vec3::new(1.5, 1.5, 0.5),
        ];
        assert!(tri_box_overlap(&t, &b), "crosses the box");
        let t = [
            Vec3::new(2.2, 0.5, 0.5),
            Vec3::new(0.5, 2.2, 0.5),
            Vec3::new(2.5, 2.5, 0.5),
        ];
        assert!(!tri_box_overlap(&t, &b), "an edge axis separates");
        // a big triangle whose plane misses the box
        let t = [
            Vec3::new(3.5, 0.0, 0.0),
            Vec3::new(0.0, 3.5, 0.0),
            Vec3::new(0.0, 0.0, 3.5),
        ];
        assert!(!tri_box_overlap(&t, &b), "the plane separates");
        let t = [
            Vec3::new(2.5, 0.0, 0.0),
            Vec3::new(0.0, 2.5, 0.0),
            Vec3::new(0.0, 0.0, 2.5),
        ];
        assert!(tri_box_overlap(&t, &b), "the plane cuts the corner");
        // touching a face
        let t = [
            Vec3::new(1.0, 0.2, 0.2),
            Vec3::new(2.0, 0.2, 0.2),
            Vec3::new(1.0, 0.8, 0.2),
        ];
        assert!(tri_box_overlap(&t, &b));
        // zero-area triangles: a point and a segment
        let p = Vec3::splat(0.5);
        assert!(tri_box_overlap(&[p, p, p], &b));
        let q = Vec3::splat(3.0);
        assert!(!tri_box_overlap(&[q, q, q], &b));
        let s = [
            Vec3::new(-1.0, 0.5, 0.5),
            Vec3::new(2.0, 0.5, 0.5),
            Vec3::new(2.0, 0.5, 0.5),
        ];
        assert!(tri_box_overlap(&s, &b));
    }
}
