//! Axis-aligned bounding boxes and the slab test.

use glam::Vec3;

/// An axis-aligned box. The empty box has `min = +inf`, `max = -inf`, so that
/// growing it by any point gives that point, and no ray ever hits it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// The low corner: the smallest x, y, z inside the box.
    pub min: Vec3,
    /// The high corner: the largest x, y, z inside the box (both corners belong
    /// to it).
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Aabb::EMPTY
    }
}

/// `1 + 2 gamma(3)`: Ize's (2013) factor that makes the far slab distance
/// conservative against the rounding of the slab computation.
pub const IZE_FAR: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

impl Aabb {
    /// The empty box: `min = +inf`, `max = -inf`, the identity of
    /// [`Aabb::grow`] and [`Aabb::union`].
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The box `[min, max]`, taken as given (not reordered or checked).
    pub fn new(min: Vec3, max: Vec3) -> Self {
        Aabb { min, max }
    }

    /// The smallest box holding all of `pts`; [`Aabb::EMPTY`] for none.
    pub fn from_points(pts: &[Vec3]) -> Self {
        pts.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p))
    }

    /// The smallest box holding this box and `p`.
    #[inline]
    pub fn grow(self, p: Vec3) -> Self {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// The smallest box holding both boxes.
    #[inline]
    pub fn union(self, o: Aabb) -> Self {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// Whether the box holds no point: `min > max` on some axis, or a NaN
    /// corner.
    #[inline]
    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }

    /// `max - min` per axis (negative infinite for the empty box).
    #[inline]
    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }

    /// The centre, `(min + max) / 2` (NaN for the empty box).
    #[inline]
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Surface area; 0 for the empty box.
    #[inline]
    pub fn area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent();
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }

    /// The half area, the quantity the SAH compares.
    #[inline]
    pub fn half_area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent();
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    /// The axis (0, 1, 2 for x, y, z) of the largest extent; ties go to the
    /// lower axis.
    #[inline]
    pub fn largest_axis(&self) -> usize {
        let e = self.extent();
        if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        }
    }

    /// Whether `o` lies inside this box, boundary included; the empty box lies
    /// inside every box.
    pub fn contains(&self, o: &Aabb) -> bool {
        o.is_empty() || (self.min.cmple(o.min).all() && self.max.cmpge(o.max).all())
    }

    /// Whether `p` lies inside the box, boundary included.
    pub fn contains_point(&self, p: Vec3) -> bool {
        self.min.cmple(p).all() && self.max.cmpge(p).all()
    }

    /// The slab test: the interval `[t0, t1]` of `org + t dir` inside the box,
    /// clipped to `[tmin, tmax]`, or `None`. `inv_dir` may hold `±inf`; a ray
    /// parallel to a slab whose origin lies on its plane counts as inside it.
    /// The far distance is widened by Ize's factor.
    #[inline]
    pub fn intersect(&self, org: Vec3, inv_dir: Vec3, tmin: f32, tmax: f32) -> Option<(f32, f32)> {
        // The near slab is chosen by the sign of the inverse direction, so that
        // `0 * inf = NaN` (origin on a slab plane of a parallel ray) appears only
        // where `f32::max`/`f32::min` drop it in favour of the other operand.
        let mut tn = tmin;
        let mut tf = tmax;
        for a in 0..3 {
            let (lo, hi) = if inv_dir[a].is_sign_negative() {
                (self.max[a], self.min[a])
            } else {
                (self.min[a], self.max[a])
            };
            tn = tn.max((lo - org[a]) * inv_dir[a]);
            tf = tf.min((hi - org[a]) * inv_dir[a] * IZE_FAR);
        }
        (tn <= tf).then_some((tn, tf))
    }
}
