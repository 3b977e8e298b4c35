//! The fast binned builder (src/accel/build/refs.rs) against the first one:
//! every step ([`Steps`]) builds the first builder's tree (the same node
//! array; the same primitives in every leaf), on any thread count the same
//! layout, and the parallel collapse the sequential collapse's wide tree;
//! so the answers are the first builder's bit for bit. The meshes are big
//! enough for the parallel paths (binning and partition above
//! `PARALLEL_BIN_MIN`, tasks above 8192 primitives) and small enough to
//! take well under a second.

use crate::common;

use common::{check_against, oracle, same, test_rays};
use glam::Vec3;
use strahl::accel::build::{BuildPrim, PARALLEL_BIN_MIN, Steps, build, build_mesh};
use strahl::accel::validate::{validate_bvh2, validate_bvh4};
use strahl::accel::{Algorithm, BuildOptions, Bvh2, Bvh4, Bvh8};
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight, procedural};
use strahl::trace::Intersector;
use strahl::trace::driver::with_threads;

/// The meshes: a soup and a terrain past the parallel thresholds, one
/// triangle copied 12,000 times (every centroid the same: the index-median
/// splits, in parallel tasks), and a small icosphere (sequential only).
fn meshes() -> Vec<(&'static str, TriangleMesh)> {
    let copies = TriangleMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]; 12_000]);
    vec![
        ("soup", procedural::triangle_soup(24_000, 3)),
        ("terrain", procedural::terrain(90, 5)),
        ("copies", copies),
        ("icosphere", procedural::icosphere(3, 1.0)),
    ]
}

/// The options of the first builder's tree: fixed bins (the fast builder's
/// adaptive bins build another tree, checked on its own below).
fn opts(steps: Steps, bins: usize, block_size: usize) -> BuildOptions {
    BuildOptions {
        algorithm: Algorithm::Binned(bins),
        steps,
        block_size,
        adaptive_bins: false,
        ..Default::default()
    }
}

/// Each leaf's primitives, sorted: the tree as sets.
fn leaf_sets(b: &Bvh2) -> Vec<Vec<u32>> {
    b.nodes
        .iter()
        .filter(|n| n.is_leaf())
        .map(|n| {
            let mut v = b.prim_ids[n.first as usize..(n.first + n.count) as usize].to_vec();
            v.sort_unstable();
            v
        })
        .collect()
}

#[test]
fn every_step_builds_the_first_builders_tree() {
    let mut compared = 0;
    for (name, mesh) in meshes() {
        assert!(
            name == "icosphere" || mesh.len() > 2 * PARALLEL_BIN_MIN,
            "{name} is too small for the parallel paths"
        );
        for (bins, block_size) in [(32, 4), (8, 1)] {
            let legacy = build_mesh(&mesh, &opts(Steps::Legacy, bins, block_size)).unwrap();
            validate_bvh2(&legacy, &mesh).unwrap();
            for &steps in &Steps::ALL[1..] {
                let b = build_mesh(&mesh, &opts(steps, bins, block_size)).unwrap();
                validate_bvh2(&b, &mesh).unwrap_or_else(|e| panic!("{name} {steps}: {e}"));
                assert_eq!(
                    b.nodes, legacy.nodes,
                    "{name} {steps} binned{bins}: the nodes"
                );
                assert_eq!(
                    leaf_sets(&b),
                    leaf_sets(&legacy),
                    "{name} {steps} binned{bins}: the leaves' primitives"
                );
                // (The order within a leaf is not compared: the branch-free
                // partition puts the same sides in another order than the
                // first builder's two-ended swaps.)
                compared += 1;
            }
        }
    }
    eprintln!("{compared} trees equal to the first builder's");
}

#[test]
fn the_builder_over_boxes_builds_the_same_tree() {
    // `build` over boxes (the scene tracer's path) against the first builder.
    let mesh = procedural::triangle_soup(20_000, 8);
    let prims: Vec<BuildPrim> = (0..mesh.len())
        .map(|i| {
            let b = mesh.triangle_bounds(i);
            BuildPrim {
                bounds: b,
                centroid: b.center(),
                id: (i * 7 % mesh.len()) as u32,
            }
        })
        .collect();
    let a = build(prims.clone(), &opts(Steps::Legacy, 32, 1));
    let b = build(prims, &opts(Steps::Full, 32, 1));
    assert_eq!(a.nodes, b.nodes);
    assert_eq!(leaf_sets(&a), leaf_sets(&b));
}

#[test]
fn builds_are_the_same_on_one_and_two_threads() {
    for (name, mesh) in meshes() {
        for steps in [Steps::Parallel, Steps::InPlace, Steps::Full] {
            let o = opts(steps, 32, 4);
            let one = with_threads(1, || build_mesh(&mesh, &o).unwrap()).unwrap();
            let two = with_threads(2, || build_mesh(&mesh, &o).unwrap()).unwrap();
            assert_eq!(one.nodes, two.nodes, "{name} {steps}: nodes");
            assert_eq!(
                one.prim_ids, two.prim_ids,
                "{name} {steps}: primitive order"
            );
        }
        let o = opts(Steps::Full, 32, 4);
        let w1 = with_threads(1, || Bvh8::<Watertight>::build(&mesh, &o).unwrap()).unwrap();
        let w2 = with_threads(2, || Bvh8::<Watertight>::build(&mesh, &o).unwrap()).unwrap();
        assert_eq!(format!("{w1:?}"), format!("{w2:?}"), "{name}: bvh8");
    }
}

fn collapse_and_trace<T: TriangleTest + std::fmt::Debug>(name: &str, mesh: &TriangleMesh) {
    let o = opts(Steps::Full, 32, 4);
    let b2 = build_mesh(mesh, &o).unwrap();
    let par = Bvh4::<T>::from_bvh2(&b2, mesh);
    let seq = Bvh4::<T>::from_bvh2_sequential(&b2, mesh);
    validate_bvh4(&par, mesh).unwrap();
    assert_eq!(
        format!("{par:?}"),
        format!("{seq:?}"),
        "{name}: the collapses"
    );
    let p8 = Bvh8::<T>::from_bvh2(&b2, mesh);
    assert_eq!(
        format!("{p8:?}"),
        format!("{:?}", Bvh8::<T>::from_bvh2_sequential(&b2, mesh)),
        "{name}: the 8-wide collapses"
    );
    // The first builder's tree and collapse: the same answers, bit for bit.
    let legacy = Bvh4::<T>::build(mesh, &opts(Steps::Legacy, 32, 4)).unwrap();
    let rays = test_rays(mesh, 400, 21);
    for r in &rays {
        let (a, b) = (par.first_hit(r), legacy.first_hit(r));
        assert!(same(&a, &b), "{name}: {r:?}: {a:?} against {b:?}");
        assert_eq!(par.any_hit(r), legacy.any_hit(r), "{name}: {r:?}");
    }
}

#[test]
fn the_parallel_collapse_is_the_sequential_one() {
    for (name, mesh) in meshes() {
        collapse_and_trace::<Fast>(name, &mesh);
        collapse_and_trace::<Watertight>(name, &mesh);
    }
}

/// The adaptive bins (Embree's `min(32, 4 + 0.05 n)` per node, the
/// default): a new tree, so checked on its own: it passes `validate`, every
/// fast step builds it alike, on one and two threads the same layout, and
/// its wide BVHs agree with brute force ray by ray (its SAH cost against the
/// fixed bins' is printed).
#[test]
fn the_adaptive_bins_tree() {
    assert!(BuildOptions::default().adaptive_bins, "the default");
    for (name, mesh) in meshes() {
        let o = |steps| BuildOptions {
            adaptive_bins: true,
            ..opts(steps, 32, 4)
        };
        let full = build_mesh(&mesh, &o(Steps::Full)).unwrap();
        validate_bvh2(&full, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        for steps in [Steps::Merged, Steps::Parallel, Steps::InPlace] {
            let b = build_mesh(&mesh, &o(steps)).unwrap();
            assert_eq!(b.nodes, full.nodes, "{name} {steps}: the nodes");
            assert_eq!(
                leaf_sets(&b),
                leaf_sets(&full),
                "{name} {steps}: the leaves"
            );
        }
        for steps in [Steps::Parallel, Steps::Full] {
            let one = with_threads(1, || build_mesh(&mesh, &o(steps)).unwrap()).unwrap();
            let two = with_threads(2, || build_mesh(&mesh, &o(steps)).unwrap()).unwrap();
            assert_eq!(
                one.nodes, two.nodes,
                "{name} {steps}: nodes on 1 and 2 threads"
            );
            assert_eq!(
                one.prim_ids, two.prim_ids,
                "{name} {steps}: order on 1 and 2 threads"
            );
        }
        let fixed = build_mesh(&mesh, &opts(Steps::Full, 32, 4)).unwrap();
        let sah = |b: &Bvh2| Bvh4::<Fast>::from_bvh2(b, &mesh).sah_cost(1.0, 1.0);
        let (a, f) = (sah(&full), sah(&fixed));
        eprintln!("{name}: SAH {a:.3} adaptive, {f:.3} fixed bins");
        // Printed, not asserted: a measurement (lower on the scanned meshes,
        // higher on the random soup).
        assert!(a.is_finite() && a > 0.0, "{name}: SAH {a}");
        let rays = test_rays(&mesh, 300, 5);
        let b4 = Bvh4::<Fast>::from_bvh2(&full, &mesh);
        validate_bvh4(&b4, &mesh).unwrap();
        check_against(name, &b4, &rays, &oracle::<Fast>(&mesh, &rays));
        let b8 = Bvh8::<Watertight>::from_bvh2(&full, &mesh);
        validate_bvh4(&b8, &mesh).unwrap();
        check_against(name, &b8, &rays, &oracle::<Watertight>(&mesh, &rays));
    }
}

/// Embree's own SAH tree (`rtcBuildBVH`, medium, over strahl's boxes):
/// every primitive in exactly one leaf, every node's box contains its
/// children's and a leaf's its triangles' (`validate_bvh2`), leaves within
/// `max_leaf`, and its wide BVH agrees with brute force.
#[test]
fn embrees_own_tree_covers_every_primitive_once() {
    #[cfg(not(embree))]
    common::skip(
        "builder",
        "Embree is not built here (cfg(embree) unset): rtcBuildBVH's tree is not checked",
    );
    #[cfg(embree)]
    {
        use strahl::accel::build::prims_of_mesh;
        use strahl::embree::EmbreeBuilder;
        let eb = EmbreeBuilder::new(Some(2)).unwrap();
        let one = TriangleMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]);
        let mut all = meshes();
        all.push(("one triangle", one));
        for (name, mesh) in all {
            for max_leaf in [8, 1] {
                let o = BuildOptions {
                    max_leaf,
                    ..opts(Steps::Full, 32, 4)
                };
                let t = eb.build(&prims_of_mesh(&mesh), &o).unwrap();
                let b = &t.bvh2;
                validate_bvh2(b, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
                assert_eq!(b.prim_ids.len(), mesh.len(), "{name}");
                let biggest = b
                    .nodes
                    .iter()
                    .filter(|n| n.is_leaf())
                    .map(|n| n.count)
                    .max();
                assert!(
                    biggest.unwrap() as usize <= max_leaf.max(1) || name == "copies",
                    "{name}: a leaf of {biggest:?} with max_leaf {max_leaf}"
                );
                if max_leaf == 8 && mesh.len() > 1 {
                    let rays = test_rays(&mesh, 200, 9);
                    let b4 = Bvh4::<Watertight>::from_bvh2(b, &mesh);
                    validate_bvh4(&b4, &mesh).unwrap();
                    check_against(name, &b4, &rays, &oracle::<Watertight>(&mesh, &rays));
                }
            }
        }
        // No primitives: an empty tree.
        let t = eb.build(&[], &BuildOptions::default()).unwrap();
        assert!(t.bvh2.prim_ids.is_empty());
    }
}

/// The small-node sweep (`BuildOptions::small_sweep`): on small meshes the
/// root's cut is the cheapest of every cut between centroids sorted per
/// axis (costed as the builder costs cuts: block-granular counts, the
/// first axis and cut on a tie), found here by enumeration; and on the
/// larger meshes its trees validate, build alike on 1 and 2 threads and
/// agree with brute force.
#[test]
fn the_small_sweep_tree() {
    use strahl::math::Aabb;
    let o = |k: usize, steps| BuildOptions {
        adaptive_bins: true,
        small_sweep: k,
        max_leaf: 1,
        ..opts(steps, 32, 4)
    };
    for seed in 0..40u64 {
        let n = 2 + (seed as usize * 7) % 31;
        let mesh = procedural::triangle_soup(n, seed + 11);
        let b = build_mesh(&mesh, &o(32, Steps::Full)).unwrap();
        validate_bvh2(&b, &mesh).unwrap();
        // the expected cut, by enumeration
        let tri = |i: usize| {
            let [a, b, c] = mesh.triangle(i);
            Aabb::EMPTY.grow(a).grow(b).grow(c)
        };
        let all = (0..mesh.len()).fold(Aabb::EMPTY, |a, i| a.union(tri(i)));
        let blocks = |c: usize| c.div_ceil(4) as f32;
        let mut best: Option<(f32, Vec<u32>)> = None;
        for axis in 0..3 {
            let mut ids: Vec<u32> = (0..n as u32).collect();
            ids.sort_by(|&x, &y| {
                let (cx, cy) = (
                    tri(x as usize).center()[axis],
                    tri(y as usize).center()[axis],
                );
                cx.total_cmp(&cy).then(x.cmp(&y))
            });
            for k in 1..n {
                let l = ids[..k]
                    .iter()
                    .fold(Aabb::EMPTY, |a, &i| a.union(tri(i as usize)));
                let r = ids[k..]
                    .iter()
                    .fold(Aabb::EMPTY, |a, &i| a.union(tri(i as usize)));
                let cost = 1.0
                    + (l.half_area() * blocks(k) + r.half_area() * blocks(n - k))
                        / all.half_area().max(f32::MIN_POSITIVE);
                if best.as_ref().is_none_or(|b| cost < b.0) {
                    let mut left = ids[..k].to_vec();
                    left.sort_unstable();
                    best = Some((cost, left));
                }
            }
        }
        let (_, want) = best.unwrap();
        let root = &b.nodes[0];
        assert!(!root.is_leaf(), "n {n}: max_leaf 1 splits the root");
        let side = |c: usize| {
            let mut v = Vec::new();
            let mut stack = vec![c];
            while let Some(i) = stack.pop() {
                let nd = &b.nodes[i];
                if nd.is_leaf() {
                    v.extend_from_slice(
                        &b.prim_ids[nd.first as usize..(nd.first + nd.count) as usize],
                    );
                } else {
                    stack.extend([nd.first as usize, nd.first as usize + 1]);
                }
            }
            v.sort_unstable();
            v
        };
        let (l, r) = (side(root.first as usize), side(root.first as usize + 1));
        assert!(
            l == want || r == want,
            "seed {seed}, n {n}: root cut {l:?} | {r:?}, the cheapest sorted cut has {want:?} on one side"
        );
    }
    for (name, mesh) in meshes() {
        let o = |steps| BuildOptions {
            max_leaf: 8,
            ..o(32, steps)
        };
        let full = build_mesh(&mesh, &o(Steps::Full)).unwrap();
        validate_bvh2(&full, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        let one = with_threads(1, || build_mesh(&mesh, &o(Steps::Full)).unwrap()).unwrap();
        assert_eq!(one.nodes, full.nodes, "{name}: nodes on 1 and 2 threads");
        assert_eq!(
            one.prim_ids, full.prim_ids,
            "{name}: order on 1 and 2 threads"
        );
        let rays = test_rays(&mesh, 200, 9);
        let b8 = Bvh8::<Fast>::from_bvh2(&full, &mesh);
        validate_bvh4(&b8, &mesh).unwrap();
        check_against(name, &b8, &rays, &oracle::<Fast>(&mesh, &rays));
    }
}

/// Reinsertion (`BuildOptions::reinsert`): every tree validates, costs no
/// more than the top-down tree (less on meshes with room to gain), keeps the
/// leaves (the same primitive sets), builds alike on 1 and 2 threads, and
/// answers as brute force does through the wide BVH; an impossible round
/// count is an error.
#[test]
fn reinsertion_lowers_the_cost_and_keeps_the_answers() {
    let o = |rounds: u32| BuildOptions {
        adaptive_bins: true,
        reinsert: rounds,
        ..opts(Steps::Full, 32, 4)
    };
    let leaves = |b: &Bvh2| {
        let mut v: Vec<Vec<u32>> = b
            .nodes
            .iter()
            .filter(|n| n.is_leaf())
            .map(|n| {
                let mut l = b.prim_ids[n.first as usize..(n.first + n.count) as usize].to_vec();
                l.sort_unstable();
                l
            })
            .collect();
        v.sort();
        v
    };
    let mut gained = 0;
    for (name, mesh) in meshes() {
        let base = build_mesh(&mesh, &o(0)).unwrap();
        let opt = build_mesh(&mesh, &o(20)).unwrap();
        validate_bvh2(&opt, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (c0, c1) = (base.sah_cost(1.0, 1.0), opt.sah_cost(1.0, 1.0));
        let mut again = base.clone();
        let stats = strahl::accel::build::reinsert::optimize(&mut again, 20);
        assert_eq!(
            again.nodes, opt.nodes,
            "{name}: the option and the pass differ"
        );
        eprintln!("{name}: SAH {c0:.4} -> {c1:.4} with reinsertion ({stats:?})");
        assert!(c1 <= c0 * (1.0 + 1e-5), "{name}: {c0} -> {c1}");
        if c1 < c0 * 0.999 {
            gained += 1;
        }
        assert_eq!(leaves(&base), leaves(&opt), "{name}: the leaves changed");
        let one = with_threads(1, || build_mesh(&mesh, &o(20)).unwrap()).unwrap();
        assert_eq!(one.nodes, opt.nodes, "{name}: nodes on 1 and 2 threads");
        let rays = test_rays(&mesh, 200, 5);
        let b8 = Bvh8::<Fast>::from_bvh2(&opt, &mesh);
        validate_bvh4(&b8, &mesh).unwrap();
        check_against(name, &b8, &rays, &oracle::<Fast>(&mesh, &rays));
        let b4 = Bvh4::<Watertight>::from_bvh2(&opt, &mesh);
        check_against(name, &b4, &rays, &oracle::<Watertight>(&mesh, &rays));
    }
    assert!(gained > 0, "reinsertion gained on no mesh");
    // a soup: much to gain
    let soup = procedural::triangle_soup(3000, 3);
    let (c0, c1) = (
        build_mesh(&soup, &o(0)).unwrap().sah_cost(1.0, 1.0),
        build_mesh(&soup, &o(50)).unwrap().sah_cost(1.0, 1.0),
    );
    eprintln!("soup: SAH {c0:.4} -> {c1:.4}");
    assert!(c1 < c0 * 0.995, "soup: {c0} -> {c1}");
    let bad = BuildOptions {
        reinsert: strahl::accel::build::REINSERT_MAX + 1,
        ..o(0)
    };
    assert!(build_mesh(&soup, &bad).is_err());
}

/// Long thin triangles across the whole box, in every direction: the case
/// spatial splits are for (every object split's boxes overlap).
fn slivers(n: usize, seed: u64) -> TriangleMesh {
    let mut rng = strahl::math::rng::SplitMix64::new(seed);
    let mut positions = Vec::new();
    for _ in 0..n {
        let a = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 10.0;
        let b = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 10.0;
        let w = rng.unit_vector() * 0.05;
        positions.extend([a, b, a + w]);
    }
    let indices = (0..n as u32)
        .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
        .collect();
    TriangleMesh::new(positions, indices)
}

/// A room of a few large wall triangles with small spheres in it (a small
/// Sponza: the large triangles' boxes hold most of the room).
fn room() -> TriangleMesh {
    let mut m = procedural::box_mesh(Vec3::ZERO, Vec3::new(20.0, 10.0, 20.0), 1);
    let mut rng = strahl::math::rng::SplitMix64::new(4);
    for _ in 0..40 {
        let s = procedural::icosphere(2, 0.5);
        let c = Vec3::new(
            rng.next_f32() * 18.0 + 1.0,
            rng.next_f32() * 8.0 + 1.0,
            rng.next_f32() * 18.0 + 1.0,
        );
        let base = m.positions.len() as u32;
        m.positions.extend(s.positions.iter().map(|&p| p + c));
        m.indices
            .extend(s.indices.iter().map(|t| t.map(|k| k + base)));
    }
    // and a few long beams across it, diagonal in all three axes
    for i in 0..8 {
        let base = m.positions.len() as u32;
        let y = 0.5 + i as f32 * 0.5;
        m.positions.extend([
            Vec3::new(0.0, y, 0.0),
            Vec3::new(20.0, 10.0 - y, 20.0),
            Vec3::new(20.0, 10.1 - y, 20.0),
        ]);
        m.indices.push([base, base + 1, base + 2]);
    }
    m
}

#[test]
fn spatial_splits_lower_the_cost_and_keep_the_answers() {
    use strahl::accel::validate::{validate_bvh2_split, validate_bvh4_split};
    let o = |spatial: f32| BuildOptions {
        adaptive_bins: true,
        spatial,
        ..opts(Steps::Full, 32, 4)
    };
    let wide_sah =
        |b: &Bvh2, mesh: &TriangleMesh| Bvh4::<Fast>::from_bvh2(b, mesh).sah_cost(1.0, 1.0);
    let mut all = meshes();
    all.push(("slivers", slivers(3000, 11)));
    all.push(("room", room()));
    for (name, mesh) in all {
        let base = build_mesh(&mesh, &o(0.0)).unwrap();
        let sp = build_mesh(&mesh, &o(0.2)).unwrap();
        validate_bvh2_split(&sp, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        // the strict check sees the replicas where there are any
        let extra = sp.prim_ids.len() - mesh.len();
        assert!(
            extra <= (0.2 * mesh.len() as f64) as usize,
            "{name}: {extra} extra references over the budget"
        );
        assert_eq!(validate_bvh2(&sp, &mesh).is_ok(), extra == 0, "{name}");
        let (c0, c1) = (wide_sah(&base, &mesh), wide_sah(&sp, &mesh));
        eprintln!(
            "{name}: bvh4 SAH {c0:.4} -> {c1:.4} with spatial splits ({extra} extra references)"
        );
        if name == "room" || name == "soup" {
            assert!(c1 < 0.95 * c0, "{name}: {c0} -> {c1}");
            assert!(extra > 0, "{name}: no reference was split");
        }
        let one = with_threads(1, || build_mesh(&mesh, &o(0.2)).unwrap()).unwrap();
        assert_eq!(one.nodes, sp.nodes, "{name}: nodes on 1 and 2 threads");
        assert_eq!(
            one.prim_ids, sp.prim_ids,
            "{name}: leaves on 1 and 2 threads"
        );
        let rays = test_rays(&mesh, 400, 5);
        let b8 = Bvh8::<Fast>::from_bvh2(&sp, &mesh);
        validate_bvh4_split(&b8, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        check_against(name, &b8, &rays, &oracle::<Fast>(&mesh, &rays));
        let b4 = Bvh4::<Watertight>::from_bvh2(&sp, &mesh);
        validate_bvh4_split(&b4, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        check_against(name, &b4, &rays, &oracle::<Watertight>(&mesh, &rays));
        check_against(
            name,
            &sp.tracer::<Watertight>(&mesh),
            &rays,
            &oracle::<Watertight>(&mesh, &rays),
        );
        // a larger budget splits more, and reinsertion runs after it
        let more = build_mesh(
            &mesh,
            &BuildOptions {
                reinsert: 2,
                ..o(1.0)
            },
        )
        .unwrap();
        validate_bvh2_split(&more, &mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(more.prim_ids.len() >= sp.prim_ids.len(), "{name}");
    }
    // the options are checked
    for bad in [-0.1, 1.5, f32::NAN] {
        assert!(
            build_mesh(&slivers(10, 1), &o(bad)).is_err(),
            "spatial {bad}"
        );
    }
    let sweep = BuildOptions {
        algorithm: Algorithm::Sweep,
        ..o(0.2)
    };
    assert!(build_mesh(&slivers(10, 1), &sweep).is_err());
}

/// The coverage check fails a tree whose leaf boxes leave part of a split
/// triangle out (so the test above can fail).
#[test]
fn the_coverage_check_finds_a_cut_off_part() {
    use strahl::accel::validate::validate_bvh2_split;
    let mesh = slivers(500, 3);
    let o = BuildOptions {
        adaptive_bins: true,
        spatial: 0.5,
        ..opts(Steps::Full, 32, 4)
    };
    let mut b = build_mesh(&mesh, &o).unwrap();
    validate_bvh2_split(&b, &mesh).unwrap();
    // shrink a leaf that holds a split triangle: find one by counting
    let mut count = vec![0u32; mesh.len()];
    for &id in &b.prim_ids {
        count[id as usize] += 1;
    }
    let leaf = b
        .nodes
        .iter()
        .position(|n| {
            n.is_leaf()
                && b.prim_ids[n.first as usize..(n.first + n.count) as usize]
                    .iter()
                    .any(|&id| count[id as usize] > 1)
        })
        .expect("a leaf with a split triangle");
    let n = &mut b.nodes[leaf];
    let c = n.bounds().center();
    n.min = c.into();
    n.max = c.into();
    // its ancestors still hold the old box, so only the coverage can notice
    assert!(validate_bvh2_split(&b, &mesh).is_err());
}
