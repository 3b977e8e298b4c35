//! Ray–sphere intersection, scalar and 8 rays at a time.
//!
//! Inserting the ray `o + t d` into `|x - c|² = r²` gives (lecture notes,
//! "Schnittberechnung Kugel") `a t² + 2 b t + c' = 0` with `f = o - c`,
//! `a = d·d`, `b = f·d` (half the usual linear coefficient), `c' = f·f - r²`.
//!
//! - The roots come from the numerically stable quadratic of the lecture
//!   notes: `q = -(b + sign(b) sqrt(b² - a c'))`, `t1 = q / a`, `t2 = c' / q`,
//!   so that no root is computed as the difference of two nearly equal
//!   numbers (Press et al., *Numerical Recipes*, §5.6).
//! - The discriminant follows Haines, Günther, Akenine-Möller, "Precision
//!   Improvements for Ray/Sphere Intersection", *Ray Tracing Gems* (2019),
//!   ch. 7: `b² - a c' = a (r² - |f - (b/a) d|²)`. The vector
//!   `f - (b/a) d` is the offset of the centre from its closest point on the
//!   ray's line, so the subtraction of two huge squares in `b² - a c'` (a far
//!   sphere: both ~|f|⁴, the difference ~r²|f|²) or of two nearly equal
//!   numbers (a tiny sphere: `b² ≈ a c'` to within `r²`) is replaced by the
//!   difference of two quantities of the size of `r²`.
//! - The normal uses the same decomposition: the hit points are
//!   `c + (f - (b/a) d) ± (sqrt(a Δ) / a) d` with `Δ = r² - |f - (b/a) d|²`,
//!   which avoids the cancellation in `o + t d - c` (a huge `t d` minus a
//!   huge `c - o`): the normal is then as accurate as `f - (b/a) d`.
//! - The arithmetic is f64: the f32 inputs are widened exactly and only the
//!   two roots (and the normal) are rounded to f32. In f32, `f = o - c` and
//!   `c' = |f|² - r²` are rounded to `eps |f|` and `eps |f|²`, which ruins
//!   the near root of a huge sphere seen from close by (a ground of radius
//!   1e6 from 1 above: `c'` is 2e6, the rounding of `|f|²` 6.5e4, and `t`
//!   came out 5 % off, tests/suite/edges.rs), and the normals of far spheres (an
//!   error of `eps |f| / r`, a whole radian for a unit sphere 1e7 away).
//!   In f64 these errors are 2^-29 times smaller: `t` is within a few
//!   `eps` of the exact root of the f32 inputs in every case of
//!   tests/suite/edges.rs (far, tiny and huge spheres).
//!
//! As a leaf test of the wide BVH ([`SphereTest`]): 4 spheres per block,
//! widened to f64 once at packing; one ray against the block in `f64x4`,
//! 8 rays against one sphere in `f64x8`; the same operations, so the same
//! `t` and root bit for bit (tests/suite/shapes.rs). The widening and narrowing
//! of the lanes are written out element by element: `array::map` stayed a
//! loop through `try_map` inside the packet kernel (5 % of the card's
//! profile; card at 16 spp, median CPU s: 0.75 -> 0.57, the former
//! binary 0.55 and 0.53 in the same runs, 3 and 5 runs). Dead end: an f32 filter in
//! front of the f64 arithmetic (`|f × d|² > (r |d|₁ + m |f|₁ |d|₁)²`, a
//! conservative line-miss test without a division) did not pay: card 0.59
//! against 0.58 CPU s, whitted-pov 0.76 against 0.75 (5 alternating runs,
//! load 5); the sphere tests are not where the packet kernel's time goes on
//! a 49-sphere tree.
//!
//! The smallest root in `[tmin, tmax]` (both inclusive) is returned, so a ray
//! starting inside the sphere hits the far root; `t` is in units of `d`
//! (`d` need not be unit length). A sphere with `r² = 0` is never hit, and no
//! input produces a NaN `t`: every path that could (`0/0`, `inf/inf`) fails a
//! comparison and ends in a miss. The scalar and the 8-wide forms perform the
//! same IEEE operations in the same order, so they agree bit for bit.

use super::leaf::{BlockHits, LeafTest, NO_PRIM, ShapeLeaf};
pub use super::surface::{SurfaceHit, pack8, valid8};
use crate::math::packet::{Packet8, lane_mask};
use crate::math::{Aabb, Hit, Ray, TravRay};
use glam::{DVec3, Vec3};
use wide::{f32x4, f32x8, f64x4, f64x8};

/// A sphere with centre `center` and radius `radius` (its sign is ignored).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// The centre.
    pub center: Vec3,
    /// The radius; its sign is ignored, and radius 0 is never hit.
    pub radius: f32,
}

/// The quantities shared by the scalar root selection and the normal (in
/// f64), and the two roots rounded to f32.
struct Roots {
    /// Offset of the centre's closest point on the ray line: `f - (b/a) d`.
    perp: DVec3,
    a: f64,
    /// `sqrt(a Δ)`, so that the half chord in units of `d` is `s / a`.
    s: f64,
    t1: f32,
    t2: f32,
}

impl Sphere {
    /// The sphere of `center` and `radius`, taken as given.
    pub fn new(center: Vec3, radius: f32) -> Self {
        Sphere { center, radius }
    }

    /// The bounding box `center ± |radius|`.
    pub fn bounds(&self) -> Aabb {
        let r = Vec3::splat(self.radius.abs());
        Aabb::new(self.center - r, self.center + r)
    }

    /// The closest point's offset, `a`, `b`, `c'` and `Δ` of the ray
    /// line; `None` where the line misses (or the input is degenerate).
    #[inline(always)]
    fn chord(&self, org: Vec3, dir: Vec3) -> Option<(DVec3, f64, f64, f64, f64)> {
        let (dx, dy, dz) = (dir.x as f64, dir.y as f64, dir.z as f64);
        let fx = org.x as f64 - self.center.x as f64;
        let fy = org.y as f64 - self.center.y as f64;
        let fz = org.z as f64 - self.center.z as f64;
        let r = self.radius as f64;
        let r2 = r * r;
        let a = dx * dx + dy * dy + dz * dz;
        let b = fx * dx + fy * dy + fz * dz;
        let c = (fx * fx + fy * fy + fz * fz) - r2;
        let k = b / a;
        let px = fx - k * dx;
        let py = fy - k * dy;
        let pz = fz - k * dz;
        let disc = r2 - (px * px + py * py + pz * pz);
        // Written so that NaN anywhere means "miss".
        let valid = disc >= 0.0 && a > 0.0 && a < f64::INFINITY && r2 > 0.0;
        valid.then_some((DVec3::new(px, py, pz), a, b, c, disc))
    }

    #[inline]
    fn roots(&self, org: Vec3, dir: Vec3) -> Option<Roots> {
        let (perp, a, b, c, disc) = self.chord(org, dir)?;
        let s = (a * disc).sqrt();
        let sb = if b < 0.0 { -s } else { s };
        let q = -(b + sb);
        let t1 = q / a;
        // q = 0 only when b = 0 and Δ = 0: a double root at t = q / a = 0.
        let t2 = if q == 0.0 { t1 } else { c / q };
        Some(Roots {
            perp,
            a,
            s,
            t1: t1 as f32,
            t2: t2 as f32,
        })
    }

    /// The outward normal at the near (or, with `far`, the far) root: the
    /// closest point plus or minus the half chord, normalised.
    #[inline(always)]
    fn normal_of(perp: DVec3, a: f64, s: f64, far: bool, dir: Vec3) -> Vec3 {
        let half = if far { s / a } else { -s / a };
        // The hit point relative to the centre: closest point plus or minus
        // the half chord (the smaller root is the minus side).
        let n = perp + dir.as_dvec3() * half;
        match n.try_normalize() {
            Some(n) => n.as_vec3(),
            None => -dir.normalize_or(Vec3::Z),
        }
    }

    /// The root of `r` in `[tmin, tmax]` and whether it is the far one.
    #[inline(always)]
    fn pick(r: &Roots, tmin: f32, tmax: f32) -> Option<(f32, bool)> {
        let (lo, hi) = if r.t1 <= r.t2 {
            (r.t1, r.t2)
        } else {
            (r.t2, r.t1)
        };
        let (t, far) = if lo >= tmin && lo <= tmax {
            (lo, false)
        } else if hi >= tmin && hi <= tmax {
            (hi, true)
        } else {
            return None;
        };
        t.is_finite().then_some((t, far))
    }

    /// The `t` of [`Sphere::intersect`] without the normal, and whether it
    /// is the far root: the leaf test of a traversal, whose normal is
    /// computed once, for the final hit ([`Sphere::normal_at`]).
    #[inline]
    pub fn intersect_t(&self, ray: &Ray, tmax: f32) -> Option<(f32, bool)> {
        let r = self.roots(ray.org, ray.dir)?;
        Self::pick(&r, ray.tmin, tmax).map(|(t, far)| (t + 0.0, far))
    }

    /// The normal of [`Sphere::intersect`] for the hit of `ray` that
    /// [`Sphere::intersect_t`] (or [`Sphere::intersect8_side`]) found, told
    /// by its root (`far`): bit for bit the same, without the roots again.
    /// Where the line misses (no hit of the ray was found), the direction
    /// from the centre to the point at `t`.
    #[inline]
    pub fn normal_at(&self, ray: &Ray, t: f32, far: bool) -> Vec3 {
        match self.chord(ray.org, ray.dir) {
            Some((perp, a, _, _, disc)) => {
                Self::normal_of(perp, a, (a * disc).sqrt(), far, ray.dir)
            }
            None => (ray.at(t) - self.center).normalize_or(Vec3::Z),
        }
    }

    /// [`Sphere::normal_at`] of eight final hits at once: lane `i` is hit
    /// `t[i]` of `rays[i]` on `spheres[i]`, its root told by bit `i` of
    /// `far`. The chord, the half chord and the normalisation run in
    /// `f64x8` lanes with the scalar's operations in the scalar's order
    /// (IEEE addition, multiplication, division and square root are
    /// exactly rounded, and nothing is fused), so every lane is the
    /// scalar's bits; a lane whose line misses or whose normal cannot be
    /// normalised takes the scalar way. The surface records' five
    /// divisions and square roots per sphere hit in series were 9.9 % of
    /// whitted-pov's profile.
    pub fn normals8(spheres: [&Sphere; 8], rays: [&Ray; 8], t: [f32; 8], far: u32) -> [Vec3; 8] {
        let zero = f64x8::ZERO;
        #[inline(always)]
        fn lanes(f: impl Fn(usize) -> f32) -> f64x8 {
            f64x8::new(std::array::from_fn(|i| f(i) as f64))
        }
        let [dx, dy, dz] = [
            lanes(|i| rays[i].dir.x),
            lanes(|i| rays[i].dir.y),
            lanes(|i| rays[i].dir.z),
        ];
        let fx = lanes(|i| rays[i].org.x) - lanes(|i| spheres[i].center.x);
        let fy = lanes(|i| rays[i].org.y) - lanes(|i| spheres[i].center.y);
        let fz = lanes(|i| rays[i].org.z) - lanes(|i| spheres[i].center.z);
        let r = lanes(|i| spheres[i].radius);
        let ([px, py, pz], a, _, disc, valid) = chord8([fx, fy, fz], [dx, dy, dz], r * r);
        let s = (a * disc).sqrt();
        let q = s / a;
        let far_lanes = f64x8::new(std::array::from_fn(|i| {
            if far >> i & 1 != 0 { -1.0 } else { 0.0 }
        }))
        .simd_lt(zero);
        // `-s / a` of the near root is `-(s / a)`: rounding is symmetric.
        let half = far_lanes.select(q, -q);
        let nx = px + dx * half;
        let ny = py + dy * half;
        let nz = pz + dz * half;
        let rcp = f64x8::ONE / (nx * nx + ny * ny + nz * nz).sqrt();
        let ok = valid & rcp.is_finite() & rcp.simd_gt(zero);
        let ok = ok.to_bitmask();
        let (nx, ny, nz) = (
            (nx * rcp).to_array(),
            (ny * rcp).to_array(),
            (nz * rcp).to_array(),
        );
        std::array::from_fn(|i| {
            if ok >> i & 1 != 0 {
                Vec3::new(nx[i] as f32, ny[i] as f32, nz[i] as f32)
            } else {
                spheres[i].normal_at(rays[i], t[i], far >> i & 1 != 0)
            }
        })
    }

    /// The closest hit with `ray.tmin <= t <= tmax`, and the outward normal.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmax: f32) -> Option<SurfaceHit> {
        let r = self.roots(ray.org, ray.dir)?;
        let (t, far) = Self::pick(&r, ray.tmin, tmax)?;
        let normal = Self::normal_of(r.perp, r.a, r.s, far, ray.dir);
        Some(SurfaceHit { t: t + 0.0, normal })
    }

    /// Eight rays in SoA form against the sphere: the bitmask of the lanes hit
    /// with `tmin <= t <= tmax`, and per lane `t` (`+inf` in lanes missed).
    /// Lane `i` equals [`Sphere::intersect`] on ray `i` bit for bit.
    #[inline]
    pub fn intersect8(
        &self,
        org: [f32x8; 3],
        dir: [f32x8; 3],
        tmin: f32x8,
        tmax: f32x8,
    ) -> (u32, f32x8) {
        let (bits, t, _) = self.intersect8_side(org, dir, tmin, tmax);
        (bits, t)
    }

    /// [`Sphere::intersect8`], and the lanes whose hit is the far root (as
    /// [`Sphere::intersect_t`] says per lane).
    #[inline]
    pub fn intersect8_side(
        &self,
        org: [f32x8; 3],
        dir: [f32x8; 3],
        tmin: f32x8,
        tmax: f32x8,
    ) -> (u32, f32x8, u32) {
        let c = [self.center.x, self.center.y, self.center.z].map(|x| x as f64);
        let r = self.radius as f64;
        sphere8(c, r * r, org, dir, tmin, tmax)
    }
}

/// [`Sphere::chord`] in `f64x8` lanes, the same operations in the same
/// order: for lines from `f` (the origin less the centre) along `d`
/// against squared radius `r2`, the closest point to the centre, `a =
/// |d|^2`, `b = f . d`, the discriminant `r2 - |closest|^2` and the lanes
/// where the line meets the sphere. [`sphere8`] (the leaf test) and
/// [`Sphere::normals8`] (the final hits' normals) share it.
#[inline(always)]
fn chord8(f: [f64x8; 3], d: [f64x8; 3], r2: f64x8) -> ([f64x8; 3], f64x8, f64x8, f64x8, f64x8) {
    let zero = f64x8::ZERO;
    let ([fx, fy, fz], [dx, dy, dz]) = (f, d);
    let a = dx * dx + dy * dy + dz * dz;
    let b = fx * dx + fy * dy + fz * dz;
    let k = b / a;
    let px = fx - k * dx;
    let py = fy - k * dy;
    let pz = fz - k * dz;
    let disc = r2 - (px * px + py * py + pz * pz);
    let valid = disc.simd_ge(zero)
        & a.simd_gt(zero)
        & a.simd_lt(f64x8::splat(f64::INFINITY))
        & r2.simd_gt(zero);
    ([px, py, pz], a, b, disc, valid)
}

/// The 8-wide test against the sphere of centre `c` and squared radius
/// `r2` (both widened from the f32 sphere, `r2 = r * r` in f64): the lanes
/// hit, their `t` (`+inf` where missed) and the lanes whose hit is the far
/// root. [`Sphere::intersect8_side`] and [`SphereTest::intersect8`] (from a
/// leaf block) share it.
#[inline(always)]
fn sphere8(
    c: [f64; 3],
    r2: f64,
    org: [f32x8; 3],
    dir: [f32x8; 3],
    tmin: f32x8,
    tmax: f32x8,
) -> (u32, f32x8, u32) {
    let zero = f64x8::ZERO;
    let [dx, dy, dz] = [widen8(dir[0]), widen8(dir[1]), widen8(dir[2])];
    let [ox, oy, oz] = [widen8(org[0]), widen8(org[1]), widen8(org[2])];
    let fx = ox - f64x8::splat(c[0]);
    let fy = oy - f64x8::splat(c[1]);
    let fz = oz - f64x8::splat(c[2]);
    let r2 = f64x8::splat(r2);
    let c = (fx * fx + fy * fy + fz * fz) - r2;
    let (_, a, b, disc, valid) = chord8([fx, fy, fz], [dx, dy, dz], r2);
    let valid_bits = valid.to_bitmask();
    // No lane meets the sphere (most tests, past the bounding box): the
    // square root and the two divisions of the roots are not needed.
    if valid_bits == 0 {
        return (0, f32x8::INFINITY, 0);
    }
    let s = (a * disc).sqrt();
    let sb = b.simd_lt(zero).select(-s, s);
    let q = -(b + sb);
    let t1 = q / a;
    let t2 = q.simd_eq(zero).select(t1, c / q);
    let (t1, t2) = (narrow8(t1), narrow8(t2));
    let ord = t1.simd_le(t2);
    let lo = ord.select(t1, t2);
    let hi = ord.select(t2, t1);
    let lo_ok = lo.simd_ge(tmin) & lo.simd_le(tmax);
    let hi_ok = hi.simd_ge(tmin) & hi.simd_le(tmax);
    let t = lo_ok.select(lo, hi);
    let bits = valid_bits & ((lo_ok | hi_ok) & t.is_finite()).to_bitmask();
    let ok = lane_mask(bits);
    let far = bits & !lo_ok.to_bitmask();
    (bits, ok.select(t + f32x8::ZERO, f32x8::INFINITY), far)
}

/// The lanes widened to f64, written out (`array::map` was left as a loop
/// through `try_map` in the packet kernel: 5 % of the card's profile).
#[inline(always)]
fn widen8(v: f32x8) -> f64x8 {
    let a = v.to_array();
    f64x8::new([
        a[0] as f64,
        a[1] as f64,
        a[2] as f64,
        a[3] as f64,
        a[4] as f64,
        a[5] as f64,
        a[6] as f64,
        a[7] as f64,
    ])
}

/// The lanes rounded to f32, written out (see [`widen8`]).
#[inline(always)]
fn narrow8(v: f64x8) -> f32x8 {
    let a = v.to_array();
    f32x8::new([
        a[0] as f32,
        a[1] as f32,
        a[2] as f32,
        a[3] as f32,
        a[4] as f32,
        a[5] as f32,
        a[6] as f32,
        a[7] as f32,
    ])
}

/// Up to 4 spheres in SoA for [`SphereTest`], widened to f64 once, at
/// packing (the test's arithmetic is f64): centres and squared radii.
/// A padding lane has radius 0, which is never hit.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub struct SphereBlock {
    /// The centres: x, y, z, one lane per sphere.
    pub c: [[f64; 4]; 3],
    /// The squared radii `(r as f64)²`.
    pub r2: [f64; 4],
    /// The sphere ids; [`NO_PRIM`] for a padding lane.
    pub ids: [u32; 4],
}

/// The sphere test's per-ray setup: the node test's, and the origin and
/// direction widened to f64 with `a = d · d` (the same for every sphere).
#[derive(Clone, Copy, Debug)]
pub struct SphereRay {
    /// The node test's setup.
    pub trav: TravRay,
    /// The origin in f64.
    pub o: [f64; 3],
    /// The direction in f64.
    pub d: [f64; 3],
    /// `d · d` in f64, summed as [`Sphere::intersect`] sums it.
    pub a: f64,
}

impl std::ops::Deref for SphereRay {
    type Target = TravRay;
    #[inline(always)]
    fn deref(&self) -> &TravRay {
        &self.trav
    }
}

impl SphereRay {
    #[inline(always)]
    fn of(trav: TravRay) -> Self {
        let o = trav.org.to_array().map(|x| x as f64);
        let d = trav.dir.to_array().map(|x| x as f64);
        SphereRay {
            trav,
            o,
            d,
            a: d[0] * d[0] + d[1] * d[1] + d[2] * d[2],
        }
    }
}

/// The sphere as a leaf test of the wide BVH: 4 spheres per block, the
/// block form for one ray in `f64x4` (the 4 spheres at once), the packet
/// form in `f64x8` (8 rays against one sphere): the same IEEE operations in
/// the same order as [`Sphere::intersect_t`], so every form gives its `t`
/// and root bit for bit. The far-root flag is the hit's `u` (0 or 1), from
/// which [`Sphere::normal_at`] computes the final hit's normal. Both forms
/// return before the square root and the divisions when no lane meets its
/// sphere (whatever `EARLY_EXIT` says: measured on the binary shape BVH's
/// 8-wide test, -3 % on the card).
#[derive(Clone, Copy, Debug, Default)]
pub struct SphereTest;

impl LeafTest for SphereTest {
    const NAME: &'static str = "sphere";
    type Block = SphereBlock;
    type Ray1 = SphereRay;

    #[inline(always)]
    fn setup(ray: &Ray) -> SphereRay {
        SphereRay::of(TravRay::new(ray))
    }

    #[inline]
    fn setup_lane(p: &Packet8, l: usize) -> SphereRay {
        SphereRay::of(p.trav(l))
    }

    #[inline(always)]
    fn block_ids(b: &SphereBlock) -> &[u32; 4] {
        &b.ids
    }

    #[inline(always)]
    fn intersect_block<const EARLY_EXIT: bool>(
        r: &SphereRay,
        b: &SphereBlock,
        tmax: f32,
    ) -> BlockHits {
        let zero = f64x4::ZERO;
        let [dx, dy, dz] = r.d.map(f64x4::splat);
        let fx = f64x4::splat(r.o[0]) - f64x4::new(b.c[0]);
        let fy = f64x4::splat(r.o[1]) - f64x4::new(b.c[1]);
        let fz = f64x4::splat(r.o[2]) - f64x4::new(b.c[2]);
        let r2 = f64x4::new(b.r2);
        let a = f64x4::splat(r.a);
        let bb = fx * dx + fy * dy + fz * dz;
        let c = (fx * fx + fy * fy + fz * fz) - r2;
        let k = bb / a;
        let px = fx - k * dx;
        let py = fy - k * dy;
        let pz = fz - k * dz;
        let disc = r2 - (px * px + py * py + pz * pz);
        let valid = disc.simd_ge(zero)
            & a.simd_gt(zero)
            & a.simd_lt(f64x4::splat(f64::INFINITY))
            & r2.simd_gt(zero);
        let valid_bits = valid.to_bitmask();
        if valid_bits == 0 {
            return BlockHits::NONE;
        }
        let s = (a * disc).sqrt();
        let sb = bb.simd_lt(zero).select(-s, s);
        let q = -(bb + sb);
        let t1 = q / a;
        let t2 = q.simd_eq(zero).select(t1, c / q);
        let narrow = |v: f64x4| {
            let a = v.to_array();
            f32x4::new([a[0] as f32, a[1] as f32, a[2] as f32, a[3] as f32])
        };
        let (t1, t2) = (narrow(t1), narrow(t2));
        let (tmin, tmax) = (f32x4::splat(r.tmin), f32x4::splat(tmax));
        let ord = t1.simd_le(t2);
        let lo = ord.select(t1, t2);
        let hi = ord.select(t2, t1);
        let lo_ok = lo.simd_ge(tmin) & lo.simd_le(tmax);
        let hi_ok = hi.simd_ge(tmin) & hi.simd_le(tmax);
        let t = lo_ok.select(lo, hi) + f32x4::ZERO;
        let mask = valid_bits & ((lo_ok | hi_ok) & t.is_finite()).to_bitmask();
        let far = mask & !lo_ok.to_bitmask();
        BlockHits {
            mask,
            t: t.to_array(),
            nu: std::array::from_fn(|i| (far >> i & 1) as f32),
            nv: [0.0; 4],
            den: [1.0; 4],
        }
    }

    #[inline(always)]
    fn intersect8(
        p: &Packet8,
        b: &SphereBlock,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8) {
        let c = [b.c[0][i], b.c[1][i], b.c[2][i]];
        let (bits, t, far) = sphere8(c, b.r2[i], p.org, p.dir, p.tmin, tmax);
        let far = lane_mask(far) & f32x8::ONE;
        (bits & active, t, far, f32x8::ZERO)
    }
}

impl ShapeLeaf for SphereTest {
    type Prim = Sphere;

    fn bounds(p: &Sphere) -> Aabb {
        p.bounds()
    }

    fn make_block(prims: &[(Sphere, u32)]) -> SphereBlock {
        assert!(prims.len() <= 4, "a block holds at most 4 spheres");
        let mut b = SphereBlock {
            c: [[0.0; 4]; 3],
            r2: [0.0; 4],
            ids: [NO_PRIM; 4],
        };
        for (i, (s, id)) in prims.iter().enumerate() {
            for a in 0..3 {
                b.c[a][i] = s.center[a] as f64;
            }
            let r = s.radius as f64;
            b.r2[i] = r * r;
            b.ids[i] = *id;
        }
        b
    }

    fn block_prim(b: &SphereBlock, i: usize) -> Sphere {
        let c = Vec3::new(b.c[0][i] as f32, b.c[1][i] as f32, b.c[2][i] as f32);
        Sphere::new(c, b.r2[i].sqrt() as f32)
    }

    #[inline]
    fn intersect_prim(p: &Sphere, ray: &Ray, tmax: f32) -> Option<(f32, f32)> {
        p.intersect_t(ray, tmax)
            .map(|(t, far)| (t, far as u32 as f32))
    }

    #[inline]
    fn normal(p: &Sphere, ray: &Ray, h: &Hit) -> Vec3 {
        p.normal_at(ray, h.t, h.u != 0.0)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::math::rng::SplitMix64;

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray::new(Vec3::from(o), Vec3::from(d), 0.0, f32::INFINITY)
    }

    fn unit() -> Sphere {
        Sphere::new(Vec3::ZERO, 1.0)
    }

    fn near(a: Vec3, b: Vec3, eps: f32) -> bool {
        (a - b).abs().max_element() <= eps
    }

    #[test]
    fn hit_from_outside_known_t_and_normal() {
        let h = unit()
            .intersect(&ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 4.0);
        assert!(near(h.normal, Vec3::Z, 1e-7));
        // Off-centre: the chord at x = 0.6 meets z = ±0.8.
        let h = unit()
            .intersect(&ray([0.6, 0.0, 5.0], [0.0, 0.0, -1.0]), f32::INFINITY)
            .unwrap();
        assert!((h.t - 4.2).abs() < 1e-6, "{}", h.t);
        assert!(near(h.normal, Vec3::new(0.6, 0.0, 0.8), 1e-6));
        // Shifted centre.
        let s = Sphere::new(Vec3::new(1.0, 2.0, 3.0), 0.5);
        let h = s
            .intersect(&ray([1.0, -2.0, 3.0], [0.0, 1.0, 0.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 3.5);
        assert!(near(h.normal, -Vec3::Y, 1e-7));
        // Missing rays: beside, behind.
        assert!(
            unit()
                .intersect(&ray([1.5, 0.0, 5.0], [0.0, 0.0, -1.0]), f32::INFINITY)
                .is_none()
        );
        assert!(
            unit()
                .intersect(&ray([0.0, 0.0, 5.0], [0.0, 0.0, 1.0]), f32::INFINITY)
                .is_none()
        );
    }

    #[test]
    fn non_unit_direction_gives_t_in_units_of_dir() {
        let h = unit()
            .intersect(&ray([0.0, 0.0, 5.0], [0.0, 0.0, -4.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 1.0);
        assert!(near(h.normal, Vec3::Z, 1e-7));
        let h = unit()
            .intersect(&ray([-3.0, 0.0, 0.0], [0.25, 0.0, 0.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 8.0);
        assert!(near(h.normal, -Vec3::X, 1e-7));
    }

    #[test]
    fn inside_gives_far_root_with_outward_normal() {
        let h = unit()
            .intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 1.0);
        assert!(near(h.normal, Vec3::X, 1e-7));
        let h = unit()
            .intersect(&ray([0.5, 0.0, 0.0], [-2.0, 0.0, 0.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 0.75);
        assert!(near(h.normal, -Vec3::X, 1e-7));
    }

    #[test]
    fn origin_on_surface() {
        // Pointing inwards: t = 0 with tmin = 0, the far side once tmin > 0.
        let r = ray([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]);
        let h = unit().intersect(&r, f32::INFINITY).unwrap();
        assert_eq!(h.t, 0.0);
        assert!(h.t.is_sign_positive());
        assert!(near(h.normal, Vec3::X, 1e-7));
        let r2 = Ray { tmin: 1e-4, ..r };
        let h = unit().intersect(&r2, f32::INFINITY).unwrap();
        assert_eq!(h.t, 2.0);
        assert!(near(h.normal, -Vec3::X, 1e-7));
        // Pointing outwards: only t = 0, no hit once tmin > 0.
        let r = ray([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        let h = unit().intersect(&r, f32::INFINITY).unwrap();
        assert_eq!(h.t, 0.0);
        assert!(h.t.is_sign_positive());
        assert!(
            unit()
                .intersect(&Ray { tmin: 1e-4, ..r }, f32::INFINITY)
                .is_none()
        );
        // Tangent at the origin (q = 0, double root t = 0): no NaN.
        let r = ray([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let h = unit().intersect(&r, f32::INFINITY).unwrap();
        assert_eq!(h.t, 0.0);
        assert!(h.normal.is_finite());
    }

    #[test]
    fn tangent_and_degenerate() {
        // Exactly tangent: a double root.
        let h = unit()
            .intersect(&ray([1.0, 0.0, 5.0], [0.0, 0.0, -1.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 5.0);
        assert!(near(h.normal, Vec3::X, 1e-7));
        // Radius 0 is never hit; a zero direction never hits.
        let p = Sphere::new(Vec3::ZERO, 0.0);
        assert!(
            p.intersect(&ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]), f32::INFINITY)
                .is_none()
        );
        assert!(
            unit()
                .intersect(&ray([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]), f32::INFINITY)
                .is_none()
        );
        // Negative radius: same sphere.
        let h = Sphere::new(Vec3::ZERO, -1.0)
            .intersect(&ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 4.0);
        assert_eq!(
            Sphere::new(Vec3::ONE, -2.0).bounds(),
            Aabb::new(Vec3::splat(-1.0), Vec3::splat(3.0))
        );
    }

    #[test]
    fn tmin_tmax_clipping() {
        let r = ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]);
        // Roots 4 and 6, both ends inclusive.
        assert_eq!(unit().intersect(&r, 4.0).unwrap().t, 4.0);
        assert!(unit().intersect(&r, 3.999).is_none());
        let h = unit()
            .intersect(&Ray { tmin: 4.5, ..r }, f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 6.0);
        assert!(near(h.normal, -Vec3::Z, 1e-7));
        assert_eq!(
            unit().intersect(&Ray { tmin: 6.0, ..r }, 6.0).unwrap().t,
            6.0
        );
        assert!(unit().intersect(&Ray { tmin: 4.5, ..r }, 5.9).is_none());
        assert!(
            unit()
                .intersect(&Ray { tmin: 6.001, ..r }, f32::INFINITY)
                .is_none()
        );
    }

    /// The f64 reference: the same inputs, widened exactly, solved with the
    /// stable formula in f64 (29 more bits than the f32 code).
    fn reference(s: &Sphere, r: &Ray) -> Option<f64> {
        let o = r.org.as_dvec3();
        let d = r.dir.as_dvec3();
        let f = o - s.center.as_dvec3();
        let rr = (s.radius as f64).powi(2);
        let a = d.dot(d);
        let b = f.dot(d);
        let c = f.dot(f) - rr;
        let disc = rr - (f - d * (b / a)).length_squared();
        if disc < 0.0 {
            return None;
        }
        let q = -(b + b.signum() * (a * disc).sqrt());
        let (t1, t2) = (q / a, c / q);
        let (lo, hi) = (t1.min(t2), t1.max(t2));
        [lo, hi]
            .into_iter()
            .find(|&t| t >= r.tmin as f64 && t <= r.tmax as f64)
    }

    /// The textbook formula in f32 (`b² - a c` straight), to show that the
    /// precision cases below are ones it gets wrong.
    fn naive(s: &Sphere, r: &Ray) -> Option<f32> {
        let f = r.org - s.center;
        let (a, b, c) = (
            r.dir.dot(r.dir),
            f.dot(r.dir),
            f.dot(f) - s.radius * s.radius,
        );
        let disc = b * b - a * c;
        (disc >= 0.0).then(|| (-b - disc.sqrt()) / a)
    }

    /// Rays from the origin (so that `o - c` is exact in f32) towards points
    /// of the sphere's central disc within 0.8 r of the centre.
    fn precision_case(s: &Sphere, rng: &mut SplitMix64, unit_dir: bool) -> Ray {
        let (u, v) = loop {
            let (u, v) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
            if u * u + v * v <= 0.64 {
                break (u, v);
            }
        };
        let target = s.center + Vec3::new(u, v, 0.0) * s.radius;
        let d = if unit_dir { target.normalize() } else { target };
        Ray::new(Vec3::ZERO, d, 0.0, f32::INFINITY)
    }

    /// Relative error bound asserted for far and tiny spheres:
    /// `|t - t_ref| <= 4 eps |t_ref|` with `eps = f32::EPSILON` (about
    /// `4.8e-7`; observed worst about `1.2 eps`). The textbook `b² - a c'` in
    /// f32 misses or exceeds this bound on a large share of the same rays.
    const REL_BOUND: f64 = 4.0 * f32::EPSILON as f64;

    fn check_precision(s: Sphere, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        let mut worst = 0.0f64;
        let mut naive_bad = 0;
        for i in 0..2000 {
            let r = precision_case(&s, &mut rng, i % 2 == 0);
            let want = reference(&s, &r).expect("the reference hits");
            let got = s.intersect(&r, f32::INFINITY).expect("the f32 test hits");
            let err = ((got.t as f64 - want) / want).abs();
            worst = worst.max(err);
            assert!(
                err <= REL_BOUND,
                "rel err {err:e} > {REL_BOUND:e}: t {} want {want} ({r:?})",
                got.t
            );
            // The normal: closer than 0.25 in angle even far away, where the
            // offset of the ray from the centre is rounded to eps |o - c|.
            let p = r.org.as_dvec3() + r.dir.as_dvec3() * want - s.center.as_dvec3();
            assert!(
                got.normal.as_dvec3().dot(p.normalize()) > 0.97,
                "{:?} vs {p:?}",
                got.normal
            );
            assert!((got.normal.length() - 1.0).abs() < 1e-6);
            if naive(&s, &r).is_none_or(|t| ((t as f64 - want) / want).abs() > REL_BOUND) {
                naive_bad += 1;
            }
        }
        // The cases are hard ones: the naive discriminant fails on many.
        assert!(
            naive_bad > 100,
            "naive failed only {naive_bad} times (worst ours {worst:e})"
        );
    }

    #[test]
    fn far_sphere_matches_f64_reference() {
        check_precision(Sphere::new(Vec3::new(0.25, -0.5, 1.0e6), 1.0), 11);
        check_precision(Sphere::new(Vec3::new(-7.0e5, 3.0e5, 6.0e5), 1.0), 12);
    }

    #[test]
    fn tiny_sphere_matches_f64_reference() {
        check_precision(Sphere::new(Vec3::new(0.3, -0.2, 1.0), 1.0e-4), 13);
        check_precision(Sphere::new(Vec3::new(2.0, 1.5, -3.0), 1.0e-4), 14);
    }

    /// Random rays with edge cases mixed in: `±0` direction components,
    /// origins on the primitive's surface or inside it, non-unit directions,
    /// clipped, empty and infinite intervals. `surface` gives a point on the
    /// surface of the primitive under test, `inside` one inside it.
    pub(crate) fn random_rays(
        n: usize,
        seed: u64,
        surface: impl Fn(&mut SplitMix64) -> Vec3,
        inside: impl Fn(&mut SplitMix64) -> Vec3,
    ) -> Vec<Ray> {
        let mut rng = SplitMix64::new(seed);
        (0..n)
            .map(|_| {
                let mut d = Vec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                );
                for a in 0..3 {
                    match rng.below(8) {
                        0 => d[a] = 0.0,
                        1 => d[a] = -0.0,
                        _ => {}
                    }
                }
                if d == Vec3::ZERO {
                    d.x = 1.0;
                }
                d *= [1.0, 1.0, 0.01, 100.0][rng.below(4) as usize];
                let o = match rng.below(4) {
                    0 => surface(&mut rng),
                    1 => inside(&mut rng),
                    _ => Vec3::new(
                        rng.range(-4.0, 4.0),
                        rng.range(-4.0, 4.0),
                        rng.range(-4.0, 4.0),
                    ),
                };
                let (tmin, tmax) = match rng.below(6) {
                    0 => (0.0, f32::INFINITY),
                    1 => (rng.range(0.0, 2.0), rng.range(0.0, 8.0)),
                    2 => (0.0, rng.range(0.0, 3.0)),
                    3 => (rng.range(0.0, 1.0), f32::INFINITY),
                    4 => (1e-4, f32::INFINITY),
                    _ => (f32::NEG_INFINITY, f32::INFINITY),
                };
                Ray::new(o, d, tmin, tmax)
            })
            .collect()
    }

    /// Run the 8-wide form on `rays` in packets of 8 and compare it lane by
    /// lane with the scalar form: the same mask, `t` bit for bit, no NaN.
    pub(crate) fn check_lanes(
        rays: &[Ray],
        scalar: impl Fn(&Ray) -> Option<SurfaceHit>,
        wide: impl Fn([f32x8; 3], [f32x8; 3], f32x8, f32x8) -> (u32, f32x8),
    ) -> usize {
        let mut hits = 0;
        for chunk in rays.chunks(8) {
            let (o, d, tmin, tmax) = pack8(chunk);
            let (mask, t) = wide(o, d, tmin, tmax);
            let t = t.to_array();
            for (i, r) in chunk.iter().enumerate() {
                assert!(!t[i].is_nan(), "NaN in lane {i}: {r:?}");
                let s = scalar(r);
                if let Some(h) = s {
                    assert!(h.t.is_finite() && h.normal.is_finite(), "{h:?} {r:?}");
                    assert!((h.normal.length() - 1.0).abs() < 1e-5, "{h:?} {r:?}");
                    hits += 1;
                }
                assert_eq!(
                    mask >> i & 1 != 0,
                    s.is_some(),
                    "lane {i}: {r:?} scalar {s:?} t8 {}",
                    t[i]
                );
                match s {
                    Some(h) => assert_eq!(h.t.to_bits(), t[i].to_bits(), "lane {i}: {r:?}"),
                    None => assert_eq!(t[i], f32::INFINITY),
                }
            }
            // Padding lanes never hit.
            assert_eq!(mask >> chunk.len(), 0);
        }
        hits
    }

    #[test]
    fn wide_matches_scalar() {
        let s = Sphere::new(Vec3::new(0.5, -0.25, 1.0), 1.5);
        let surface = |rng: &mut SplitMix64| {
            let v = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            s.center + v.normalize_or(Vec3::X) * s.radius
        };
        let inside = |rng: &mut SplitMix64| {
            s.center
                + Vec3::new(
                    rng.range(-0.8, 0.8),
                    rng.range(-0.8, 0.8),
                    rng.range(-0.8, 0.8),
                )
        };
        let rays = random_rays(1003, 5, surface, inside);
        let hits = check_lanes(
            &rays,
            |r| s.intersect(r, r.tmax),
            |o, d, t0, t1| s.intersect8(o, d, t0, t1),
        );
        assert!(
            hits > 200 && hits < 900,
            "{hits} hits: the mix should have both"
        );
        // Exact cases through the 8-wide form too.
        let exact = [
            ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]),
            ray([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            ray([1.0, 0.0, 5.0], [0.0, -0.0, -1.0]),
            ray([0.0, 0.0, 0.0], [-0.0, 0.0, 1.0]),
        ];
        check_lanes(
            &exact,
            |r| unit().intersect(r, r.tmax),
            |o, d, t0, t1| unit().intersect8(o, d, t0, t1),
        );
        // Radius 0 and zero directions: no lane hits.
        let p = Sphere::new(Vec3::ZERO, 0.0);
        assert_eq!(
            check_lanes(
                &exact,
                |r| p.intersect(r, r.tmax),
                |o, d, t0, t1| p.intersect8(o, d, t0, t1)
            ),
            0
        );
        let zero = [ray([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]); 8];
        assert_eq!(
            check_lanes(
                &zero,
                |r| unit().intersect(r, r.tmax),
                |o, d, t0, t1| unit().intersect8(o, d, t0, t1)
            ),
            0
        );
    }

    /// The leaf tests' root flag and the normal computed from it for the
    /// final hit give [`Sphere::intersect`]'s `t` and normal bit for bit,
    /// scalar and 8 wide, on the mixed rays (inside, on the surface,
    /// clipped) and the precision cases; both roots occur.
    #[test]
    fn root_flag_and_final_normal_match_intersect() {
        let s = Sphere::new(Vec3::new(0.5, -0.25, 1.0), 1.5);
        let surface = |rng: &mut SplitMix64| {
            let v = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            s.center + v.normalize_or(Vec3::X) * s.radius
        };
        let inside = |rng: &mut SplitMix64| {
            s.center
                + Vec3::new(
                    rng.range(-0.8, 0.8),
                    rng.range(-0.8, 0.8),
                    rng.range(-0.8, 0.8),
                )
        };
        let mut cases = vec![(s, random_rays(2003, 9, surface, inside))];
        for p in [
            Sphere::new(Vec3::new(0.25, -0.5, 1.0e6), 1.0),
            Sphere::new(Vec3::new(0.3, -0.2, 1.0), 1.0e-4),
        ] {
            let mut rng = SplitMix64::new(4);
            cases.push((
                p,
                (0..256)
                    .map(|i| precision_case(&p, &mut rng, i % 2 == 0))
                    .collect(),
            ));
        }
        let (mut near, mut far) = (0, 0);
        for (sp, rays) in &cases {
            for chunk in rays.chunks(8) {
                let (o, d, t0, t1) = pack8(chunk);
                let (mask, t8, far8) = sp.intersect8_side(o, d, t0, t1);
                assert_eq!(far8 & !mask, 0);
                for (l, r) in chunk.iter().enumerate() {
                    let want = sp.intersect(r, r.tmax);
                    let got = sp.intersect_t(r, r.tmax);
                    assert_eq!(
                        want.map(|h| h.t.to_bits()),
                        got.map(|g| g.0.to_bits()),
                        "{r:?}"
                    );
                    let Some((t, flag)) = got else { continue };
                    assert_eq!(t.to_bits(), t8.to_array()[l].to_bits());
                    assert_eq!(far8 >> l & 1 != 0, flag, "{r:?}");
                    let n = sp.normal_at(r, t, flag);
                    let w = want.unwrap().normal;
                    assert_eq!(
                        n.to_array().map(f32::to_bits),
                        w.to_array().map(f32::to_bits),
                        "{r:?}"
                    );
                    if flag { far += 1 } else { near += 1 }
                }
                // Eight at a time, misses included (their lines may miss
                // too: the scalar way), bit for bit the scalar normal.
                let lane = |l: usize| &chunk[l % chunk.len()];
                let mut ts = [0f32; 8];
                let mut flags = 0u32;
                for (l, t) in ts.iter_mut().enumerate() {
                    let r = lane(l);
                    let (tl, fl) = sp.intersect_t(r, r.tmax).unwrap_or((1.5, l % 3 == 0));
                    *t = tl;
                    flags |= (fl as u32) << l;
                }
                let got = Sphere::normals8([sp; 8], std::array::from_fn(lane), ts, flags);
                for (l, g) in got.iter().enumerate() {
                    let w = sp.normal_at(lane(l), ts[l], flags >> l & 1 != 0);
                    assert_eq!(
                        g.to_array().map(f32::to_bits),
                        w.to_array().map(f32::to_bits),
                        "lane {l}: {:?}",
                        lane(l)
                    );
                }
            }
        }
        assert!(near > 100 && far > 100, "near {near} far {far}");
    }

    #[test]
    fn wide_matches_scalar_on_precision_cases() {
        for s in [
            Sphere::new(Vec3::new(0.25, -0.5, 1.0e6), 1.0),
            Sphere::new(Vec3::new(0.3, -0.2, 1.0), 1.0e-4),
        ] {
            let mut rng = SplitMix64::new(3);
            let rays: Vec<Ray> = (0..256)
                .map(|i| precision_case(&s, &mut rng, i % 2 == 0))
                .collect();
            let hits = check_lanes(
                &rays,
                |r| s.intersect(r, r.tmax),
                |o, d, t0, t1| s.intersect8(o, d, t0, t1),
            );
            assert_eq!(hits, 256);
        }
    }
}
