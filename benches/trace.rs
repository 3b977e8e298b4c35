//! Trace throughput, in rays per second, on the four standard ray sets
//! (primary, shadow, diffuse, random) of `builtin:terrain` and, where
//! `../shared/meshes` has it, the Stanford bunny, at 256 x 256.
//!
//! - One group per ray set, `trace/<set>`: each kernel of [`KERNELS`] on one
//!   thread, looping over the rays (`first_hit` on the closest-hit sets,
//!   `any_hit` on the shadow set), so the kernel is measured and not rayon.
//!   Names: `trace/<set>/<kernel>/<mesh>`, e.g.
//!   `trace/primary/bvh4-watertight-single/terrain`.
//! - One group `trace/parallel`: [`Engine::trace_into`] on rayon's default
//!   pool, for each configuration of [`PARALLEL`]. Names:
//!   `trace/parallel/<set>/<accel>-<triangle>-rayon/<mesh>`.
//!
//! A new kernel (packet, stream) is one more entry in [`KERNELS`].

#[path = "support/mod.rs"]
mod support;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use strahl::accel::registry::Mode;
use strahl::accel::registry::{AccelKind, Engine, TriKind};
use strahl::accel::{BuildOptions, Bvh2, Bvh4};
use strahl::geometry::{Fast, TriangleMesh, Watertight};
use strahl::io::rays::Answer;
use strahl::io::raysets::{SET_NAMES, StandardSets};
use strahl::math::Hit;
use strahl::measure::bench::make_sets;
use strahl::measure::mesh::MeshSpec;
use strahl::trace::stream;
use strahl::trace::{Intersector, PacketWidth};
use support::{RunSet, single};
use wide::{f32x8, f32x16};

/// Pixels per side of the primary set (the other sets follow from it).
const RES: usize = 256;

/// A kernel under test: its name in the benchmark id, and how to make it
/// over a mesh from the mesh's binary BVH (built once with the default
/// options, binned SAH).
struct Kernel {
    name: &'static str,
    make: for<'a> fn(&'a TriangleMesh, &'a Bvh2) -> RunSet<'a>,
}

/// Every kernel benchmarked on every set, in report order.
const KERNELS: &[Kernel] = &[
    Kernel {
        name: "bvh4-fast-single",
        make: |mesh, bvh2| single(Bvh4::<Fast>::from_bvh2(bvh2, mesh)),
    },
    Kernel {
        name: "bvh4-watertight-single",
        make: |mesh, bvh2| single(Bvh4::<Watertight>::from_bvh2(bvh2, mesh)),
    },
    Kernel {
        name: "bvh2-watertight-single",
        make: |mesh, bvh2| single(bvh2.tracer::<Watertight>(mesh)),
    },
    Kernel {
        name: "bvh4-fast-packet",
        make: |mesh, bvh2| packets(Bvh4::<Fast>::from_bvh2(bvh2, mesh)),
    },
    Kernel {
        name: "bvh4-watertight-packet",
        make: |mesh, bvh2| packets(Bvh4::<Watertight>::from_bvh2(bvh2, mesh)),
    },
    Kernel {
        // the same packet kernel at 16 lanes
        name: "bvh4-fast-packet16",
        make: |mesh, bvh2| packets_of::<_, f32x16>(Bvh4::<Fast>::from_bvh2(bvh2, mesh)),
    },
    Kernel {
        name: "bvh4-watertight-packet16",
        make: |mesh, bvh2| packets_of::<_, f32x16>(Bvh4::<Watertight>::from_bvh2(bvh2, mesh)),
    },
    Kernel {
        // the kd-tree's packet kernel (leaf tests 8 lanes at a time)
        name: "kdtree-watertight-packet",
        make: |mesh, _| {
            packets(
                strahl::accel::kdtree::KdTree::<Watertight>::build(mesh, &Default::default())
                    .expect("the kd-tree of a valid mesh"),
            )
        },
    },
];

/// The packet kernel of `accel`: packets of 8 consecutive rays, on the
/// calling thread.
fn packets<'a, A: Intersector + 'a>(accel: A) -> RunSet<'a> {
    packets_of::<A, f32x8>(accel)
}

/// The packet kernel of `accel` at width `V` (8 or 16 consecutive rays).
fn packets_of<'a, A: Intersector + 'a, V: PacketWidth>(accel: A) -> RunSet<'a> {
    Box::new(move |set, ans| {
        let n = V::LANES;
        let mut h = [Hit::MISS; 16];
        for (k, chunk) in set.rays.chunks(n).enumerate() {
            let p = V::pack(chunk);
            let out_range = k * n..k * n + chunk.len();
            match ans {
                Answer::Hits(out) => {
                    V::trace::<A, false>(&accel, &p, &mut h[..n]);
                    out[out_range].copy_from_slice(&h[..chunk.len()]);
                }
                Answer::Occl(out) => {
                    V::trace::<A, true>(&accel, &p, &mut h[..n]);
                    for (o, x) in out[out_range].iter_mut().zip(&h) {
                        *o = x.is_hit();
                    }
                }
            }
        }
    })
}

/// The engine configurations traced in parallel with `Engine::trace_into`,
/// each in every mode (single, packet, stream).
const PARALLEL: &[(AccelKind, TriKind)] = &[(AccelKind::Bvh4, TriKind::Watertight)];

/// A mesh with its standard sets and its binary BVH.
struct Scene<'m> {
    spec: &'m MeshSpec,
    sets: StandardSets,
    bvh2: Bvh2,
    /// One engine per entry of [`PARALLEL`].
    engines: Vec<Engine<'m>>,
}

impl<'m> Scene<'m> {
    fn new(spec: &'m MeshSpec) -> strahl::Result<Self> {
        let opts = BuildOptions::default();
        let engines = PARALLEL
            .iter()
            .map(|&(accel, tri)| Engine::build(&spec.mesh, accel, tri, &opts))
            .collect::<strahl::Result<Vec<_>>>()?;
        let sets = {
            let e = Engine::build(&spec.mesh, AccelKind::Bvh4, TriKind::Watertight, &opts)?;
            make_sets(&e, &spec.view, RES)
        };
        // The 4-wide kernels are collapsed from a binary BVH built with the
        // engine's cost model for 4-triangle leaf blocks.
        let bvh2 = strahl::accel::build::build_mesh(
            &spec.mesh,
            &BuildOptions {
                block_size: 4,
                ..opts
            },
        )?;
        Ok(Scene {
            spec,
            sets,
            bvh2,
            engines,
        })
    }
}

fn trace(c: &mut Criterion) {
    let specs = support::meshes("trace");
    let scenes: Vec<Scene> = specs
        .iter()
        .filter_map(|spec| match Scene::new(spec) {
            Ok(s) => Some(s),
            Err(e) => {
                eprintln!("trace bench: skipping {}: {e}", spec.name);
                None
            }
        })
        .collect();
    let kernels: Vec<Vec<(&str, RunSet)>> = scenes
        .iter()
        .map(|s| {
            KERNELS
                .iter()
                .map(|k| (k.name, (k.make)(&s.spec.mesh, &s.bvh2)))
                .collect()
        })
        .collect();

    // -- single-threaded kernels, one group per ray set
    for set_name in SET_NAMES {
        let mut g = c.benchmark_group(format!("trace/{set_name}"));
        for (scene, kernels) in scenes.iter().zip(&kernels) {
            let Some(set) = scene.sets.get(set_name).filter(|s| !s.rays.is_empty()) else {
                continue;
            };
            g.throughput(Throughput::Elements(set.len() as u64));
            for (name, run) in kernels {
                let mut ans = Answer::empty_for(set);
                g.bench_function(BenchmarkId::new(*name, &scene.spec.name), |b| {
                    b.iter(|| {
                        run(black_box(set), &mut ans);
                        black_box(&mut ans);
                    })
                });
            }
        }
        g.finish();
    }

    // -- the engine on rayon's default pool
    let mut g = c.benchmark_group("trace/parallel");
    for scene in &scenes {
        for (set_name, set) in scene.sets.iter().filter(|(_, s)| !s.rays.is_empty()) {
            g.throughput(Throughput::Elements(set.len() as u64));
            for engine in &scene.engines {
                for &mode in Mode::ALL {
                    let id = format!(
                        "{set_name}/{}-{}-{}-rayon",
                        engine.accel.name(),
                        engine.tri().name(),
                        mode.name()
                    );
                    let mut ans = Answer::empty_for(set);
                    g.bench_function(BenchmarkId::new(id, &scene.spec.name), |b| {
                        b.iter(|| {
                            engine.trace_into(black_box(set), &mut ans, mode);
                            black_box(&mut ans);
                        })
                    });
                }
            }
        }
    }
    g.finish();

    // -- the stream's sort: keys and radix sort of one batch
    let mut g = c.benchmark_group("sort");
    for scene in &scenes {
        for (set_name, set) in scene
            .sets
            .iter()
            .filter(|(_, s)| s.rays.len() >= stream::BATCH)
        {
            let batch = &set.rays[..stream::BATCH];
            g.throughput(Throughput::Elements(batch.len() as u64));
            let mut arena = bumpalo::Bump::new();
            g.bench_function(
                BenchmarkId::new(format!("{set_name}/keys+radix"), &scene.spec.name),
                |b| {
                    b.iter(|| {
                        arena.reset();
                        let f = stream::KeyFrame::new(black_box(batch));
                        black_box(stream::sort_keys32(&arena, batch, &f).len());
                    })
                },
            );
            g.bench_function(
                BenchmarkId::new(format!("{set_name}/keys64+radix"), &scene.spec.name),
                |b| {
                    b.iter(|| {
                        arena.reset();
                        black_box(stream::sort_batch(&arena, black_box(batch)).len());
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = support::config();
    targets = trace
}
criterion_main!(benches);
