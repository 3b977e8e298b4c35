//! Packet and stream kernels give exactly the single-ray answers (bit for
//! bit: t, triangle, u, v), for every ray count, with NaN and infinite rays
//! mixed in, with masked-off lanes left untouched.

use crate::common;

use common::{SENTINEL, check_lanes, packet_rays, same};
use glam::Vec3;
use strahl::accel::bvh::Bvh;
use strahl::accel::bvh::KernelP;
use strahl::accel::registry::{AccelKind, Engine, Mode, TriKind};
use strahl::accel::{BuildOptions, Bvh4, Bvh8};
use strahl::geometry::PacketLeaf;
use strahl::geometry::procedural;
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight};
use strahl::math::packet::{Packet8, Packet16, SoaRays};
use strahl::math::simd::{W, Width};
use strahl::math::{Hit, Ray};
use strahl::measure::bench::make_sets;
use strahl::trace::stream::{self, StreamPolicy};
use strahl::trace::{Intersector, PacketWidth};

/// The packet kernels' rays ([`common::packet_rays`]).
fn rays_for(mesh: &TriangleMesh, n: usize, seed: u64) -> Vec<Ray> {
    packet_rays(mesh, n, seed)
}

fn check_bvh4<T: TriangleTest>(label: &str, mesh: &TriangleMesh, rays: &[Ray]) {
    let opts = BuildOptions {
        block_size: 4,
        ..Default::default()
    };
    check_wide(label, Bvh4::<T>::build(mesh, &opts).unwrap(), rays);
    check_wide(
        &format!("{label} bvh8"),
        Bvh8::<T>::build(mesh, &opts).unwrap(),
        rays,
    );
}

fn check_wide<T: TriangleTest, const N: usize>(label: &str, mut bvh: Bvh<T, N>, rays: &[Ray])
where
    W<N>: Width,
{
    let single: Vec<Hit> = rays.iter().map(|r| bvh.first_hit(r)).collect();
    let occl: Vec<bool> = rays.iter().map(|r| bvh.any_hit(r)).collect();
    // every packet kernel variant, every fallback threshold, packets of
    // every size 1..=8 at every offset pattern; and the same generic kernel
    // at 16 lanes, partial packets of many sizes
    check_packet_width::<wide::f32x8, T, N>(
        label,
        &mut bvh,
        rays,
        &single,
        &occl,
        &[1, 2, 3, 4, 5, 6, 7, 8],
    );
    check_packet_width::<wide::f32x16, T, N>(
        label,
        &mut bvh,
        rays,
        &single,
        &occl,
        &[1, 2, 7, 8, 9, 13, 15, 16],
    );
    // large packets (the `group` variant): groups of 4 packets, the last
    // ones partial or empty, of one octant or mixed
    bvh.kernelp = KernelP::Group;
    for width in [8, 5] {
        for (k, chunk) in rays.chunks(4 * width).enumerate() {
            let ps: [Packet8; 4] = std::array::from_fn(|g| {
                Packet8::new(
                    chunk
                        .get(g * width..chunk.len().min((g + 1) * width))
                        .unwrap_or(&[]),
                )
            });
            let mut h = [[SENTINEL; 8]; 4];
            bvh.trace_group::<false, 4>(&ps, &mut h, bvh.single_below);
            let mut o = [[SENTINEL; 8]; 4];
            bvh.trace_group::<true, 4>(&ps, &mut o, bvh.single_below);
            for g in 0..4 {
                let lo = (g * width).min(chunk.len());
                let hi = ((g + 1) * width).min(chunk.len());
                check_lanes(
                    &format!("{label} {} group width {width} packet {g}", T::NAME),
                    &chunk[lo..hi],
                    k * 4 * width + lo,
                    (&h[g], &o[g]),
                    (&single, &occl),
                );
            }
        }
    }
    bvh.kernelp = KernelP::Best;
    // the SoA form gives the same packets and answers, at both widths
    check_soa::<wide::f32x8, T, N>(label, &bvh, rays, &single, &occl);
    check_soa::<wide::f32x16, T, N>(label, &bvh, rays, &single, &occl);
    // streams with each policy, at every length 1..=29 and the whole set
    let mut lens: Vec<usize> = (1..=29).collect();
    lens.push(rays.len());
    for policy in [
        StreamPolicy::Auto,
        StreamPolicy::Sorted,
        StreamPolicy::Sorted64,
        StreamPolicy::Packets,
        StreamPolicy::Single,
    ] {
        for &n in &lens {
            let mut h = vec![Hit::MISS; n];
            stream::trace::<_, false, _>(&bvh, &rays[..n], &mut h, policy, |h| *h);
            let mut o = vec![false; n];
            stream::trace::<_, true, _>(&bvh, &rays[..n], &mut o, policy, |h| h.is_hit());
            for i in 0..n {
                assert!(
                    same(&h[i], &single[i]),
                    "{label} stream {policy:?} n {n}: ray {i}: {:?} vs {:?}",
                    h[i],
                    single[i]
                );
                assert_eq!(o[i], occl[i], "{label} stream {policy:?} any-hit ray {i}");
            }
        }
    }
    // the packet mode drivers (consecutive packets of 8 and of 16)
    let mut h = vec![Hit::MISS; rays.len()];
    stream::trace_packets::<_, wide::f32x8, false, _>(&bvh, rays, &mut h, |h| *h);
    assert!(
        h.iter().zip(&single).all(|(a, b)| same(a, b)),
        "{label}: packet driver"
    );
    let mut h = vec![Hit::MISS; rays.len()];
    stream::trace_packets::<_, wide::f32x16, false, _>(&bvh, rays, &mut h, |h| *h);
    assert!(
        h.iter().zip(&single).all(|(a, b)| same(a, b)),
        "{label}: packet16 driver"
    );
    let mut o = vec![false; rays.len()];
    stream::trace_packets::<_, wide::f32x16, true, _>(&bvh, rays, &mut o, |h| h.is_hit());
    assert_eq!(o, occl, "{label}: packet16 driver, occlusion");
}

/// The packet kernel at width `V` against single rays, for every kernel
/// variant, the fallback thresholds 0, 3 and `V::LANES`, and packets of
/// each of `widths` rays (masked lanes must stay untouched).
fn check_packet_width<V: PacketWidth, T: TriangleTest + PacketLeaf<V>, const N: usize>(
    label: &str,
    bvh: &mut Bvh<T, N>,
    rays: &[Ray],
    single: &[Hit],
    occl: &[bool],
    widths: &[usize],
) where
    W<N>: Width,
{
    let lanes = V::LANES;
    for (kp, single_below) in KernelP::ALL
        .iter()
        .flat_map(|&kp| [0, 3, lanes as u32].map(|s| (kp, s)))
    {
        bvh.kernelp = kp;
        for &width in widths {
            for (k, chunk) in rays.chunks(width).enumerate() {
                let p = V::pack(chunk);
                let mut h = [SENTINEL; 16];
                bvh.trace_p::<V, false>(&p, &mut h[..lanes], single_below);
                let mut o = [SENTINEL; 16];
                bvh.trace_p::<V, true>(&p, &mut o[..lanes], single_below);
                check_lanes(
                    &format!(
                        "{label} {} {lanes} lanes packet={} width {width} below {single_below}",
                        <T as TriangleTest>::NAME,
                        kp.name()
                    ),
                    chunk,
                    k * width,
                    (&h[..lanes], &o[..lanes]),
                    (single, occl),
                );
            }
        }
    }
    bvh.kernelp = KernelP::Best;
}

/// The rays in SoA form at width `V`: the same packets as packed from the
/// rays, and through the SoA packet driver the single-ray answers.
fn check_soa<V: PacketWidth, T: TriangleTest, const N: usize>(
    label: &str,
    bvh: &Bvh<T, N>,
    rays: &[Ray],
    single: &[Hit],
    occl: &[bool],
) where
    W<N>: Width,
{
    let lanes = V::LANES;
    let soa = SoaRays::<V>::new(rays);
    for (k, chunk) in rays.chunks(lanes).enumerate() {
        assert_eq!(
            format!("{:?}", soa.packet(k)),
            format!("{:?}", V::pack(chunk)),
            "{label}: SoA packet {k} ({lanes} lanes)"
        );
    }
    let mut h = vec![SENTINEL; rays.len()];
    stream::trace_packets_soa::<_, V, false, _>(bvh, &soa, &mut h, |h| *h);
    assert!(
        h.iter().zip(single).all(|(a, b)| same(a, b)),
        "{label}: SoA packet driver ({lanes} lanes)"
    );
    let mut o = vec![false; rays.len()];
    stream::trace_packets_soa::<_, V, true, _>(bvh, &soa, &mut o, |h| h.is_hit());
    assert_eq!(
        o, occl,
        "{label}: SoA packet driver, occlusion ({lanes} lanes)"
    );
}

fn check(label: &str, mesh: &TriangleMesh, n: usize) {
    let rays = rays_for(mesh, n, 99);
    check_bvh4::<Fast>(label, mesh, &rays);
    check_bvh4::<Watertight>(label, mesh, &rays);
    // coherent packets: a camera's rays, 8 of one octant and one watertight
    // axis permutation per packet (the packet kernels' uniform paths), and
    // rows straddling the axes (mixed octants)
    let b = mesh.bounds();
    let (c, d) = (b.center(), b.extent().length());
    // the second camera, off a corner, sees the mesh in one octant: its
    // groups of packets take the large-packet kernel
    let cam: Vec<Ray> = [Vec3::new(0.0, 0.0, 1.5), Vec3::new(1.2, 1.3, 1.5)]
        .iter()
        .flat_map(|&off| {
            let eye = c + off * d;
            (0..256).map(move |i| {
                let (x, y) = ((i % 16) as f32 / 7.5 - 1.0, (i / 16) as f32 / 7.5 - 1.0);
                let target = c + Vec3::new(x, y, 0.0) * (0.3 * d);
                Ray::new(eye, (target - eye).normalize(), 0.0, f32::INFINITY)
            })
        })
        .collect();
    check_bvh4::<Fast>(&format!("{label} camera"), mesh, &cam);
    check_bvh4::<Watertight>(&format!("{label} camera"), mesh, &cam);
}

/// Lane `l` of a packet set up from the packet's own setup is the lane's
/// ray set up afresh, field for field and bit for bit, bad lanes included.
#[test]
fn lane_setup_is_the_single_ray_setup() {
    let mesh = procedural::icosphere(2, 1.0);
    let rays = rays_for(&mesh, 400, 5);
    for chunk in rays.chunks(8) {
        let p = Packet8::new(chunk);
        for l in 0..chunk.len() {
            assert_eq!(
                format!("{:?}", Fast::setup_lane(&p, l)),
                format!("{:?}", Fast::setup(&chunk[l])),
                "fast lane {l} of {chunk:?}"
            );
            assert_eq!(
                format!("{:?}", Watertight::setup_lane(&p, l)),
                format!("{:?}", Watertight::setup(&chunk[l])),
                "watertight lane {l} of {chunk:?}"
            );
        }
    }
    // and in 16-lane packets, the partial last one included
    for chunk in rays.chunks(16) {
        let p = Packet16::new(chunk);
        for (l, ray) in chunk.iter().enumerate() {
            assert_eq!(
                format!("{:?}", Fast::setup_lane(&p, l)),
                format!("{:?}", Fast::setup(ray)),
                "fast lane {l} of a 16-lane packet"
            );
            assert_eq!(
                format!("{:?}", Watertight::setup_lane(&p, l)),
                format!("{:?}", Watertight::setup(ray)),
                "watertight lane {l} of a 16-lane packet"
            );
        }
    }
}

#[test]
fn icosphere() {
    check("icosphere", &procedural::icosphere(3, 1.0), 600);
}

#[test]
fn soup() {
    check("soup", &procedural::triangle_soup(2000, 3), 600);
}

#[test]
fn terrain() {
    check("terrain", &procedural::terrain(30, 2), 600);
}

#[test]
fn degenerate() {
    check("degenerate", &procedural::degenerate_mix(4), 600);
}

#[test]
fn quads() {
    check("quads", &procedural::quad_grid(8), 600);
}

#[test]
fn bad_rays_in_packets_do_not_change_other_lanes() {
    let mesh = procedural::icosphere(3, 1.0);
    let bvh = Bvh4::<Watertight>::build(&mesh, &BuildOptions::default()).unwrap();
    let good = Ray::new(
        Vec3::new(0.1, 0.2, 5.0),
        Vec3::new(0.0, 0.0, -1.0),
        0.0,
        f32::INFINITY,
    );
    let want = bvh.first_hit(&good);
    assert!(want.is_hit());
    let bad = [
        Ray::new(Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X, 0.0, f32::INFINITY),
        Ray::new(
            Vec3::ZERO,
            Vec3::new(0.0, f32::NAN, 0.0),
            0.0,
            f32::INFINITY,
        ),
        Ray::new(Vec3::ZERO, Vec3::ZERO, 0.0, f32::INFINITY),
        Ray::new(Vec3::splat(f32::INFINITY), Vec3::X, 0.0, f32::INFINITY),
        Ray::new(Vec3::ZERO, Vec3::X, f32::NAN, f32::INFINITY),
    ];
    for mix in 0..32u32 {
        let rays: Vec<Ray> = (0..8)
            .map(|l| {
                if mix >> (l % 5) & 1 == 1 {
                    bad[l % 5]
                } else {
                    good
                }
            })
            .collect();
        let mut h = vec![Hit::MISS; 8];
        stream::trace_packets::<_, wide::f32x8, false, _>(&bvh, &rays, &mut h, |h| *h);
        for (r, h) in rays.iter().zip(&h) {
            if r.is_valid() {
                assert!(same(h, &want));
            } else {
                assert!(!h.is_hit());
            }
        }
        // 16 lanes: the mix twice, the second half shifted
        let rays16: Vec<Ray> = (0..16).map(|l| rays[(l + l / 8 * 3) % 8]).collect();
        let mut h = vec![Hit::MISS; 16];
        stream::trace_packets::<_, wide::f32x16, false, _>(&bvh, &rays16, &mut h, |h| *h);
        for (r, h) in rays16.iter().zip(&h) {
            if r.is_valid() {
                assert!(same(h, &want));
            } else {
                assert!(!h.is_hit());
            }
        }
    }
}

#[test]
fn engine_modes_agree_on_bunny_sets() {
    let Some(spec) = common::bunny("packets") else {
        return;
    };
    for tri in [TriKind::Fast, TriKind::Watertight] {
        let e = Engine::build(&spec.mesh, AccelKind::Bvh4, tri, &BuildOptions::default()).unwrap();
        let sets = make_sets(&e, &spec.view, 160);
        for (name, set) in sets.iter() {
            let single = e.trace(set, Mode::Single);
            for mode in [Mode::Packet, Mode::Packet16, Mode::Stream] {
                let other = e.trace(set, mode);
                match (&single, &other) {
                    (strahl::io::rays::Answer::Hits(a), strahl::io::rays::Answer::Hits(b)) => {
                        for (i, (x, y)) in a.iter().zip(b).enumerate() {
                            assert!(
                                same(x, y),
                                "{name} {mode:?} {tri:?}: ray {i}: {x:?} vs {y:?}"
                            );
                        }
                    }
                    (a, b) => assert_eq!(a, b, "{name} {mode:?} {tri:?}"),
                }
            }
        }
    }
    common::ran("packets");
}

/// The binary BVH's packet kernel uses the block form of the triangle test,
/// so it gives exactly the 4-wide BVH's answers.
fn check_bvh2_packets<T: TriangleTest>(label: &str, mesh: &TriangleMesh, rays: &[Ray]) {
    let b2 = strahl::accel::build::build_mesh(mesh, &BuildOptions::default()).unwrap();
    let b4 = Bvh4::<T>::from_bvh2(&b2, mesh);
    let tracer = b2.tracer::<T>(mesh);
    for width in [1, 3, 8] {
        for (k, chunk) in rays.chunks(width).enumerate() {
            let p = Packet8::new(chunk);
            let mut h = [Hit::MISS; 8];
            tracer.trace8::<false>(&p, &mut h);
            let mut o = [Hit::MISS; 8];
            tracer.trace8::<true>(&p, &mut o);
            for (l, r) in chunk.iter().enumerate() {
                let want = b4.first_hit(r);
                assert!(
                    same(&h[l], &want),
                    "{label} bvh2 packet ray {}: {:?} vs {:?}",
                    k * width + l,
                    h[l],
                    want
                );
                assert_eq!(
                    o[l].is_hit(),
                    b4.any_hit(r),
                    "{label} bvh2 packet any-hit ray {}",
                    k * width + l
                );
            }
        }
    }
}

#[test]
fn bvh2_packets_match_bvh4_single() {
    for (label, mesh) in [
        ("icosphere", procedural::icosphere(3, 1.0)),
        ("soup", procedural::triangle_soup(2000, 3)),
        ("degenerate", procedural::degenerate_mix(4)),
    ] {
        let rays = rays_for(&mesh, 400, 5);
        check_bvh2_packets::<Fast>(label, &mesh, &rays);
        check_bvh2_packets::<Watertight>(label, &mesh, &rays);
    }
}

/// The stream's `Auto` policy sends a diffuse set (origins of consecutive
/// rays close, directions spread) to the packet kernel and a random set
/// (origins scattered) to single rays: the origin spread measured per batch
/// lies on either side of the threshold, on a procedural mesh and (where
/// `../shared` is present) on the bunny.
#[test]
fn auto_policy_tells_diffuse_from_random_batches() {
    let mut meshes = vec![(
        "terrain".to_string(),
        procedural::terrain(60, 3),
        strahl::io::raysets::View::default(),
    )];
    if let Some(spec) = common::bunny("packets") {
        meshes.push(("bunny".into(), spec.mesh.clone(), spec.view));
    }
    for (name, mesh, view) in &meshes {
        let e = Engine::build(
            mesh,
            AccelKind::Bvh4,
            TriKind::Fast,
            &BuildOptions::default(),
        )
        .unwrap();
        let sets = make_sets(&e, view, 256);
        for (set, set_name, close) in [
            (&sets.diffuse, "diffuse", true),
            (&sets.random, "random", false),
        ] {
            for batch in set.rays.chunks(stream::BATCH) {
                let s = stream::origin_spread(batch);
                println!("{name} {set_name}: origin spread {s:.3}");
                assert_eq!(
                    s < stream::ORIGINS_CLOSE_BELOW,
                    close,
                    "{name} {set_name}: origin spread {s}"
                );
            }
        }
    }
}

/// The wide nodes' slot order (largest box first, the default, or the
/// binary tree's order) changes the visiting order of the any-hit kernels
/// only: the same tree cost and, in every mode, the same answers.
#[test]
fn slot_order_changes_no_answer() {
    let mesh = procedural::triangle_soup(3000, 11);
    let rays = rays_for(&mesh, 2000, 13);
    let by_area = BuildOptions {
        block_size: 4,
        ..Default::default()
    };
    let by_index = BuildOptions {
        area_slots: false,
        ..by_area
    };
    let a = Bvh8::<Fast>::build(&mesh, &by_area).unwrap();
    let b = Bvh8::<Fast>::build(&mesh, &by_index).unwrap();
    assert_eq!(a.nodes.len(), b.nodes.len());
    assert_eq!(a.sah_cost(1.0, 1.0), b.sah_cost(1.0, 1.0));
    let moved = a
        .nodes
        .iter()
        .zip(&b.nodes)
        .filter(|(x, y)| x.child != y.child)
        .count();
    assert!(
        moved > a.nodes.len() / 4,
        "{moved} of {} nodes reordered",
        a.nodes.len()
    );
    for (i, r) in rays.iter().enumerate() {
        assert!(same(&a.first_hit(r), &b.first_hit(r)), "ray {i}");
        assert_eq!(a.any_hit(r), b.any_hit(r), "ray {i}");
    }
    for chunk in rays.chunks(16) {
        let p = Packet16::new(chunk);
        let (mut ha, mut hb) = ([SENTINEL; 16], [SENTINEL; 16]);
        a.trace16::<true>(&p, &mut ha, 3);
        b.trace16::<true>(&p, &mut hb, 3);
        for l in 0..chunk.len() {
            assert_eq!(ha[l].is_hit(), hb[l].is_hit());
        }
    }
}
