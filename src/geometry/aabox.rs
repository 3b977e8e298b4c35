//! Ray–box intersection by slabs, scalar and 8 rays at a time.
//!
//! The box is the intersection of three slabs `min_a <= x_a <= max_a`
//! (lecture notes, "Schnittberechnung Achsenparalleler Quader"; Kay and Kajiya
//! 1986). The ray `o + t v` is inside slab `a` for `t` between
//! `(min_a - o_a) / v_a` and `(max_a - o_a) / v_a`; the box interval is
//! `[max_a near_a, min_a far_a]`, empty when `max near > min far`.
//!
//! Zero direction components: with `inv_a = 1 / v_a` (IEEE `±inf` for `±0`),
//! the near plane of slab `a` is chosen by the *sign bit* of `inv_a` (`max_a`
//! when negative, including `-0 → -inf`), as in Williams et al., "An Efficient
//! and Robust Ray–Box Intersection Algorithm" (JGT 2005). A ray parallel to
//! the slab then gets `near = -inf, far = +inf` inside it, `+inf`/`-inf`
//! (empty) outside it, and when its origin lies on a slab plane `0 · inf =
//! NaN` appears only as a `near` when the other plane is on the far side
//! (the ray runs in the face: inside) or as a `far` when it is on the near
//! side — and the running `max`/`min` updates (`if x > t0`) drop NaN, so the
//! boundary counts as inside and no NaN escapes.
//!
//! The answer is the entry distance and the outward normal of the entry face
//! when the entry lies in `[tmin, tmax]` (both inclusive); otherwise the exit
//! distance and the outward normal of the exit face when that lies in the
//! interval (a ray starting inside the box, or with `tmin` past the entry).
//! On ties the lower axis wins. This test is exact, for primitives; the BVH's
//! conservative traversal test ([`crate::math::Aabb::intersect`]) widens the
//! far distance (Ize 2013) instead. An invalid ray ([`Ray::is_valid`]: a
//! NaN or infinite component, a zero direction, an empty or NaN interval)
//! misses: a NaN origin component would be dropped like the NaN of a ray in
//! a face plane (and count as inside that slab), and an infinite direction
//! component gives `inv = 0`, a hit at `t = 0` from inside. The scalar and
//! 8-wide forms perform the same IEEE operations in the same order and
//! agree bit for bit.

use super::leaf::{BlockHits, LeafTest, NO_PRIM, ShapeLeaf};
use super::surface::{SurfaceHit, valid8};
use crate::math::packet::Packet8;
use crate::math::{Aabb, Hit, Ray, TravRay};
use glam::Vec3;
use wide::{f32x4, f32x8};

/// The axis-aligned box `[min, max]` as a solid primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AaBox {
    /// The low corner: the box is `min <= x <= max` on each axis.
    pub min: Vec3,
    /// The high corner.
    pub max: Vec3,
}

impl From<Aabb> for AaBox {
    fn from(b: Aabb) -> Self {
        AaBox {
            min: b.min,
            max: b.max,
        }
    }
}

impl AaBox {
    /// The box `[min, max]`, taken as given.
    pub fn new(min: Vec3, max: Vec3) -> Self {
        AaBox { min, max }
    }

    /// The box as an [`Aabb`] (it is its own bounding box).
    pub fn bounds(&self) -> Aabb {
        Aabb::new(self.min, self.max)
    }

    /// The slab interval `(t0, entry axis, t1, exit axis)`, unclipped;
    /// `t0 > t1` (or NaN-free `-inf`/`+inf` ends) when the line misses.
    #[inline]
    fn slabs(&self, org: Vec3, dir: Vec3) -> (f32, usize, f32, usize, Vec3) {
        let inv = Vec3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let (mut t0, mut a0) = (f32::NEG_INFINITY, 0);
        let (mut t1, mut a1) = (f32::INFINITY, 0);
        for a in 0..3 {
            let (lo, hi) = if inv[a].is_sign_negative() {
                (self.max[a], self.min[a])
            } else {
                (self.min[a], self.max[a])
            };
            let tn = (lo - org[a]) * inv[a];
            let tf = (hi - org[a]) * inv[a];
            // Comparisons with NaN are false: a NaN slab distance is dropped.
            if tn > t0 {
                t0 = tn;
                a0 = a;
            }
            if tf < t1 {
                t1 = tf;
                a1 = a;
            }
        }
        (t0, a0, t1, a1, inv)
    }

    /// The first surface point with `ray.tmin <= t <= tmax` and its outward
    /// normal: the entry face, or the exit face for a ray starting inside.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmax: f32) -> Option<SurfaceHit> {
        // A NaN origin component would be dropped as a NaN slab distance
        // (inside that slab), an infinite direction gives `inv = 0`.
        if !ray.is_valid() {
            return None;
        }
        let (t0, a0, t1, a1, inv) = self.slabs(ray.org, ray.dir);
        // Never NaN: t0, t1 start at -inf, +inf and only take non-NaN values.
        let overlap = t0 <= t1;
        if !overlap {
            return None;
        }
        let in_range = |t: f32| t >= ray.tmin && t <= tmax && t.is_finite();
        let (t, axis, outward) = if in_range(t0) {
            // Entering through the max face when moving towards -axis.
            (t0, a0, inv[a0].is_sign_negative())
        } else if in_range(t1) {
            // Leaving through the max face when moving towards +axis.
            (t1, a1, !inv[a1].is_sign_negative())
        } else {
            return None;
        };
        let mut normal = Vec3::ZERO;
        normal[axis] = if outward { 1.0 } else { -1.0 };
        Some(SurfaceHit { t: t + 0.0, normal })
    }

    /// Eight rays in SoA form: the bitmask of the lanes hit with
    /// `tmin <= t <= tmax`, and per lane `t` (`+inf` in lanes missed). Lane `i`
    /// equals [`AaBox::intersect`] on ray `i` bit for bit.
    #[inline]
    pub fn intersect8(
        &self,
        org: [f32x8; 3],
        dir: [f32x8; 3],
        tmin: f32x8,
        tmax: f32x8,
    ) -> (u32, f32x8) {
        let mut t0 = f32x8::NEG_INFINITY;
        let mut t1 = f32x8::INFINITY;
        for a in 0..3 {
            let inv = f32x8::ONE / dir[a];
            let neg = inv.is_sign_negative();
            let (bmin, bmax) = (f32x8::splat(self.min[a]), f32x8::splat(self.max[a]));
            let lo = neg.select(bmax, bmin);
            let hi = neg.select(bmin, bmax);
            let tn = (lo - org[a]) * inv;
            let tf = (hi - org[a]) * inv;
            // Compare and select, as the scalar form: a NaN lane keeps t0/t1.
            t0 = tn.simd_gt(t0).select(tn, t0);
            t1 = tf.simd_lt(t1).select(tf, t1);
        }
        let overlap = t0.simd_le(t1);
        let entry = t0.simd_ge(tmin) & t0.simd_le(tmax) & t0.is_finite();
        let exit = t1.simd_ge(tmin) & t1.simd_le(tmax) & t1.is_finite();
        let ok = valid8(org, dir, tmin, tmax) & overlap & (entry | exit);
        let t = entry.select(t0, t1);
        (ok.to_bitmask(), ok.select(t + f32x8::ZERO, f32x8::INFINITY))
    }
}

/// Up to 4 boxes in SoA for [`BoxTest`]: the low and high corners. A
/// padding lane is the empty box (`+inf`, `-inf`), and is masked out too.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct BoxBlock {
    /// The low corners: x, y, z, one lane per box.
    pub min: [[f32; 4]; 3],
    /// The high corners.
    pub max: [[f32; 4]; 3],
    /// The box ids; [`NO_PRIM`] for a padding lane.
    pub ids: [u32; 4],
}

/// The box test's per-ray setup: the node test's (whose inverse direction
/// is the one [`AaBox::intersect`] computes) and whether the ray is valid.
#[derive(Clone, Copy, Debug)]
pub struct BoxRay {
    /// The node test's setup.
    pub trav: TravRay,
    /// [`Ray::is_valid`] of the ray: an invalid ray misses every box.
    pub valid: bool,
}

impl std::ops::Deref for BoxRay {
    type Target = TravRay;
    #[inline(always)]
    fn deref(&self) -> &TravRay {
        &self.trav
    }
}

/// The axis-aligned box as a leaf test of the wide BVH: 4 boxes per block,
/// the slab test of [`AaBox::intersect`] for one ray against the 4 boxes
/// (`f32x4`) and for 8 rays against one box (`f32x8`), the same IEEE
/// operations in the same order, so every form gives its `t` bit for bit.
/// The normal of the final hit is [`AaBox::intersect`]'s, computed once
/// from the box and `t` ([`ShapeLeaf::normal`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct BoxTest;

impl LeafTest for BoxTest {
    const NAME: &'static str = "box";
    type Block = BoxBlock;
    type Ray1 = BoxRay;

    #[inline(always)]
    fn setup(ray: &Ray) -> BoxRay {
        BoxRay {
            trav: TravRay::new(ray),
            valid: ray.is_valid(),
        }
    }

    #[inline]
    fn setup_lane(p: &Packet8, l: usize) -> BoxRay {
        BoxRay {
            trav: p.trav(l),
            valid: p.valid >> l & 1 != 0,
        }
    }

    #[inline(always)]
    fn block_ids(b: &BoxBlock) -> &[u32; 4] {
        &b.ids
    }

    #[inline(always)]
    fn intersect_block<const EARLY_EXIT: bool>(r: &BoxRay, b: &BoxBlock, tmax: f32) -> BlockHits {
        if !r.valid {
            return BlockHits::NONE;
        }
        let mut t0 = f32x4::splat(f32::NEG_INFINITY);
        let mut t1 = f32x4::splat(f32::INFINITY);
        for a in 0..3 {
            let (lo, hi) = if r.octant[a] != 0 {
                (b.max[a], b.min[a])
            } else {
                (b.min[a], b.max[a])
            };
            let (o, inv) = (f32x4::splat(r.org[a]), f32x4::splat(r.inv_dir[a]));
            let tn = (f32x4::new(lo) - o) * inv;
            let tf = (f32x4::new(hi) - o) * inv;
            // Compare and select, as the scalar form: a NaN lane keeps t0/t1.
            t0 = tn.simd_gt(t0).select(tn, t0);
            t1 = tf.simd_lt(t1).select(tf, t1);
        }
        let (tmin, tmax) = (f32x4::splat(r.tmin), f32x4::splat(tmax));
        let overlap = t0.simd_le(t1);
        let entry = t0.simd_ge(tmin) & t0.simd_le(tmax) & t0.is_finite();
        let exit = t1.simd_ge(tmin) & t1.simd_le(tmax) & t1.is_finite();
        let pad = pad4(&b.ids);
        let mask = (overlap & (entry | exit)).to_bitmask() & pad;
        let t = entry.select(t0, t1) + f32x4::ZERO;
        BlockHits {
            mask,
            t: t.to_array(),
            nu: [0.0; 4],
            nv: [0.0; 4],
            den: [1.0; 4],
        }
    }

    #[inline(always)]
    fn intersect8(
        p: &Packet8,
        b: &BoxBlock,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8) {
        // The active lanes are valid rays, and the packet's inverse
        // directions are `1 / dir` as [`AaBox::intersect8`] computes them.
        let mut t0 = f32x8::NEG_INFINITY;
        let mut t1 = f32x8::INFINITY;
        for a in 0..3 {
            let inv = p.inv[a];
            let neg = inv.is_sign_negative();
            let (bmin, bmax) = (f32x8::splat(b.min[a][i]), f32x8::splat(b.max[a][i]));
            let lo = neg.select(bmax, bmin);
            let hi = neg.select(bmin, bmax);
            let tn = (lo - p.org[a]) * inv;
            let tf = (hi - p.org[a]) * inv;
            t0 = tn.simd_gt(t0).select(tn, t0);
            t1 = tf.simd_lt(t1).select(tf, t1);
        }
        let overlap = t0.simd_le(t1);
        let entry = t0.simd_ge(p.tmin) & t0.simd_le(tmax) & t0.is_finite();
        let exit = t1.simd_ge(p.tmin) & t1.simd_le(tmax) & t1.is_finite();
        let mask = (overlap & (entry | exit)).to_bitmask() & active;
        let t = entry.select(t0, t1) + f32x8::ZERO;
        (mask, t, f32x8::ZERO, f32x8::ZERO)
    }
}

/// The lanes of a block that hold a box.
#[inline(always)]
fn pad4(ids: &[u32; 4]) -> u32 {
    (0..4).fold(0, |m, i| m | ((ids[i] != NO_PRIM) as u32) << i)
}

impl ShapeLeaf for BoxTest {
    type Prim = AaBox;

    fn bounds(p: &AaBox) -> Aabb {
        p.bounds()
    }

    fn make_block(prims: &[(AaBox, u32)]) -> BoxBlock {
        assert!(prims.len() <= 4, "a block holds at most 4 boxes");
        let mut b = BoxBlock {
            min: [[f32::INFINITY; 4]; 3],
            max: [[f32::NEG_INFINITY; 4]; 3],
            ids: [NO_PRIM; 4],
        };
        for (i, (p, id)) in prims.iter().enumerate() {
            for a in 0..3 {
                b.min[a][i] = p.min[a];
                b.max[a][i] = p.max[a];
            }
            b.ids[i] = *id;
        }
        b
    }

    fn block_prim(b: &BoxBlock, i: usize) -> AaBox {
        AaBox::new(
            Vec3::new(b.min[0][i], b.min[1][i], b.min[2][i]),
            Vec3::new(b.max[0][i], b.max[1][i], b.max[2][i]),
        )
    }

    #[inline]
    fn intersect_prim(p: &AaBox, ray: &Ray, tmax: f32) -> Option<(f32, f32)> {
        p.intersect(ray, tmax).map(|h| (h.t, 0.0))
    }

    /// The normal of [`AaBox::intersect`] at the hit (the face it enters or
    /// leaves by at `h.t`): the scalar test once more, for the final hit.
    #[inline]
    fn normal(p: &AaBox, ray: &Ray, h: &Hit) -> Vec3 {
        p.intersect(ray, h.t).map_or(Vec3::Z, |s| s.normal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::sphere::tests::{check_lanes, random_rays};
    use crate::math::rng::SplitMix64;

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray::new(Vec3::from(o), Vec3::from(d), 0.0, f32::INFINITY)
    }

    fn cube() -> AaBox {
        AaBox::new(Vec3::ZERO, Vec3::ONE)
    }

    fn hit(b: &AaBox, r: Ray) -> Option<(f32, Vec3)> {
        let h = b.intersect(&r, r.tmax);
        if let Some(h) = h {
            assert!(!h.t.is_nan() && h.normal.is_finite(), "{h:?}");
        }
        // The 8-wide form agrees on every single case too.
        check_lanes(
            &[r],
            |r| b.intersect(r, r.tmax),
            |o, d, t0, t1| b.intersect8(o, d, t0, t1),
        );
        h.map(|h| (h.t, h.normal))
    }

    #[test]
    fn hits_each_face_with_outward_normal() {
        let b = AaBox::new(Vec3::new(-1.0, -2.0, -3.0), Vec3::new(1.0, 2.0, 3.0));
        let cases = [
            ([5.0, 0.5, 0.5], [-1.0, 0.0, 0.0], 4.0, Vec3::X),
            ([-5.0, 0.5, 0.5], [2.0, 0.0, 0.0], 2.0, -Vec3::X),
            ([0.5, 6.0, 0.5], [0.0, -1.0, 0.0], 4.0, Vec3::Y),
            ([0.5, -6.0, 0.5], [0.0, 0.5, 0.0], 8.0, -Vec3::Y),
            ([0.5, 0.5, 7.0], [0.0, 0.0, -1.0], 4.0, Vec3::Z),
            ([0.5, 0.5, -7.0], [0.0, 0.0, 1.0], 4.0, -Vec3::Z),
            // Oblique: enters the x face at t = 1 (y = 0.5, z = 0.5).
            ([-2.0, 0.0, 0.0], [1.0, 0.5, 0.5], 1.0, -Vec3::X),
        ];
        for (o, d, t, n) in cases {
            assert_eq!(hit(&b, ray(o, d)), Some((t, n)), "{o:?} {d:?}");
        }
        // Misses: beside, behind, pointing away.
        assert_eq!(hit(&b, ray([5.0, 2.5, 0.0], [-1.0, 0.0, 0.0])), None);
        assert_eq!(hit(&b, ray([5.0, 0.0, 0.0], [1.0, 0.0, 0.0])), None);
        assert_eq!(hit(&b, ray([-2.0, 0.0, 0.0], [1.0, 3.0, 0.0])), None);
    }

    #[test]
    fn inside_gives_exit_face() {
        let cases = [
            ([0.5, 0.5, 0.5], [1.0, 0.0, 0.0], 0.5, Vec3::X),
            ([0.5, 0.5, 0.5], [-1.0, 0.0, 0.0], 0.5, -Vec3::X),
            ([0.25, 0.5, 0.5], [0.0, 0.0, -0.25], 2.0, -Vec3::Z),
            ([0.5, 0.75, 0.5], [0.0, 1.0, 0.0], 0.25, Vec3::Y),
        ];
        for (o, d, t, n) in cases {
            assert_eq!(hit(&cube(), ray(o, d)), Some((t, n)), "{o:?} {d:?}");
        }
    }

    #[test]
    fn tmin_tmax_clipping() {
        let r = ray([-1.0, 0.5, 0.5], [1.0, 0.0, 0.0]);
        // Entry at 1, exit at 2, both inclusive.
        assert_eq!(hit(&cube(), Ray { tmax: 1.0, ..r }), Some((1.0, -Vec3::X)));
        assert_eq!(hit(&cube(), Ray { tmax: 0.999, ..r }), None);
        assert_eq!(hit(&cube(), Ray { tmin: 1.5, ..r }), Some((2.0, Vec3::X)));
        assert_eq!(
            hit(
                &cube(),
                Ray {
                    tmin: 2.0,
                    tmax: 2.0,
                    ..r
                }
            ),
            Some((2.0, Vec3::X))
        );
        assert_eq!(
            hit(
                &cube(),
                Ray {
                    tmin: 1.5,
                    tmax: 1.9,
                    ..r
                }
            ),
            None
        );
        assert_eq!(hit(&cube(), Ray { tmin: 2.001, ..r }), None);
        assert_eq!(
            hit(
                &cube(),
                Ray {
                    tmin: 3.0,
                    tmax: 1.0,
                    ..r
                }
            ),
            None
        );
        // tmin = -inf: the entry behind the origin is a legal answer.
        assert_eq!(
            hit(
                &cube(),
                Ray {
                    tmin: f32::NEG_INFINITY,
                    ..ray([0.5; 3], [1.0, 0.0, 0.0])
                }
            ),
            Some((-0.5, -Vec3::X))
        );
    }

    #[test]
    fn origin_on_surface() {
        // On the min-x face going in: entry at 0.
        assert_eq!(
            hit(&cube(), ray([0.0, 0.5, 0.5], [1.0, 0.2, 0.1])),
            Some((0.0, -Vec3::X))
        );
        // Going out: the exit at 0 with tmin = 0, nothing with tmin > 0.
        assert_eq!(
            hit(&cube(), ray([0.0, 0.5, 0.5], [-1.0, 0.2, 0.1])),
            Some((0.0, -Vec3::X))
        );
        let r = Ray {
            tmin: 1e-6,
            ..ray([0.0, 0.5, 0.5], [-1.0, 0.2, 0.1])
        };
        assert_eq!(hit(&cube(), r), None);
        // On the max-z face going in, tmin > 0: the far face.
        let r = Ray {
            tmin: 1e-6,
            ..ray([0.5, 0.5, 1.0], [0.0, 0.0, -1.0])
        };
        assert_eq!(hit(&cube(), r), Some((1.0, -Vec3::Z)));
        // At a corner, along the diagonal inwards.
        assert_eq!(
            hit(&cube(), ray([1.0, 1.0, 1.0], [-1.0, -1.0, -1.0])),
            Some((0.0, Vec3::X))
        );
        let h = hit(&cube(), ray([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])).unwrap();
        assert_eq!(h, (0.0, -Vec3::X), "ties go to the lower axis");
        assert!(h.0.is_sign_positive());
    }

    #[test]
    fn signed_zero_directions_on_face_planes() {
        // Every combination of ±0 in the two components across the ray, with
        // the origin on each face plane of those axes: the ray runs in the
        // face, and the boundary counts as inside.
        for s1 in [0.0f32, -0.0] {
            for s2 in [0.0f32, -0.0] {
                for (y, z) in [
                    (0.0f32, 0.0f32),
                    (1.0, 0.0),
                    (0.0, 1.0),
                    (1.0, 1.0),
                    (0.5, 0.0),
                    (1.0, 0.5),
                ] {
                    // Along +x from outside: the -x face at t = 2.
                    let r = ray([-2.0, y, z], [1.0, s1, s2]);
                    assert_eq!(hit(&cube(), r), Some((2.0, -Vec3::X)), "{r:?}");
                    // Along -x from outside: the +x face at t = 3.
                    let r = ray([4.0, y, z], [-1.0, s1, s2]);
                    assert_eq!(hit(&cube(), r), Some((3.0, Vec3::X)), "{r:?}");
                    // From inside the x slab: the exit face.
                    let r = ray([0.25, y, z], [-0.5, s1, s2]);
                    assert_eq!(hit(&cube(), r), Some((0.5, -Vec3::X)), "{r:?}");
                    // Outside the box in y or z, still on a plane of it: miss.
                    let r = ray([-2.0, y + 2.0, z], [1.0, s1, s2]);
                    assert_eq!(hit(&cube(), r), None, "{r:?}");
                    let r = ray([-2.0, y, z - 2.0], [1.0, s1, s2]);
                    assert_eq!(hit(&cube(), r), None, "{r:?}");
                    // Same with the axes permuted: along y and along z.
                    let r = ray([y, -2.0, z], [s1, 1.0, s2]);
                    assert_eq!(hit(&cube(), r), Some((2.0, -Vec3::Y)), "{r:?}");
                    let r = ray([y, z, 3.0], [s1, s2, -2.0]);
                    assert_eq!(hit(&cube(), r), Some((1.0, Vec3::Z)), "{r:?}");
                }
            }
        }
        // A ray in a face plane (x = 0) with origin on it: enters in y.
        assert_eq!(
            hit(&cube(), ray([0.0, -1.0, 0.5], [-0.0, 1.0, 0.0])),
            Some((1.0, -Vec3::Y))
        );
        assert_eq!(
            hit(&cube(), ray([0.0, 0.5, 0.5], [0.0, 1.0, -0.0])),
            Some((0.5, Vec3::Y))
        );
    }

    #[test]
    fn flat_and_empty_boxes() {
        // A flat box (min.z = max.z) is hit on its plane, from both sides.
        let flat = AaBox::new(Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 1.0, 1.0));
        assert_eq!(
            hit(&flat, ray([0.5, 0.5, 3.0], [0.0, 0.0, -1.0])),
            Some((2.0, Vec3::Z))
        );
        assert_eq!(
            hit(&flat, ray([0.5, 0.5, -1.0], [0.0, 0.0, 1.0])),
            Some((2.0, -Vec3::Z))
        );
        // ... and by a ray in its plane (the whole ray is on the boundary).
        assert_eq!(
            hit(&flat, ray([-1.0, 0.5, 1.0], [1.0, 0.0, 0.0])),
            Some((1.0, -Vec3::X))
        );
        // The empty box is never hit.
        let empty = AaBox::from(Aabb::EMPTY);
        for d in [[1.0, 0.0, 0.0], [0.0, -0.0, 1.0], [0.3, -0.2, 0.9]] {
            assert_eq!(hit(&empty, ray([0.0, 0.0, 0.0], d)), None);
        }
        assert_eq!(cube().bounds(), Aabb::new(Vec3::ZERO, Vec3::ONE));
    }

    #[test]
    fn wide_matches_scalar() {
        let b = AaBox::new(Vec3::new(-1.0, -0.5, 0.25), Vec3::new(1.5, 2.0, 1.0));
        let surface = |rng: &mut SplitMix64| {
            let mut p = rng.point_in(b.min, b.max);
            // Snap one or two coordinates to a face plane.
            for _ in 0..1 + rng.below(2) {
                let a = rng.below(3) as usize;
                p[a] = if rng.below(2) == 0 {
                    b.min[a]
                } else {
                    b.max[a]
                };
            }
            p
        };
        let inside = |rng: &mut SplitMix64| rng.point_in(b.min, b.max);
        let rays = random_rays(1000, 30, surface, inside);
        let hits = check_lanes(
            &rays,
            |r| b.intersect(r, r.tmax),
            |o, d, t0, t1| b.intersect8(o, d, t0, t1),
        );
        assert!(hits > 200 && hits < 900, "{hits}");
        // Scalar normals are axis unit vectors, and the hit point is on that
        // face (up to rounding).
        for r in &rays {
            if let Some(h) = b.intersect(r, r.tmax) {
                let a = (0..3).find(|&a| h.normal[a] != 0.0).unwrap();
                assert_eq!(h.normal.abs().element_sum(), 1.0);
                let face = if h.normal[a] > 0.0 {
                    b.max[a]
                } else {
                    b.min[a]
                };
                let p = r.at(h.t);
                if r.dir[a] != 0.0 {
                    assert!(
                        (p[a] - face).abs() <= 1e-4 * (1.0 + r.dir[a].abs() * h.t.abs()),
                        "{r:?} {h:?}"
                    );
                } else {
                    assert_eq!(
                        r.org[a], face,
                        "a parallel ray meets a face only in its plane"
                    );
                }
            }
        }
    }
}
