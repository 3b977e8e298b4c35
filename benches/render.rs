//! The renderer: whole renders of the scenes in scenes/ at 64 x 64 (in rays
//! per second), the distribution path against the Whitted path on a scene
//! that needs none of it, and the samplers themselves (in samples per
//! second).
//!
//! - `render/scene/<name>`: `card` (64 random samples: area light and
//!   lens), `distribution` (every effect), `whitted` (1 sample);
//! - `render/path/<whitted|distribution>`: scenes/whitted.toml at 4
//!   jittered samples through the specialised path and through the
//!   distribution path forced on (`general_distribution`): what the
//!   distribution machinery costs a scene that does not use it;
//! - `render/allocation/<uniform|variance>`: the card at 128 x 128, Sobol,
//!   12 spp in every pixel against 12 on average under variance allocation
//!   (the pilot, the allocation and the second pass);
//! - `render/sampler/<kind>`: 2D samples of 64 per pixel, pixel and lens
//!   dimensions; `render/poisson-bank/<spp>`: making the Poisson patterns;
//! - `render/sphere-normal/<scalar|8-wide>`: the final-hit normals of 4096
//!   sphere hits, `Sphere::normal_at` one at a time against
//!   `Sphere::normals8` (the surface records' two ways, the same bits);
//! - `render/srgb/<curve|table>`: the 8-bit sRGB value of 2^20 linear
//!   values in [0, 1], the curve (`powf`) against `film::srgb_byte`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;
use strahl::geometry::sphere::Sphere;
use strahl::math::Ray;
use strahl::render::film::{srgb_byte, srgb_encode};
use strahl::render::sampling::{Sampler, SamplerKind, dim};
use strahl::render::{self, RenderOptions};
use strahl::scene;
use strahl::scene::settings::Allocation;

fn load(name: &str) -> scene::Scene {
    scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenes/{name}.toml")))
        .expect("scene")
}

fn bench_scenes(c: &mut Criterion) {
    let mut g = c.benchmark_group("render/scene");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for name in ["card", "distribution", "whitted"] {
        let sc = load(name);
        let mut o = RenderOptions::of(&sc);
        let (w, h) = (64, 64 * sc.settings.height / sc.settings.width);
        (o.width, o.height) = (w, h.max(1));
        let accel = render::tracer::SceneAccel::build(&sc).unwrap();
        let rays = render::render_with(&sc, &accel, &o, &|_| {}, &|_| {})
            .unwrap()
            .stats
            .rays
            .total();
        g.throughput(Throughput::Elements(rays));
        g.bench_function(name, |b| {
            b.iter(|| black_box(render::render_with(&sc, &accel, &o, &|_| {}, &|_| {}).unwrap()))
        });
    }
    g.finish();
}

fn bench_paths(c: &mut Criterion) {
    let mut g = c.benchmark_group("render/path");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    let sc = load("whitted");
    let mut o = RenderOptions::of(&sc);
    (o.width, o.height, o.spp, o.sampler) = (64, 64, 4, SamplerKind::Jitter);
    let accel = render::tracer::SceneAccel::build(&sc).unwrap();
    for (name, general) in [("whitted", false), ("distribution", true)] {
        let opts = RenderOptions {
            general_distribution: general,
            ..o
        };
        g.bench_function(name, |b| {
            b.iter(|| black_box(render::render_with(&sc, &accel, &opts, &|_| {}, &|_| {}).unwrap()))
        });
    }
    g.finish();
}

fn bench_allocation(c: &mut Criterion) {
    let mut g = c.benchmark_group("render/allocation");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    let sc = load("card");
    let mut o = RenderOptions::of(&sc);
    (o.width, o.height, o.spp, o.sampler) = (128, 128, 12, SamplerKind::Sobol);
    let accel = render::tracer::SceneAccel::build(&sc).unwrap();
    for (name, allocation) in [
        ("uniform", Allocation::Uniform),
        ("variance", Allocation::Variance { pilot: 0 }),
    ] {
        let opts = RenderOptions { allocation, ..o };
        g.throughput(Throughput::Elements(128 * 128 * 12));
        g.bench_function(name, |b| {
            b.iter(|| black_box(render::render_with(&sc, &accel, &opts, &|_| {}, &|_| {}).unwrap()))
        });
    }
    g.finish();
}

fn bench_samplers(c: &mut Criterion) {
    let mut g = c.benchmark_group("render/sampler");
    let spp = 64u32;
    g.throughput(Throughput::Elements(2 * 16 * 16 * spp as u64));
    for kind in [
        SamplerKind::Grid,
        SamplerKind::Random,
        SamplerKind::Poisson,
        SamplerKind::Jitter,
        SamplerKind::Hammersley,
        SamplerKind::Sobol,
    ] {
        let s = Sampler::new(kind, spp, 1).unwrap();
        g.bench_function(BenchmarkId::from_parameter(kind.name()), |b| {
            b.iter(|| {
                let mut acc = glam::Vec2::ZERO;
                for py in 0..16 {
                    for px in 0..16 {
                        for i in 0..spp {
                            acc += s.get(px, py, i, dim::PIXEL) + s.get(px, py, i, dim::LENS);
                        }
                    }
                }
                black_box(acc)
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("render/poisson-bank");
    g.sample_size(10);
    for spp in [16u32, 256] {
        g.bench_function(BenchmarkId::from_parameter(spp), |b| {
            b.iter(|| black_box(Sampler::new(SamplerKind::Poisson, spp, 7).unwrap()))
        });
    }
    g.finish();
}

fn bench_surface(c: &mut Criterion) {
    // Rays from a ring around the sphere towards points near its centre:
    // every ray hits, near and far roots both (some start inside).
    let sp = Sphere::new(glam::Vec3::new(0.3, -0.2, 1.0), 1.5);
    let mut hits: Vec<(Ray, f32, bool)> = Vec::new();
    let mut k = 0u32;
    while hits.len() < 4096 {
        k += 1;
        let a = k as f32 * 0.618_034;
        let r = if k.is_multiple_of(5) { 0.5 } else { 4.0 };
        let org = sp.center + glam::Vec3::new(a.cos() * r, (a * 1.7).sin() * r, a.sin() * r);
        let to = sp.center + glam::Vec3::new((a * 3.1).sin(), (a * 2.3).cos(), 0.3) * 0.5;
        let ray = Ray::new(org, (to - org).normalize(), 0.0, f32::INFINITY);
        if let Some((t, far)) = sp.intersect_t(&ray, ray.tmax) {
            hits.push((ray, t, far));
        }
    }
    let mut g = c.benchmark_group("render/sphere-normal");
    g.throughput(Throughput::Elements(hits.len() as u64));
    g.bench_function("scalar", |b| {
        b.iter(|| {
            let mut acc = glam::Vec3::ZERO;
            for (ray, t, far) in &hits {
                acc += sp.normal_at(ray, *t, *far);
            }
            black_box(acc)
        })
    });
    g.bench_function("8-wide", |b| {
        b.iter(|| {
            let mut acc = glam::Vec3::ZERO;
            for c8 in hits.chunks_exact(8) {
                let mut far = 0u32;
                for (l, h) in c8.iter().enumerate() {
                    far |= (h.2 as u32) << l;
                }
                let n = Sphere::normals8(
                    [&sp; 8],
                    std::array::from_fn(|l| &c8[l].0),
                    std::array::from_fn(|l| c8[l].1),
                    far,
                );
                acc += n.iter().copied().sum::<glam::Vec3>();
            }
            black_box(acc)
        })
    });
    g.finish();
    let xs: Vec<f32> = (0..1u32 << 20)
        .map(|i| (i as f32 + 0.5) / (1u32 << 20) as f32)
        .collect();
    let mut g = c.benchmark_group("render/srgb");
    g.throughput(Throughput::Elements(xs.len() as u64));
    g.bench_function("curve", |b| {
        b.iter(|| {
            let mut acc = 0u32;
            for &x in &xs {
                acc += (srgb_encode(x) * 255.0 + 0.5) as u8 as u32;
            }
            black_box(acc)
        })
    });
    g.bench_function("table", |b| {
        b.iter(|| {
            let mut acc = 0u32;
            for &x in &xs {
                acc += srgb_byte(x) as u32;
            }
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(
    benches,
    bench_scenes,
    bench_paths,
    bench_allocation,
    bench_samplers,
    bench_surface
);
criterion_main!(benches);
