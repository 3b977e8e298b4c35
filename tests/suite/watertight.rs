//! Watertightness: rays from inside closed meshes must all hit with the
//! watertight triangle test (Woop, Benthin, Wald 2013), in every accelerator
//! (every `AccelKind` the engine knows, the kd-tree, the uniform and the
//! two-level grid) and every mode (single rays, packets of 8, streams with
//! the automatic policy and always sorted); the fast test's miss rate on the
//! same rays is the figure that shows why the watertight one is the default.
//!
//! The closed meshes are icospheres (0, 2 and 4 subdivisions) and welded
//! boxes (1, 4 and 16 quads a side), at the origin, translated by 1e4 to 1e7
//! along (1, 0.7, -0.4), and scaled to 1e-6. A mesh far away is scaled so that
//! an ulp at its offset is at most 1/64 of its radius (radius 1 at 1e4 and
//! 1e5, 4 at 1e6, 64 at 1e7): its vertices are then rounded by the
//! translation, but it stays a closed surface around the ray origins, which
//! lie in the inner half of it.
//!
//! Rays: random origins and directions inside; rays aimed exactly at
//! vertices (the direction `v - o`, exact in f32 for a far mesh, so the
//! ray's line passes through the vertex, and the same direction normalised,
//! which misses the vertex by a rounding error), at points of shared edges
//! (the midpoint and a random point of the edge, both ways) and along the axes with `+0` and
//! `-0` components from the centre (through the face centres of the boxes,
//! which are vertices of the even tessellations).
//!
//! The Stanford bunny is not closed (holes in its base), so it is left out
//! here: a ray from its inside may leave through a hole.
//!
//! `cargo test --release --test watertight -- --nocapture` prints these
//! cases as rows of the robustness table (tests/suite/edges.rs prints the others;
//! the harness both use is tests/suite/common/robust.rs).

use crate::common;

use common::robust::{
    Row, Run, Visit, agree_rel, assert_rows, each_accel, pct, print_rows, trace_run, ulp,
};
use glam::Vec3;
use std::sync::OnceLock;
use strahl::geometry::procedural;
use strahl::geometry::{Fast, TriangleMesh, Watertight};
use strahl::math::rng::SplitMix64;
use strahl::math::{Hit, Ray};
use strahl::trace::brute::Brute;
use strahl::trace::{Intersector, driver};

// ------------------------------------------------------------ the cases

/// Where a closed mesh is put.
#[derive(Clone, Copy, Debug)]
struct Placement {
    label: &'static str,
    /// Added to every vertex, times (1, 0.7, -0.4).
    offset: f32,
    /// The radius of the mesh.
    scale: f32,
}

/// The offsets of the issue (1e4 to 1e7), the origin and the tiny scale.
fn placements() -> Vec<Placement> {
    let far = |label, offset: f32| Placement {
        label,
        offset,
        // An ulp at the offset is at most 1/64 of the radius.
        scale: (64.0 * ulp(offset)).max(1.0),
    };
    vec![
        Placement {
            label: "origin",
            offset: 0.0,
            scale: 1.0,
        },
        far("+1e4", 1e4),
        far("+1e5", 1e5),
        far("+1e6", 1e6),
        far("+1e7", 1e7),
        Placement {
            label: "x1e-6",
            offset: 0.0,
            scale: 1e-6,
        },
    ]
}

const OFFSET_DIR: Vec3 = Vec3::new(1.0, 0.7, -0.4);

/// The kinds of rays, for the fast test's figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RayKind {
    Random,
    Vertex,
    Edge,
    Axis,
}

/// A closed mesh, placed, with its interior rays.
struct ClosedCase {
    label: String,
    mesh: TriangleMesh,
    rays: Vec<Ray>,
    kinds: Vec<RayKind>,
}

/// Rays from the inner half of a closed mesh around `center` of radius `r`
/// (inradius at least 0.79 r): random ones, and ones aimed at vertices,
/// shared edges and along the axes.
fn interior_rays(mesh: &TriangleMesh, center: Vec3, r: f32, seed: u64) -> (Vec<Ray>, Vec<RayKind>) {
    let mut rng = SplitMix64::new(seed);
    let mut rays = Vec::new();
    let mut kinds = Vec::new();
    let mut push = |o: Vec3, d: Vec3, k: RayKind, rays: &mut Vec<Ray>| {
        if d != Vec3::ZERO && d.is_finite() {
            rays.push(Ray::new(o, d, 0.0, f32::INFINITY));
            kinds.push(k);
        }
    };
    let inside = |rng: &mut SplitMix64| center + rng.unit_vector() * (0.5 * r * rng.next_f32());
    for _ in 0..1000 {
        let o = inside(&mut rng);
        push(o, rng.unit_vector(), RayKind::Random, &mut rays);
    }
    // Vertices: from the centre (exact directions) and from random points.
    let nv = mesh.positions.len();
    let vs: Vec<usize> = if nv <= 300 {
        (0..nv).collect()
    } else {
        (0..300).map(|_| rng.below(nv as u64) as usize).collect()
    };
    for &i in &vs {
        let v = mesh.positions[i];
        push(center, v - center, RayKind::Vertex, &mut rays);
        let o = inside(&mut rng);
        push(o, v - o, RayKind::Vertex, &mut rays);
        // Normalised: the line misses the vertex by a rounding error.
        push(o, (v - o).normalize(), RayKind::Vertex, &mut rays);
    }
    // Shared edges: every edge of a closed mesh is shared by two triangles.
    let nt = mesh.len();
    for k in 0..400 {
        let t = mesh.triangle(rng.below(nt as u64) as usize);
        let e = rng.below(3) as usize;
        let (a, b) = (t[e], t[(e + 1) % 3]);
        let s = if k % 2 == 0 { 0.5 } else { rng.next_f32() };
        let p = a + (b - a) * s;
        let o = if k % 4 < 2 { center } else { inside(&mut rng) };
        push(o, p - o, RayKind::Edge, &mut rays);
        push(o, (p - o).normalize(), RayKind::Edge, &mut rays);
    }
    // Along the axes, with both signed zeros in the other components.
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            for zeros in [[0.0f32, 0.0], [-0.0, 0.0], [0.0, -0.0], [-0.0, -0.0]] {
                let mut d = Vec3::ZERO;
                d[axis] = sign;
                d[(axis + 1) % 3] = zeros[0];
                d[(axis + 2) % 3] = zeros[1];
                push(center, d, RayKind::Axis, &mut rays);
            }
        }
    }
    (rays, kinds)
}

/// A closed mesh (radius 1 around the origin) placed as `p`.
fn place(label: &str, mut mesh: TriangleMesh, p: Placement, seed: u64) -> ClosedCase {
    let offset = OFFSET_DIR * p.offset;
    mesh.transform(p.scale, offset);
    let (rays, kinds) = interior_rays(&mesh, offset, p.scale, seed);
    ClosedCase {
        label: format!("{label} {} (r = {})", p.label, p.scale),
        mesh,
        rays,
        kinds,
    }
}

/// What the watertight check found on one case.
#[derive(Clone, Debug, Default)]
struct WtFigures {
    rays: usize,
    /// `accel/mode` runs checked.
    runs: usize,
    /// Watertight misses (closest or any-hit) over every run, with examples.
    misses: usize,
    /// Closest hits that disagree with brute force.
    disagree: usize,
    failures: Vec<String>,
    /// Fast test: misses of the brute-force oracle, by ray kind `(misses, rays)`.
    fast_by_kind: [(usize, usize); 4],
    /// The fast test's worst run: misses and its name.
    fast_worst: (usize, String),
}

struct WtCheck<'a> {
    rays: &'a [Ray],
    want: &'a [Hit],
    fast: bool,
    f: WtFigures,
}

impl Visit for WtCheck<'_> {
    fn visit<A: Intersector>(&mut self, name: &str, a: &A, runs: &[Run]) {
        for &run in runs {
            let (h, o) = trace_run(a, self.rays, run);
            let mut miss = 0;
            for i in 0..self.rays.len() {
                if !h[i].is_hit() || !o[i] {
                    miss += 1;
                    if !self.fast && self.f.failures.len() < 6 {
                        self.f.failures.push(format!(
                            "{name}/{}: ray {i} {:?}: closest {:?}, any {}",
                            run.name(),
                            self.rays[i],
                            h[i],
                            o[i]
                        ));
                    }
                } else if !self.fast && !agree_rel(&h[i], &self.want[i]) {
                    self.f.disagree += 1;
                    if self.f.failures.len() < 6 {
                        self.f.failures.push(format!(
                            "{name}/{}: ray {i} {:?}: closest {:?}, brute force {:?}",
                            run.name(),
                            self.rays[i],
                            h[i],
                            self.want[i]
                        ));
                    }
                }
            }
            self.f.runs += 1;
            if self.fast {
                if miss > self.f.fast_worst.0 || self.f.fast_worst.1.is_empty() {
                    self.f.fast_worst = (miss, format!("{name}/{}", run.name()));
                }
            } else {
                self.f.misses += miss;
            }
        }
    }
}

/// Check one closed case in every accelerator and mode.
fn check_closed(c: &ClosedCase) -> WtFigures {
    let n = c.rays.len();
    let mut f = WtFigures {
        rays: n,
        ..Default::default()
    };
    // Brute force: the oracle, and the first accelerator checked.
    let brute = Brute::<Watertight>::new(&c.mesh);
    let (want, occl) = trace_run(&brute, &c.rays, Run::Single);
    for i in 0..n {
        if !want[i].is_hit() || !occl[i] {
            f.misses += 1;
            f.failures.push(format!(
                "brute/single: ray {i} {:?}: closest {:?}, any {}",
                c.rays[i], want[i], occl[i]
            ));
        }
    }
    f.runs += 1;
    let mut wt = WtCheck {
        rays: &c.rays,
        want: &want,
        fast: false,
        f,
    };
    if let Err(e) = each_accel::<Watertight, _>(&c.mesh, false, &mut wt) {
        wt.f.failures.push(e);
        wt.f.misses += 1;
    }
    let mut f = wt.f;
    // The fast test: the oracle by ray kind, and the worst accelerator run.
    let mut h = vec![Hit::MISS; n];
    driver::first_hits(&Brute::<Fast>::new(&c.mesh), &c.rays, &mut h);
    for (hit, k) in h.iter().zip(&c.kinds) {
        let slot = &mut f.fast_by_kind[*k as usize];
        slot.1 += 1;
        if !hit.is_hit() {
            slot.0 += 1;
        }
    }
    let mut fast = WtCheck {
        rays: &c.rays,
        want: &want,
        fast: true,
        f: WtFigures::default(),
    };
    if let Err(e) = each_accel::<Fast, _>(&c.mesh, false, &mut fast) {
        f.failures.push(e);
        f.misses += 1;
    }
    f.fast_worst = fast.f.fast_worst;
    f.runs += fast.f.runs + 1;
    f
}

/// One closed-mesh family at one placement: the cases (one per mesh), as a
/// table row.
fn family_row(family: &str, meshes: &[(String, TriangleMesh)], p: Placement) -> Row {
    let mut rays = 0;
    let mut runs = 0;
    let mut misses = 0;
    let mut disagree = 0;
    let mut by_kind = [(0usize, 0usize); 4];
    let mut worst = (0usize, String::new());
    let mut failures = Vec::new();
    for (i, (name, m)) in meshes.iter().enumerate() {
        let c = place(name, m.clone(), p, 17 + i as u64);
        let f = check_closed(&c);
        rays += f.rays;
        runs += f.runs;
        misses += f.misses;
        disagree += f.disagree;
        for (sum, k) in by_kind.iter_mut().zip(f.fast_by_kind) {
            sum.0 += k.0;
            sum.1 += k.1;
        }
        let share = |m: usize| m as f64 / f.rays.max(1) as f64;
        if worst.1.is_empty() || share(f.fast_worst.0) > share(worst.0) {
            worst = (f.fast_worst.0, format!("{} {name}", f.fast_worst.1));
        }
        failures.extend(f.failures.into_iter().map(|s| format!("{}: {s}", c.label)));
    }
    for fl in failures.iter().take(8) {
        eprintln!("watertight {family} {}: {fl}", p.label);
    }
    let fast_all: usize = by_kind.iter().map(|k| k.0).sum();
    let figure = format!(
        "{rays} rays, {runs} accel/mode runs: watertight {misses} misses, {disagree} disagree; \
         fast misses {} (random {}, vertex {}, edge {}, axis {})",
        pct(fast_all, rays),
        pct(by_kind[0].0, by_kind[0].1),
        pct(by_kind[1].0, by_kind[1].1),
        pct(by_kind[2].0, by_kind[2].1),
        pct(by_kind[3].0, by_kind[3].1),
    );
    Row::new(
        format!("1. watertight: {family} at {} (r = {})", p.label, p.scale),
        figure,
        "0 watertight misses, all agree with brute force",
        misses == 0 && disagree == 0 && failures.is_empty(),
    )
}

fn icospheres() -> Vec<(String, TriangleMesh)> {
    [0u32, 2, 4]
        .iter()
        .map(|&s| (format!("icosphere-{s}"), procedural::icosphere(s, 1.0)))
        .collect()
}

fn boxes() -> Vec<(String, TriangleMesh)> {
    [1u32, 4, 16]
        .iter()
        .map(|&s| {
            (
                format!("box-{s}"),
                procedural::box_mesh(Vec3::splat(-1.0), Vec3::splat(1.0), s),
            )
        })
        .collect()
}

/// The rows of one family at every placement (computed once per process).
fn family_rows(family: &'static str) -> &'static [Row] {
    static ICO: OnceLock<Vec<Row>> = OnceLock::new();
    static BOX: OnceLock<Vec<Row>> = OnceLock::new();
    type Meshes = fn() -> Vec<(String, TriangleMesh)>;
    let (cell, meshes): (&OnceLock<Vec<Row>>, Meshes) = match family {
        "icospheres" => (&ICO, icospheres),
        _ => (&BOX, boxes),
    };
    cell.get_or_init(|| {
        let meshes = meshes();
        placements()
            .into_iter()
            .map(|p| family_row(family, &meshes, p))
            .collect()
    })
}

#[test]
fn icospheres_are_watertight() {
    let rows = family_rows("icospheres");
    print_rows(rows);
    assert_rows(rows);
}

#[test]
fn boxes_are_watertight() {
    let rows = family_rows("boxes");
    print_rows(rows);
    assert_rows(rows);
}
