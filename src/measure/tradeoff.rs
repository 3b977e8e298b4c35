//! `strahl bench --tradeoffs DIR`: the tracer's knobs as (cost, quality)
//! pairs, written as CSV, JSON and a PNG scatter plot each.
//!
//! - **Triangle tests** (`triangle_tests.*`, `triangle_holes.csv`): the hole
//!   rate of the fast (Möller–Trumbore) and the watertight (Woop, Benthin,
//!   Wald 2013) test, the share of rays from inside a closed mesh that find
//!   no hit, against Mrays/s on the bench mesh's standard sets, per query
//!   mode. The closed meshes are icospheres (several subdivision levels) at
//!   the origin and translated by 1e4 to 1e7 along (1, 0.7, -0.4) (scaled
//!   so that an ulp at the offset is at most 1/64 of the radius, as in
//!   tests/suite/watertight.rs), with random rays from their inner half and rays
//!   aimed exactly at vertices and at points of shared edges; and, when
//!   present, the Stanford bunny, which has holes in its base: for it only
//!   rays aimed at vertices and edges away from its boundary count (a ray
//!   aimed at a point of the surface must hit it or something before it).
//! - **Builders** (`builders.*`): binned SAH with 8 to 64 bins, the exact
//!   SAH sweep, the two median splits and the SBVH (binned with spatial
//!   splits, `sbvh`): the SAH cost of the 4-wide BVH
//!   and Mrays/s (stream mode) against build time, on the bench mesh.
//!
//! Throughput is measured as `strahl bench` does: interleaved passes after a
//! warm-up, the median per set; "all" is the sets' rays over the sum of
//! their medians.

use crate::accel::registry::{AccelKind, Engine, Mode, TriKind};
use crate::accel::{Algorithm, BuildOptions};
use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::geometry::procedural::icosphere;
use crate::io::raysets::SET_NAMES;
use crate::math::rng::SplitMix64;
use crate::math::{Hit, Ray};
use crate::measure::bench::{self, Contender};
use crate::measure::mesh::{MeshSpec, load_mesh};
use crate::measure::plot::{self, Panel, Series, csv_field};
use crate::measure::{Stats, Table};
use crate::trace::driver::with_threads;
use glam::Vec3;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The builders compared by default.
pub const BUILDERS: &[&str] = &[
    "binned8",
    "binned16",
    "binned32",
    "binned64",
    "sweep",
    "median-prim",
    "median-space",
    "sbvh",
];

/// A builder of the trade-off table by name: an [`Algorithm`] name, or
/// `sbvh` (binned SAH with spatial splits at Embree's budget, 0.2).
fn builder_options(name: &str) -> Option<BuildOptions> {
    if name == "sbvh" {
        return Some(BuildOptions {
            spatial: 0.2,
            ..Default::default()
        });
    }
    Algorithm::parse(name).map(|algorithm| BuildOptions {
        algorithm,
        ..Default::default()
    })
}

/// Where the bunny is looked for, relative to the working directory.
pub const BUNNY_PATHS: &[&str] = &[
    "../shared/meshes/stanford-bunny.obj",
    "shared/meshes/stanford-bunny.obj",
];

/// What to measure.
#[derive(Clone, Debug)]
pub struct TradeoffOptions {
    /// Resolution of the primary set (the others follow it).
    pub res: usize,
    /// Timed passes per set, after one warm-up.
    pub passes: usize,
    /// Worker threads.
    pub threads: usize,
    /// Only these sets (empty: all four).
    pub sets: Vec<String>,
    /// Only these modes (empty: every mode `bench` times by default).
    pub modes: Vec<Mode>,
    /// Icosphere subdivision levels of the closed meshes.
    pub icosphere_levels: Vec<u32>,
    /// Offsets of the closed meshes (0: at the origin).
    pub offsets: Vec<f32>,
    /// An open mesh measured by rays aimed at its surface (the bunny).
    pub bunny: Option<PathBuf>,
    /// The builders compared (names as `--builder` takes them).
    pub builders: Vec<String>,
    /// Seed of the random rays.
    pub seed: u64,
}

impl Default for TradeoffOptions {
    fn default() -> Self {
        TradeoffOptions {
            res: 512,
            passes: 5,
            threads: crate::trace::driver::default_threads(),
            sets: Vec::new(),
            modes: Vec::new(),
            icosphere_levels: vec![0, 2, 4, 6],
            offsets: vec![0.0, 1e4, 1e5, 1e6, 1e7],
            bunny: BUNNY_PATHS.iter().map(PathBuf::from).find(|p| p.is_file()),
            builders: BUILDERS.iter().map(|s| s.to_string()).collect(),
            seed: 7,
        }
    }
}

/// One closed (or open, aimed-at) mesh with its rays.
pub struct HoleCase {
    /// The case's name in tables.
    pub label: String,
    /// The mesh.
    pub mesh: TriangleMesh,
    /// How far it was moved from the origin.
    pub offset: f32,
    /// How much it was scaled (so an ulp at the offset stays small).
    pub scale: f32,
    /// Its rays.
    pub rays: Vec<Ray>,
    /// Whether each ray is aimed at a vertex or an edge (else random).
    pub aimed: Vec<bool>,
}

/// Misses of one case, one triangle test, one mode.
#[derive(Clone, Debug, Serialize)]
pub struct HoleRow {
    /// The case's label.
    pub case: String,
    /// Triangles in its mesh.
    pub triangles: usize,
    /// The mesh's offset from the origin.
    pub offset: f32,
    /// The mesh's scale.
    pub scale: f32,
    /// The triangle test.
    pub triangle: String,
    /// The query mode.
    pub mode: String,
    /// Rays traced.
    pub rays: usize,
    /// Rays that found no hit (closest or any).
    pub misses: usize,
    /// Of the rays, those aimed at a vertex or an edge.
    pub aimed_rays: usize,
    /// Of the misses, those of aimed rays.
    pub aimed_misses: usize,
    /// `misses / rays`.
    pub hole_rate: f64,
}

/// One triangle test in one mode: its holes against its speed.
#[derive(Clone, Debug, Serialize)]
pub struct TriRow {
    /// The triangle test.
    pub triangle: String,
    /// The query mode.
    pub mode: String,
    /// Rays traced, over all hole cases.
    pub rays: usize,
    /// Rays that found no hit.
    pub misses: usize,
    /// `misses / rays`.
    pub hole_rate: f64,
    /// Of the rays, those aimed at a vertex or an edge.
    pub aimed_rays: usize,
    /// Of the misses, those of aimed rays.
    pub aimed_misses: usize,
    /// `aimed_misses / aimed_rays`.
    pub aimed_hole_rate: f64,
    /// Over the measured sets.
    pub mrays_per_s: f64,
    /// Per set, in the order of `sets`.
    pub set_mrays_per_s: Vec<f64>,
}

/// One builder: cost against quality.
#[derive(Clone, Debug, Serialize)]
pub struct BuilderRow {
    /// The builder's name.
    pub builder: String,
    /// Median over the builds.
    pub build_ms: f64,
    /// Builds timed.
    pub builds: usize,
    /// The SAH cost of the 4-wide BVH.
    pub sah_cost: f32,
    /// Its nodes.
    pub nodes: usize,
    /// Its bytes per triangle.
    pub bytes_per_tri: f64,
    /// Mrays/s over the measured sets.
    pub mrays_per_s: f64,
    /// Per set, in the order of the report's `sets`.
    pub set_mrays_per_s: Vec<f64>,
}

/// The trade-offs measured, and the files written.
#[derive(Clone, Debug, Serialize)]
pub struct TradeoffReport {
    /// The bench mesh's name.
    pub mesh: String,
    /// Its triangles.
    pub triangles: usize,
    /// Worker threads.
    pub threads: usize,
    /// Primary set resolution.
    pub res: usize,
    /// Timed passes per set.
    pub passes: usize,
    /// The sets measured.
    pub sets: Vec<String>,
    /// Their rays.
    pub set_rays: Vec<usize>,
    /// The triangle tests, per mode.
    pub triangle_tests: Vec<TriRow>,
    /// The hole cases, per test and mode.
    pub holes: Vec<HoleRow>,
    /// The builders.
    pub builders: Vec<BuilderRow>,
    /// The mode the builders' structures are traced in.
    pub builder_mode: String,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// The distance from `x` to the next f32 up.
fn ulp(x: f32) -> f32 {
    let a = x.abs();
    f32::from_bits(a.to_bits() + 1) - a
}

/// Edges by their vertex pair, with the number of triangles using each.
fn edge_uses(mesh: &TriangleMesh) -> HashMap<(u32, u32), u32> {
    let mut m = HashMap::new();
    for t in &mesh.indices {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            *m.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    m
}

/// Rays aimed at vertices and points of edges shared by exactly two
/// triangles (and at vertices touching only such edges), from `origin()`:
/// the exact direction `p - o` and the same direction normalised.
fn aimed_rays(
    mesh: &TriangleMesh,
    mut origin: impl FnMut(&mut SplitMix64) -> Vec3,
    vertices: usize,
    edges: usize,
    rng: &mut SplitMix64,
    rays: &mut Vec<Ray>,
    aimed: &mut Vec<bool>,
) {
    let uses = edge_uses(mesh);
    let mut on_boundary = vec![false; mesh.positions.len()];
    let mut interior: Vec<(u32, u32)> = Vec::new();
    for (&(a, b), &n) in &uses {
        if n == 2 {
            interior.push((a, b));
        } else {
            on_boundary[a as usize] = true;
            on_boundary[b as usize] = true;
        }
    }
    interior.sort_unstable();
    let mut used = vec![false; mesh.positions.len()];
    for t in &mesh.indices {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let good: Vec<usize> = (0..mesh.positions.len())
        .filter(|&i| used[i] && !on_boundary[i])
        .collect();
    let mut push = |o: Vec3, d: Vec3, rays: &mut Vec<Ray>| {
        if d != Vec3::ZERO && d.is_finite() {
            rays.push(Ray::new(o, d, 0.0, f32::INFINITY));
            aimed.push(true);
        }
    };
    if !good.is_empty() {
        let pick: Vec<usize> = if good.len() <= vertices {
            good.clone()
        } else {
            (0..vertices)
                .map(|_| good[rng.below(good.len() as u64) as usize])
                .collect()
        };
        for i in pick {
            let v = mesh.positions[i];
            let o = origin(rng);
            push(o, v - o, rays);
            push(o, (v - o).normalize(), rays);
        }
    }
    if !interior.is_empty() {
        for k in 0..edges {
            let (a, b) = interior[rng.below(interior.len() as u64) as usize];
            let (a, b) = (mesh.positions[a as usize], mesh.positions[b as usize]);
            let s = if k.is_multiple_of(2) {
                0.5
            } else {
                rng.next_f32()
            };
            let p = a + (b - a) * s;
            let o = origin(rng);
            push(o, p - o, rays);
            push(o, (p - o).normalize(), rays);
        }
    }
}

/// An icosphere of `level` subdivisions, radius 1 scaled and moved to
/// `offset` along (1, 0.7, -0.4), with rays from its inner half.
pub fn icosphere_case(level: u32, offset: f32, seed: u64) -> HoleCase {
    let scale = if offset == 0.0 {
        1.0
    } else {
        (64.0 * ulp(offset)).max(1.0)
    };
    let center = Vec3::new(1.0, 0.7, -0.4) * offset;
    let mut mesh = icosphere(level, 1.0);
    mesh.transform(scale, center);
    let mut rng = SplitMix64::new(seed ^ ((level as u64) << 32) ^ offset.to_bits() as u64);
    let inside =
        move |rng: &mut SplitMix64| center + rng.unit_vector() * (0.5 * scale * rng.next_f32());
    let (mut rays, mut aimed) = (Vec::new(), Vec::new());
    for _ in 0..1000 {
        let o = inside(&mut rng);
        rays.push(Ray::new(o, rng.unit_vector(), 0.0, f32::INFINITY));
        aimed.push(false);
    }
    // From the centre (exact directions to the vertices) and from random points.
    let mut k = 0u32;
    let origin = move |rng: &mut SplitMix64| {
        k += 1;
        if k.is_multiple_of(2) {
            center
        } else {
            inside(rng)
        }
    };
    aimed_rays(&mesh, origin, 1000, 1500, &mut rng, &mut rays, &mut aimed);
    HoleCase {
        label: format!(
            "icosphere{level} {}",
            if offset == 0.0 {
                "origin".to_string()
            } else {
                format!("+{offset:e}")
            }
        ),
        mesh,
        offset,
        scale,
        rays,
        aimed,
    }
}

/// An open mesh (the bunny): rays aimed at its vertices and shared edges
/// from points near the centroid of its vertices.
pub fn open_mesh_case(label: &str, mesh: TriangleMesh, seed: u64) -> HoleCase {
    let n = mesh.positions.len().max(1) as f32;
    let c = mesh.positions.iter().fold(Vec3::ZERO, |s, p| s + *p) / n;
    let r = mesh.bounds().extent().min_element() * 0.05;
    let mut rng = SplitMix64::new(seed);
    let (mut rays, mut aimed) = (Vec::new(), Vec::new());
    let origin = |rng: &mut SplitMix64| c + rng.unit_vector() * (r * rng.next_f32());
    aimed_rays(&mesh, origin, 3000, 3000, &mut rng, &mut rays, &mut aimed);
    HoleCase {
        label: label.to_string(),
        mesh,
        offset: 0.0,
        scale: 1.0,
        rays,
        aimed,
    }
}

fn count_misses(case: &HoleCase, e: &Engine, mode: Mode) -> (usize, usize) {
    let mut h = vec![Hit::MISS; case.rays.len()];
    e.first_hits_mode(&case.rays, &mut h, mode);
    let mut o = vec![false; case.rays.len()];
    e.any_hits_mode(&case.rays, &mut o, mode);
    let (mut all, mut aimed) = (0, 0);
    for i in 0..h.len() {
        if !h[i].is_hit() || !o[i] {
            all += 1;
            aimed += case.aimed[i] as usize;
        }
    }
    (all, aimed)
}

/// Mrays/s per set and over all, from interleaved timings.
fn speeds(
    cs: &[&Contender],
    sets: &[(&str, &crate::io::rays::RaySet)],
    passes: usize,
) -> Vec<(f64, Vec<f64>)> {
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); cs.len()];
    let mut secs = vec![0.0f64; cs.len()];
    let mut rays = 0usize;
    for (name, set) in sets {
        let r = bench::run_interleaved_refs(cs, name, set, passes);
        rays += set.len();
        for (i, (_, s)) in r.iter().enumerate() {
            let m = Stats::of(s).median;
            per[i].push(set.len() as f64 / m.max(1e-12) / 1e6);
            secs[i] += m;
        }
    }
    per.into_iter()
        .zip(secs)
        .map(|(p, s)| (rays as f64 / s.max(1e-12) / 1e6, p))
        .collect()
}

fn pct(x: f64) -> f64 {
    100.0 * x
}

/// Measure the trade-offs on `spec` and write them into `dir`.
pub fn run(spec: &MeshSpec, dir: &Path, o: &TradeoffOptions) -> Result<TradeoffReport> {
    plot::check_dir(dir)?;
    if o.passes == 0 || o.passes > 1000 {
        return Err(Error::invalid("passes must be in 1..=1000"));
    }
    if o.res == 0 || o.res > 16384 {
        return Err(Error::invalid(format!(
            "resolution {} is out of range 1..=16384",
            o.res
        )));
    }
    let mut algos = Vec::new();
    for b in &o.builders {
        let bo = builder_options(b).ok_or_else(|| {
            Error::invalid(format!(
                "unknown builder '{b}' (binnedN, sweep, median-prim, median-space, sbvh)"
            ))
        })?;
        algos.push((b.clone(), bo));
    }
    let set_names: Vec<&str> = SET_NAMES
        .iter()
        .copied()
        .filter(|s| o.sets.is_empty() || o.sets.iter().any(|x| x == s))
        .collect();
    if set_names.is_empty() {
        return Err(Error::invalid(
            "no ray set to measure (primary, shadow, diffuse, random)",
        ));
    }
    let modes: Vec<Mode> = if o.modes.is_empty() {
        // every mode the bench times by default (packet16 with AVX-512 only)
        Mode::ALL
            .iter()
            .copied()
            .filter(|&m| m != Mode::Packet16 || bench::packet16_by_default())
            .collect()
    } else {
        o.modes.clone()
    };
    let bunny = match &o.bunny {
        Some(p) => Some(crate::io::obj::load_obj_with_view(p)?.0),
        None => None,
    };
    let report = with_threads(o.threads, || -> Result<TradeoffReport> {
        // ---- triangle tests: holes
        let mut cases = Vec::new();
        for &l in &o.icosphere_levels {
            for &off in &o.offsets {
                cases.push(icosphere_case(l, off, o.seed));
            }
        }
        if let Some(m) = bunny {
            cases.push(open_mesh_case("stanford-bunny (aimed rays)", m, o.seed));
        }
        let tris = [TriKind::Fast, TriKind::Watertight];
        let mut holes = Vec::new();
        for c in &cases {
            for &t in &tris {
                let e = Engine::build(&c.mesh, AccelKind::Bvh4, t, &BuildOptions::default())?;
                for &m in &modes {
                    let (miss, aimed_miss) = count_misses(c, &e, m);
                    let aimed_rays = c.aimed.iter().filter(|a| **a).count();
                    holes.push(HoleRow {
                        case: c.label.clone(),
                        triangles: c.mesh.len(),
                        offset: c.offset,
                        scale: c.scale,
                        triangle: t.name().into(),
                        mode: m.name().into(),
                        rays: c.rays.len(),
                        misses: miss,
                        aimed_rays,
                        aimed_misses: aimed_miss,
                        hole_rate: miss as f64 / c.rays.len().max(1) as f64,
                    });
                }
            }
        }
        // ---- triangle tests: speed on the bench mesh
        let bo = BuildOptions::default();
        let engines: Vec<Engine> = tris
            .iter()
            .map(|&t| Engine::build(&spec.mesh, AccelKind::Bvh4, t, &bo))
            .collect::<Result<_>>()?;
        let sets = bench::make_sets(&engines[1], &spec.view, o.res);
        let chosen: Vec<(&str, &crate::io::rays::RaySet)> =
            sets.iter().filter(|(n, _)| set_names.contains(n)).collect();
        let mut cs = Vec::new();
        for e in &engines {
            for &m in &modes {
                cs.push(Contender::strahl(e, m.name())?);
            }
        }
        // ---- builders
        let builds = o.passes.clamp(1, 3);
        let mut bengines = Vec::new();
        let mut brows = Vec::new();
        for (name, bo) in &algos {
            let mut times = Vec::new();
            let mut last = None;
            for _ in 0..builds {
                let e = Engine::build(&spec.mesh, AccelKind::Bvh4, TriKind::Watertight, bo)?;
                times.push(e.info.build_secs());
                last = Some(e);
            }
            let e = last.expect("one build at least");
            brows.push(BuilderRow {
                builder: name.clone(),
                build_ms: Stats::of(&times).median * 1e3,
                builds,
                sah_cost: e.info.sah_cost,
                nodes: e.info.nodes,
                bytes_per_tri: e.info.bytes_per_tri(spec.mesh.len()),
                mrays_per_s: 0.0,
                set_mrays_per_s: Vec::new(),
            });
            bengines.push(e);
        }
        let bmode = Mode::Stream;
        let bcs: Vec<Contender> = bengines
            .iter()
            .map(|e| Contender::strahl(e, bmode.name()))
            .collect::<Result<_>>()?;
        // ---- one interleaved timing of every contender, so that load on
        // the machine falls on all of them alike
        let refs: Vec<&Contender> = cs.iter().chain(&bcs).collect();
        let sp = speeds(&refs, &chosen, o.passes);
        let mut tri_rows = Vec::new();
        for (k, c) in cs.iter().enumerate() {
            let hs: Vec<&HoleRow> = holes
                .iter()
                .filter(|h| h.triangle == c.triangle && h.mode == c.mode)
                .collect();
            let sum = |f: &dyn Fn(&HoleRow) -> usize| hs.iter().map(|h| f(h)).sum::<usize>();
            let (rays, misses) = (sum(&|h| h.rays), sum(&|h| h.misses));
            let (ar, am) = (sum(&|h| h.aimed_rays), sum(&|h| h.aimed_misses));
            tri_rows.push(TriRow {
                triangle: c.triangle.clone(),
                mode: c.mode.clone(),
                rays,
                misses,
                hole_rate: misses as f64 / rays.max(1) as f64,
                aimed_rays: ar,
                aimed_misses: am,
                aimed_hole_rate: am as f64 / ar.max(1) as f64,
                mrays_per_s: sp[k].0,
                set_mrays_per_s: sp[k].1.clone(),
            });
        }
        for (row, (all, per)) in brows.iter_mut().zip(sp[cs.len()..].iter().cloned()) {
            row.mrays_per_s = all;
            row.set_mrays_per_s = per;
        }
        Ok(TradeoffReport {
            mesh: spec.name.clone(),
            triangles: spec.mesh.len(),
            threads: rayon::current_num_threads(),
            res: o.res,
            passes: o.passes,
            sets: chosen.iter().map(|(n, _)| n.to_string()).collect(),
            set_rays: chosen.iter().map(|(_, s)| s.len()).collect(),
            triangle_tests: tri_rows,
            holes,
            builders: brows,
            builder_mode: bmode.name().into(),
            files: Vec::new(),
        })
    })??;
    write(report, dir)
}

fn write(mut rep: TradeoffReport, dir: &Path) -> Result<TradeoffReport> {
    let set_cols: String = rep
        .sets
        .iter()
        .map(|s| format!(",{s}_mrays_per_s"))
        .collect();
    let per = |v: &[f64]| -> String { v.iter().map(|x| format!(",{x:.3}")).collect() };
    let mut tri = format!(
        "triangle,mode,rays,misses,hole_rate,aimed_rays,aimed_misses,aimed_hole_rate,mrays_per_s{set_cols}\n"
    );
    for r in &rep.triangle_tests {
        tri.push_str(&format!(
            "{},{},{},{},{:.6e},{},{},{:.6e},{:.3}{}\n",
            r.triangle,
            r.mode,
            r.rays,
            r.misses,
            r.hole_rate,
            r.aimed_rays,
            r.aimed_misses,
            r.aimed_hole_rate,
            r.mrays_per_s,
            per(&r.set_mrays_per_s)
        ));
    }
    let mut holes = String::from(
        "case,triangles,offset,scale,triangle,mode,rays,misses,aimed_rays,aimed_misses,hole_rate\n",
    );
    for h in &rep.holes {
        holes.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{:.6e}\n",
            csv_field(&h.case),
            h.triangles,
            h.offset,
            h.scale,
            h.triangle,
            h.mode,
            h.rays,
            h.misses,
            h.aimed_rays,
            h.aimed_misses,
            h.hole_rate
        ));
    }
    let mut b =
        format!("builder,build_ms,builds,sah_cost,nodes,bytes_per_tri,mrays_per_s{set_cols}\n");
    for r in &rep.builders {
        b.push_str(&format!(
            "{},{:.3},{},{:.4},{},{:.2},{:.3}{}\n",
            r.builder,
            r.build_ms,
            r.builds,
            r.sah_cost,
            r.nodes,
            r.bytes_per_tri,
            r.mrays_per_s,
            per(&r.set_mrays_per_s)
        ));
    }
    // Plots.
    let head = format!(
        "{} ({} triangles), {} threads",
        rep.mesh, rep.triangles, rep.threads
    );
    let tri_series: Vec<Series> = ["fast", "watertight"]
        .iter()
        .map(|t| {
            let rows: Vec<&TriRow> = rep
                .triangle_tests
                .iter()
                .filter(|r| r.triangle == *t)
                .collect();
            Series {
                label: format!("{t} triangle test"),
                points: rows
                    .iter()
                    .map(|r| (r.mrays_per_s, pct(r.hole_rate)))
                    .collect(),
                line: false,
                point_labels: rows.iter().map(|r| r.mode.clone()).collect(),
                ..Default::default()
            }
        })
        .collect();
    let tri_png = plot::chart_png(
        &[Panel {
            title: format!("hole rate (rays from inside closed meshes) against speed: {head}"),
            x_desc: "Mrays/s (bvh4, standard sets)".into(),
            y_desc: "hole rate (% of rays missing)".into(),
            log_x: false,
            log_y: false,
            series: tri_series,
            legend: Some(plotters::prelude::SeriesLabelPosition::MiddleRight),
        }],
        1,
        1100,
        700,
    )?;
    let bseries = |f: &dyn Fn(&BuilderRow) -> f64| -> Vec<Series> {
        rep.builders
            .iter()
            .map(|r| Series {
                label: r.builder.clone(),
                points: vec![(r.build_ms, f(r))],
                line: false,
                point_labels: vec![r.builder.clone()],
                ..Default::default()
            })
            .collect()
    };
    let b_png = plot::chart_png(
        &[
            Panel {
                title: format!("SAH cost against build time: {head}"),
                x_desc: "build time (ms, bvh4)".into(),
                y_desc: "SAH cost (C_t = C_i = 1)".into(),
                log_x: true,
                log_y: false,
                series: bseries(&|r| r.sah_cost as f64),
                legend: None,
            },
            Panel {
                title: format!("Mrays/s ({}) against build time", rep.builder_mode),
                x_desc: "build time (ms, bvh4)".into(),
                y_desc: "Mrays/s (standard sets)".into(),
                log_x: true,
                log_y: false,
                series: bseries(&|r| r.mrays_per_s),
                legend: None,
            },
        ],
        2,
        1600,
        650,
    )?;
    let mut files: Vec<(String, Vec<u8>)> = vec![
        ("triangle_tests.csv".into(), tri.into_bytes()),
        ("triangle_holes.csv".into(), holes.into_bytes()),
        ("triangle_tests.png".into(), tri_png),
        ("builders.csv".into(), b.into_bytes()),
        ("builders.png".into(), b_png),
    ];
    rep.files = files
        .iter()
        .map(|f| dir.join(&f.0))
        .chain([dir.join("triangle_tests.json"), dir.join("builders.json")])
        .collect();
    let js = |v: serde_json::Value| -> Result<Vec<u8>> {
        serde_json::to_vec_pretty(&v).map_err(|e| Error::invalid(e.to_string()))
    };
    let common = serde_json::json!({
        "mesh": rep.mesh, "triangles": rep.triangles, "threads": rep.threads,
        "res": rep.res, "passes": rep.passes, "sets": rep.sets, "set_rays": rep.set_rays,
    });
    files.push((
        "triangle_tests.json".into(),
        js(serde_json::json!({
            "run": common, "triangle_tests": rep.triangle_tests, "holes": rep.holes,
        }))?,
    ));
    files.push((
        "builders.json".into(),
        js(serde_json::json!({
            "run": common, "mode": rep.builder_mode, "builders": rep.builders,
        }))?,
    ));
    plot::write_files(dir, &files)?;
    Ok(rep)
}

/// `strahl bench MESH --tradeoffs DIR`: measure, write, print a summary.
pub fn run_bench(mesh: &str, dir: &Path, o: &TradeoffOptions) -> Result<i32> {
    let spec = load_mesh(mesh)?;
    if o.bunny.is_none() {
        eprintln!(
            "note: no bunny at {}: closed icospheres only",
            BUNNY_PATHS.join(" or ")
        );
    }
    let rep = run(&spec, dir, o)?;
    println!(
        "strahl bench --tradeoffs: {} ({} triangles), {} threads, sets {} at {}",
        rep.mesh,
        rep.triangles,
        rep.threads,
        rep.sets.join(", "),
        rep.res
    );
    let mut t = Table::new(&[
        "triangle",
        "mode",
        "rays",
        "misses",
        "hole rate",
        "aimed misses",
        "Mrays/s",
    ]);
    for r in &rep.triangle_tests {
        t.row(vec![
            r.triangle.clone(),
            r.mode.clone(),
            r.rays.to_string(),
            r.misses.to_string(),
            format!("{:.4}%", pct(r.hole_rate)),
            format!("{} of {}", r.aimed_misses, r.aimed_rays),
            format!("{:.2}", r.mrays_per_s),
        ]);
    }
    println!("\n{}", t.markdown());
    let mut t = Table::new(&["builder", "build ms", "SAH", "nodes", "Mrays/s"]);
    for r in &rep.builders {
        t.row(vec![
            r.builder.clone(),
            format!("{:.1}", r.build_ms),
            format!("{:.3}", r.sah_cost),
            r.nodes.to_string(),
            format!("{:.2}", r.mrays_per_s),
        ]);
    }
    println!("{}", t.markdown());
    for p in &rep.files {
        println!("wrote {}", p.display());
    }
    Ok(0)
}
