//! The ray, the hit record and the per-ray traversal setup.

use glam::Vec3;

/// A ray: the points `org + t * dir` for `tmin <= t <= tmax` (both inclusive, as
/// the benchmark protocol defines them). `dir` need not be unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Ray {
    /// The origin.
    pub org: Vec3,
    /// The direction; `t` is measured in units of its length.
    pub dir: Vec3,
    /// The start of the interval.
    pub tmin: f32,
    /// The end of the interval (`+inf` for an unbounded ray).
    pub tmax: f32,
}

impl Ray {
    /// The ray `org + t dir`, `tmin <= t <= tmax`, taken as given (see
    /// [`Ray::is_valid`]).
    pub fn new(org: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Self {
        Ray {
            org,
            dir,
            tmin,
            tmax,
        }
    }

    /// A ray that can hit something: finite origin, finite non-zero direction,
    /// and an interval that is not empty or NaN. Every kernel answers "miss" for
    /// any other ray without touching the tree.
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.org.is_finite()
            && self.dir.is_finite()
            && self.dir != Vec3::ZERO
            && !self.tmin.is_nan()
            && !self.tmax.is_nan()
            && self.tmin <= self.tmax
    }

    /// The point `org + t dir`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.org + self.dir * t
    }
}

/// The answer of a closest-hit query, as the protocol defines it: `t` of the
/// closest hit (`+inf` on a miss), the triangle (primitive) number
/// (`u32::MAX` on a miss) and the barycentrics `u`, `v` of the hit point
/// `(1-u-v) p0 + u p1 + v p2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// The ray parameter of the hit; `+inf` on a miss.
    pub t: f32,
    /// The triangle (primitive) number; `u32::MAX` on a miss.
    pub prim: u32,
    /// Barycentric weight of `p1` (0 on a miss).
    pub u: f32,
    /// Barycentric weight of `p2` (0 on a miss).
    pub v: f32,
}

impl Hit {
    /// No hit: `t = +inf`, `prim = u32::MAX`, `u = v = 0`.
    pub const MISS: Hit = Hit {
        t: f32::INFINITY,
        prim: u32::MAX,
        u: 0.0,
        v: 0.0,
    };
    /// Whether this records a hit (`prim != u32::MAX`).
    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != u32::MAX
    }

    /// Whether a hit at `(t, prim)` beats this one: smaller `t`, and on a tie
    /// the lower triangle number. Every kernel keeps the closest hit by this
    /// order, so the answer does not depend on the order in which a kernel
    /// meets the triangles (single rays, packets and streams agree exactly).
    #[inline(always)]
    pub fn closer(&self, t: f32, prim: u32) -> bool {
        t < self.t || (t == self.t && prim < self.prim)
    }
}

impl Default for Hit {
    fn default() -> Self {
        Hit::MISS
    }
}

/// Per-ray setup, computed once before a traversal: the inverse direction
/// (IEEE `±inf` for `±0` components), the octant (which slab of each box is
/// the near one): the node setup only; each triangle test adds its own
/// ([`crate::geometry::TriangleTest::Ray1`]).
#[derive(Clone, Copy, Debug)]
pub struct TravRay {
    /// The ray's origin.
    pub org: Vec3,
    /// The ray's direction.
    pub dir: Vec3,
    /// `1 / dir` per component, `±inf` for a `±0` component.
    pub inv_dir: Vec3,
    /// `org * inv_dir`, so that a slab distance is one fused multiply-sub.
    pub org_inv: Vec3,
    /// 1 where the inverse direction is negative (sign bit set), per axis.
    pub octant: [usize; 3],
    /// The ray's `tmin`.
    pub tmin: f32,
    /// The ray's `tmax`.
    pub tmax: f32,
}

impl TravRay {
    /// The setup of `ray`. Does not check [`Ray::is_valid`]; for an invalid ray
    /// the fields may be infinite or NaN.
    #[inline]
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        // 1/±0 = ±inf: the slab test below handles it without NaN except where
        // the origin lies on the slab plane, which `max`/`min` ordering absorbs.
        let inv_dir = Vec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let octant = [
            inv_dir.x.is_sign_negative() as usize,
            inv_dir.y.is_sign_negative() as usize,
            inv_dir.z.is_sign_negative() as usize,
        ];
        TravRay {
            org: ray.org,
            dir: d,
            inv_dir,
            org_inv: ray.org * inv_dir,
            octant,
            tmin: ray.tmin,
            tmax: ray.tmax,
        }
    }
}
