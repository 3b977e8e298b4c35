//! The renderer's analytic primitives as leaf tests of the wide BVH
//! (`SphereTest`, `BoxTest`): the block form (one ray against up to 4
//! primitives) and the packet form (8 rays against one primitive of a
//! block) held to the primitives' scalar tests bit for bit, on rays with
//! every edge case (zero and signed-zero direction components, origins on
//! and inside the primitives, non-unit directions, clipped, empty and
//! infinite intervals, NaN and infinite lanes, partial packets); and the
//! trees (`ShapeTree`) validated and traced, single rays and packets, against
//! brute force over every primitive.

use glam::Vec3;
use strahl::geometry::ShapeLeaf;
use strahl::geometry::aabox::{AaBox, BoxTest};
use strahl::geometry::leaf::NO_PRIM;
use strahl::geometry::sphere::{Sphere, SphereTest};
use strahl::math::packet::{LANES, Packet8};
use strahl::math::rng::SplitMix64;
use strahl::math::{Hit, Ray};
use strahl::render::tracer::ShapeTree;

/// Random rays around `[-4, 4]³` with the edge cases mixed in; `surface`
/// and `inside` give points on and inside the primitives under test.
fn rays(
    n: usize,
    seed: u64,
    surface: &dyn Fn(&mut SplitMix64) -> Vec3,
    inside: &dyn Fn(&mut SplitMix64) -> Vec3,
) -> Vec<Ray> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let mut d = rng.unit_vector();
            for a in 0..3 {
                match rng.below(8) {
                    0 => d[a] = 0.0,
                    1 => d[a] = -0.0,
                    _ => {}
                }
            }
            if d == Vec3::ZERO && rng.below(2) == 0 {
                d.x = -1.0;
            }
            d *= [1.0, 1.0, 0.01, 100.0][rng.below(4) as usize];
            let mut o = match rng.below(4) {
                0 => surface(&mut rng),
                1 => inside(&mut rng),
                _ => Vec3::new(
                    rng.range(-4.0, 4.0),
                    rng.range(-4.0, 4.0),
                    rng.range(-4.0, 4.0),
                ),
            };
            let (tmin, tmax) = match rng.below(7) {
                0 => (0.0, f32::INFINITY),
                1 => (rng.range(0.0, 2.0), rng.range(0.0, 8.0)),
                2 => (0.0, rng.range(0.0, 3.0)),
                3 => (rng.range(0.0, 1.0), f32::INFINITY),
                4 => (1e-4, f32::INFINITY),
                5 => (f32::NEG_INFINITY, f32::INFINITY),
                _ => (2.0, 1.0),
            };
            // Invalid lanes: NaN and infinite origins and directions.
            match rng.below(24) {
                0 => o.y = f32::NAN,
                1 => d.z = f32::INFINITY,
                2 => o.x = f32::NEG_INFINITY,
                3 => d.x = f32::NAN,
                _ => {}
            }
            Ray::new(o, d, tmin, tmax)
        })
        .collect()
}

fn spheres(n: usize, seed: u64) -> Vec<Sphere> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|i| {
            let c = Vec3::new(
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            );
            let r = match i % 9 {
                0 => 0.0,
                1 => -0.7,
                2 => 1e-4,
                _ => rng.range(0.1, 1.5),
            };
            Sphere::new(c, r)
        })
        .collect()
}

fn boxes(n: usize, seed: u64) -> Vec<AaBox> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|i| {
            let c = Vec3::new(
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            );
            let mut h = Vec3::new(
                rng.range(0.05, 1.2),
                rng.range(0.05, 1.2),
                rng.range(0.05, 1.2),
            );
            if i % 7 == 0 {
                h.y = 0.0; // a flat box
            }
            // Corners on a 1/8 grid, so that rays from grid points meet faces exactly.
            let q = |v: Vec3| (v * 8.0).round() / 8.0;
            AaBox::new(q(c - h), q(c + h))
        })
        .collect()
}

fn on_sphere(ps: &[Sphere]) -> impl Fn(&mut SplitMix64) -> Vec3 + '_ {
    move |rng| {
        let s = ps[rng.below(ps.len() as u64) as usize];
        s.center + rng.unit_vector() * s.radius.abs()
    }
}

fn in_sphere(ps: &[Sphere]) -> impl Fn(&mut SplitMix64) -> Vec3 + '_ {
    move |rng| {
        let s = ps[rng.below(ps.len() as u64) as usize];
        s.center + rng.unit_vector() * s.radius.abs() * rng.range(0.0, 0.9)
    }
}

fn on_box(ps: &[AaBox]) -> impl Fn(&mut SplitMix64) -> Vec3 + '_ {
    move |rng| {
        let b = ps[rng.below(ps.len() as u64) as usize];
        let mut p =
            b.min + (b.max - b.min) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let a = rng.below(3) as usize;
        p[a] = if rng.below(2) == 0 {
            b.min[a]
        } else {
            b.max[a]
        };
        p
    }
}

fn in_box(ps: &[AaBox]) -> impl Fn(&mut SplitMix64) -> Vec3 + '_ {
    move |rng| {
        let b = ps[rng.below(ps.len() as u64) as usize];
        (b.min + b.max) * 0.5
    }
}

/// The block and packet forms of leaf test `T` against its scalar test on
/// every ray, for blocks of 1 to 4 primitives; `packet_all_lanes`: the
/// packet form is also exact on invalid lanes (the sphere's; the box's
/// packet form is only called with valid lanes, as the kernels do).
/// Returns the hits seen.
fn blocks_match_scalar<T: ShapeLeaf>(
    prims: &[T::Prim],
    rays: &[Ray],
    packet_all_lanes: bool,
) -> usize {
    let mut hits = 0;
    for (k, chunk) in prims.chunks(4).enumerate() {
        // Blocks of 1 to 4 primitives.
        let chunk = &chunk[..chunk.len().min(1 + k % 4)];
        let tagged: Vec<(T::Prim, u32)> = chunk
            .iter()
            .enumerate()
            .map(|(i, p)| (*p, 100 + i as u32))
            .collect();
        let blk = T::make_block(&tagged);
        for (i, p) in chunk.iter().enumerate() {
            let one = T::make_block(&[(*p, 7)]);
            assert_eq!(T::block_prim(&blk, i), T::block_prim(&one, 0));
        }
        assert!(
            T::block_ids(&blk)[chunk.len()..]
                .iter()
                .all(|&id| id == NO_PRIM)
        );
        // One ray against the block.
        for r in rays {
            let r1 = T::setup(r);
            let h = T::intersect_block::<true>(&r1, &blk, r.tmax);
            let h2 = T::intersect_block::<false>(&r1, &blk, r.tmax);
            assert_eq!(h.mask, h2.mask, "{r:?}");
            assert_eq!(h.mask >> chunk.len(), 0, "padding lanes hit: {r:?}");
            let mut want: Option<(f32, u32, f32)> = None;
            for (i, p) in chunk.iter().enumerate() {
                let s = T::intersect_prim(p, r, r.tmax);
                assert_eq!(h.mask >> i & 1 != 0, s.is_some(), "lane {i}: {r:?} {p:?}");
                if let Some((t, u)) = s {
                    hits += 1;
                    assert!(t.is_finite(), "{r:?}");
                    assert_eq!(h.t[i].to_bits(), t.to_bits(), "lane {i}: {r:?} {p:?}");
                    assert_eq!(h.uv(i), (u, 0.0), "lane {i}: {r:?} {p:?}");
                    if want.is_none_or(|w| t < w.0) {
                        want = Some((t, 100 + i as u32, u));
                    }
                }
            }
            let got = T::closest_in_block::<false>(&r1, &blk, r.tmax);
            assert_eq!(
                got.map(|g| (g.0.to_bits(), g.1, g.2)),
                want.map(|w| (w.0.to_bits(), w.1, w.2)),
                "{r:?}"
            );
        }
        // Eight rays against each primitive of the block: partial packets of
        // 1 to 8 rays, all lanes and a subset active.
        let mut start = 0;
        let mut n = 1;
        while start < rays.len() {
            let rs = &rays[start..(start + n).min(rays.len())];
            let p = Packet8::new(rs);
            for active in [p.valid, p.valid & 0b1011_0101] {
                let active = if packet_all_lanes && active == p.valid {
                    (1u32 << rs.len()) - 1
                } else {
                    active
                };
                for (i, prim) in chunk.iter().enumerate() {
                    let (m, t, u, v) = T::intersect8(&p, &blk, i, p.tmax, active);
                    assert_eq!(m & !active, 0, "a lane outside the active ones");
                    for (l, r) in rs.iter().enumerate() {
                        if active >> l & 1 == 0 {
                            continue;
                        }
                        let s = T::intersect_prim(prim, r, r.tmax);
                        assert_eq!(m >> l & 1 != 0, s.is_some(), "lane {l}: {r:?} {prim:?}");
                        if let Some((ts, us)) = s {
                            assert_eq!(t.as_array()[l].to_bits(), ts.to_bits(), "{r:?}");
                            assert_eq!(u.as_array()[l], us, "{r:?}");
                            assert_eq!(v.as_array()[l], 0.0);
                        }
                    }
                }
            }
            start += rs.len();
            n = n % 8 + 1;
        }
    }
    hits
}

#[test]
fn sphere_blocks_and_packets_match_the_scalar_test() {
    let ps = spheres(40, 3);
    let rays = rays(1500, 5, &on_sphere(&ps), &in_sphere(&ps));
    let hits = blocks_match_scalar::<SphereTest>(&ps, &rays, true);
    assert!(hits > 500, "{hits} hits");
    // Far and tiny spheres, the precision cases of the scalar test.
    let far = [
        Sphere::new(Vec3::new(0.25, -0.5, 1.0e6), 1.0),
        Sphere::new(Vec3::new(0.3, -0.2, 1.0), 1.0e-4),
        Sphere::new(Vec3::new(-7.0e5, 3.0e5, 6.0e5), 1.0),
    ];
    let mut rng = SplitMix64::new(9);
    let aimed: Vec<Ray> = (0..600)
        .map(|i| {
            let s = far[i % 3];
            let target = s.center + rng.unit_vector() * s.radius * 0.8;
            Ray::new(Vec3::ZERO, target, 0.0, f32::INFINITY)
        })
        .collect();
    // Each sphere first in turn (the first block holds one sphere).
    for k in 0..3 {
        let mut rot = far;
        rot.rotate_left(k);
        let hits = blocks_match_scalar::<SphereTest>(&rot, &aimed, true);
        assert!(hits >= 200, "{hits} hits");
    }
}

#[test]
fn box_blocks_and_packets_match_the_scalar_test() {
    let ps = boxes(40, 4);
    let mut rays = rays(1500, 6, &on_box(&ps), &in_box(&ps));
    // Rays from grid points along the axes: exactly in face planes.
    let mut rng = SplitMix64::new(2);
    for _ in 0..300 {
        let o = Vec3::new(
            rng.below(48) as f32 / 8.0 - 3.0,
            rng.below(48) as f32 / 8.0 - 3.0,
            rng.below(48) as f32 / 8.0 - 3.0,
        );
        let mut d = Vec3::ZERO;
        d[rng.below(3) as usize] = if rng.below(2) == 0 { 1.0 } else { -1.0 };
        rays.push(Ray::new(o, d, 0.0, f32::INFINITY));
    }
    let hits = blocks_match_scalar::<BoxTest>(&ps, &rays, false);
    assert!(hits > 500, "{hits} hits");
}

/// The closest hit by testing every primitive in leaf order (ids from
/// `base`): the smallest `t`, of equal ones the lowest id.
fn brute<T: ShapeLeaf>(tree: &ShapeTree<T>, r: &Ray) -> Hit {
    let mut best = Hit::MISS;
    for (j, p) in tree.prims.iter().enumerate() {
        if let Some((t, u)) = T::intersect_prim(p, r, r.tmax)
            && t < best.t
        {
            best = Hit {
                t,
                prim: tree.base + j as u32,
                u,
                v: 0.0,
            };
        }
    }
    best
}

/// A generator of points (on or inside the primitives).
type Points<'a> = Box<dyn Fn(&mut SplitMix64) -> Vec3 + 'a>;

fn trees_match_brute_force<T: ShapeLeaf>(
    make: impl Fn(usize) -> Vec<T::Prim>,
    surface: for<'a> fn(&'a [T::Prim]) -> Points<'a>,
    inside: for<'a> fn(&'a [T::Prim]) -> Points<'a>,
) {
    let mut total = 0;
    for (k, n) in [0usize, 1, 3, 4, 5, 17, 49, 200].into_iter().enumerate() {
        let prims = make(n);
        let materials: Vec<u32> = (0..n as u32).collect();
        let base = 1000 * k as u32;
        let tree = ShapeTree::<T>::build(&prims, &materials, base);
        tree.validate().unwrap();
        // Leaf order is a permutation of the scene's, materials with it.
        let mut order: Vec<u32> = tree.materials.clone();
        for (j, &m) in tree.materials.iter().enumerate() {
            assert_eq!(tree.prims[j], prims[m as usize]);
        }
        order.sort_unstable();
        assert_eq!(order, materials);
        if n == 0 {
            let r = Ray::new(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY);
            assert!(!tree.trace1::<false>(&r).is_hit());
            continue;
        }
        // Valid rays with `tmin >= 0`, as the renderer traces: the wide BVH's
        // node test widens the far distance by Ize's factor, which is
        // conservative for `t >= 0` only (a hit behind the origin of a ray
        // with `tmin = -inf` may be culled).
        let all: Vec<Ray> = rays(1200, 40 + k as u64, &*surface(&prims), &*inside(&prims))
            .into_iter()
            .filter(|r| r.is_valid() && r.tmin >= 0.0)
            .collect();
        for r in &all {
            let want = brute(&tree, r);
            let got = tree.trace1::<false>(r);
            assert_eq!(
                (got.prim, got.t.to_bits(), got.u),
                (want.prim, want.t.to_bits(), want.u),
                "{n} prims: {r:?}"
            );
            let any = tree.trace1::<true>(r);
            assert_eq!(any.is_hit(), want.is_hit(), "{r:?}");
            if any.is_hit() {
                // Any hit is a true hit of that primitive.
                let p = &tree.prims[(any.prim - base) as usize];
                assert!(T::intersect_prim(p, r, r.tmax).is_some());
            }
            total += want.is_hit() as usize;
        }
        // Packets of 1 to 8 rays (partial), closest and any hit.
        let mut start = 0;
        let mut w = 1;
        while start < all.len() {
            let rs = &all[start..(start + w).min(all.len())];
            let p = Packet8::new(rs);
            let mut h = [Hit::MISS; LANES];
            tree.trace8::<false>(&p, &mut h);
            let mut o = [Hit::MISS; LANES];
            tree.trace8::<true>(&p, &mut o);
            for (l, r) in rs.iter().enumerate() {
                let want = tree.trace1::<false>(r);
                assert_eq!(
                    (h[l].prim, h[l].t.to_bits(), h[l].u),
                    (want.prim, want.t.to_bits(), want.u),
                    "{n} prims, lane {l}: {r:?}"
                );
                assert_eq!(o[l].is_hit(), want.is_hit(), "{r:?}");
            }
            for pad in &h[rs.len()..] {
                assert_eq!(*pad, Hit::MISS, "a padding lane was written");
            }
            start += rs.len();
            w = w % 8 + 1;
        }
    }
    assert!(total > 1000, "{total} hits");
}

#[test]
fn sphere_trees_match_brute_force() {
    trees_match_brute_force::<SphereTest>(
        |n| spheres(n, 11 + n as u64),
        |p| Box::new(on_sphere(p)),
        |p| Box::new(in_sphere(p)),
    );
}

#[test]
fn box_trees_match_brute_force() {
    trees_match_brute_force::<BoxTest>(
        |n| boxes(n, 12 + n as u64),
        |p| Box::new(on_box(p)),
        |p| Box::new(in_box(p)),
    );
}

/// The kernels keep a hit's `u` (the sphere's far-root flag) from the leaf
/// test to the final hit, and the normal computed from it is the scalar
/// test's: rays from inside the spheres hit the far root.
#[test]
fn the_final_normal_is_the_scalar_tests() {
    let ps = spheres(30, 21);
    let tree = ShapeTree::<SphereTest>::build(&ps, &vec![0; ps.len()], 0);
    let all = rays(2000, 22, &on_sphere(&ps), &in_sphere(&ps));
    let (mut near, mut far) = (0, 0);
    for r in all.iter().filter(|r| r.is_valid()) {
        let h = tree.trace1::<false>(r);
        if !h.is_hit() {
            continue;
        }
        let s = &tree.prims[h.prim as usize];
        let want = s.intersect(r, r.tmax).unwrap();
        assert_eq!(want.t.to_bits(), h.t.to_bits());
        let n = SphereTest::normal(s, r, &h);
        assert_eq!(
            n.to_array().map(f32::to_bits),
            want.normal.to_array().map(f32::to_bits),
            "{r:?}"
        );
        if h.u != 0.0 { far += 1 } else { near += 1 }
    }
    assert!(near > 100 && far > 100, "near {near} far {far}");
}
