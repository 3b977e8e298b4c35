//! The robustness harness of tests/suite/edges.rs and tests/suite/watertight.rs: the
//! table [`Row`]s and their check, every accelerator built, validated and
//! visited ([`each_accel`]) in every mode ([`Run`]), and the relative
//! agreement rule ([`agree_rel`]).

use strahl::accel::BuildOptions;
use strahl::accel::bvh::Bvh;
use strahl::accel::bvh2::Bvh2Tracer;
use strahl::accel::grid::{Grid, Grid2, GridOptions};
use strahl::accel::kdtree::{KdOptions, KdTree};
use strahl::accel::registry::{AccelKind, Engine, TriKind};
use strahl::accel::validate::{validate_bvh2, validate_bvh4, validate_bvh4_split};
use strahl::geometry::{Fast, TriangleMesh, TriangleTest};
use strahl::math::{Hit, Ray};
use strahl::measure::Table;
use strahl::trace::stream::{self, StreamPolicy};
use strahl::trace::{Intersector, driver};

/// One line of the robustness table: the case, its measured figure, what
/// strahl promises, and whether the figure keeps the promise.
#[derive(Clone, Debug)]
pub struct Row {
    pub case: String,
    pub figure: String,
    pub promise: String,
    pub ok: bool,
}

impl Row {
    pub fn new(case: impl Into<String>, figure: impl Into<String>, promise: &str, ok: bool) -> Row {
        Row {
            case: case.into(),
            figure: figure.into(),
            promise: promise.to_string(),
            ok,
        }
    }
}

/// Fail with every broken row listed.
pub fn assert_rows(rows: &[Row]) {
    let bad: Vec<String> = rows
        .iter()
        .filter(|r| !r.ok)
        .map(|r| format!("{}: {} (promise: {})", r.case, r.figure, r.promise))
        .collect();
    assert!(bad.is_empty(), "broken promises:\n{}", bad.join("\n"));
}

/// How a ray set is traced: the engine's three modes, and the stream mode
/// with the sorted policy forced (the automatic policy traces incoherent
/// batches ray by ray, so sorting and cutting into packets would go untested).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Run {
    Single,
    Packet,
    Packet16,
    Stream,
    Sorted,
}

impl Run {
    pub const ALL: [Run; 5] = [
        Run::Single,
        Run::Packet,
        Run::Packet16,
        Run::Stream,
        Run::Sorted,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Run::Single => "single",
            Run::Packet => "packet",
            Run::Packet16 => "packet16",
            Run::Stream => "stream",
            Run::Sorted => "stream-sorted",
        }
    }
}

/// Closest hits and any-hit answers of `rays` through `a` in `run`.
pub fn trace_run<A: Intersector>(a: &A, rays: &[Ray], run: Run) -> (Vec<Hit>, Vec<bool>) {
    let mut h = vec![Hit::MISS; rays.len()];
    let mut o = vec![false; rays.len()];
    match run {
        Run::Single => {
            driver::first_hits(a, rays, &mut h);
            driver::any_hits(a, rays, &mut o);
        }
        Run::Packet => {
            stream::trace_packets::<_, wide::f32x8, false, _>(a, rays, &mut h, |x| *x);
            stream::trace_packets::<_, wide::f32x8, true, _>(a, rays, &mut o, |x| x.is_hit());
        }
        Run::Packet16 => {
            stream::trace_packets::<_, wide::f32x16, false, _>(a, rays, &mut h, |x| *x);
            stream::trace_packets::<_, wide::f32x16, true, _>(a, rays, &mut o, |x| x.is_hit());
        }
        Run::Stream | Run::Sorted => {
            let p = if run == Run::Stream {
                StreamPolicy::Auto
            } else {
                StreamPolicy::Sorted
            };
            stream::trace::<_, false, _>(a, rays, &mut h, p, |x| *x);
            stream::trace::<_, true, _>(a, rays, &mut o, p, |x| x.is_hit());
        }
    }
    (h, o)
}

/// Something done with every accelerator in turn.
pub trait Visit {
    fn visit<A: Intersector>(&mut self, name: &str, a: &A, runs: &[Run]);
}

/// The triangle test's engine name.
pub fn tri_kind<T: TriangleTest>() -> TriKind {
    if T::NAME == Fast::NAME {
        TriKind::Fast
    } else {
        TriKind::Watertight
    }
}

/// Validation of a built structure, where its type has one (autoref
/// specialisation: the impls for `Check<Bvh..>` and the others are picked
/// over the catch-all for `&Check<_>` on concrete types, inside
/// `strahl::dispatch!`; a structure the engine gains later is traced
/// unvalidated until an impl is added here).
pub struct Check<'a, A>(pub &'a A);

pub trait Validate {
    fn validate(&self, mesh: &TriangleMesh) -> Result<(), String>;
}

impl<T: TriangleTest, const N: usize> Validate for Check<'_, Bvh<T, N>> {
    fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        validate_bvh4(self.0, mesh)
    }
}

impl<T: TriangleTest> Validate for Check<'_, Bvh2Tracer<'_, T>> {
    fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        validate_bvh2(self.0.bvh, mesh)
    }
}

impl<T: TriangleTest> Validate for Check<'_, KdTree<T>> {
    fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        self.0.validate(mesh)
    }
}

impl<T: TriangleTest> Validate for Check<'_, Grid<T>> {
    fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        self.0.validate(mesh)
    }
}

impl<T: TriangleTest> Validate for Check<'_, Grid2<T>> {
    fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        self.0.validate(mesh)
    }
}

/// Validation of a tree with spatial splits (the wide BVHs; the others
/// cannot come from the engine's bvh8 build).
pub struct CheckSplit<'a, A>(pub &'a A);

impl<T: TriangleTest, const N: usize> Validate for CheckSplit<'_, Bvh<T, N>> {
    fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        validate_bvh4_split(self.0, mesh)
    }
}

impl<A> NoValidate for &CheckSplit<'_, A> {}

pub trait NoValidate {
    fn validate(&self, _mesh: &TriangleMesh) -> Result<(), String> {
        Ok(())
    }
}

impl<A> NoValidate for &Check<'_, A> {}

/// Build every accelerator over `mesh` for test `T`, validate it, and visit
/// it: every `AccelKind` of the engine (brute force only with `brute`, and
/// only in single-ray mode: its other modes trace the same single rays),
/// and the kd-tree and the grids built directly where the engine does not
/// offer them. New kinds of the engine are picked up by themselves; other
/// structures go at the end.
pub fn each_accel<T: TriangleTest, V: Visit>(
    mesh: &TriangleMesh,
    brute: bool,
    v: &mut V,
) -> Result<(), String> {
    let kinds = AccelKind::ALL;
    for &kind in kinds {
        if kind == AccelKind::Brute && !brute {
            continue;
        }
        let e = Engine::build(mesh, kind, tri_kind::<T>(), &BuildOptions::default())
            .map_err(|e| format!("{}: {e}", kind.name()))?;
        let runs: &[Run] = if kind == AccelKind::Brute {
            &[Run::Single]
        } else {
            &Run::ALL
        };
        strahl::dispatch!(e, |a| {
            // `&Check(a)`: the borrow picks the specialised impl (autoref)
            #[allow(clippy::needless_borrow)]
            (&Check(a))
                .validate(mesh)
                .map_err(|m| format!("{}: invalid structure: {m}", kind.name()))?;
            v.visit(kind.name(), a, runs)
        });
    }
    let offered = |name: &str| kinds.iter().any(|k| k.name() == name);
    if !offered("kdtree") {
        let kd =
            KdTree::<T>::build(mesh, &KdOptions::default()).map_err(|e| format!("kdtree: {e}"))?;
        kd.validate(mesh)
            .map_err(|m| format!("kdtree: invalid tree: {m}"))?;
        v.visit("kdtree", &kd, &Run::ALL);
    }
    if !offered("grid") {
        let g =
            Grid::<T>::build(mesh, &GridOptions::default()).map_err(|e| format!("grid: {e}"))?;
        g.validate(mesh)
            .map_err(|m| format!("grid: invalid grid: {m}"))?;
        v.visit("grid", &g, &Run::ALL);
    }
    if !offered("grid2") {
        let g2 =
            Grid2::<T>::build(mesh, &GridOptions::default()).map_err(|e| format!("grid2: {e}"))?;
        g2.validate(mesh)
            .map_err(|m| format!("grid2: invalid grid: {m}"))?;
        v.visit("grid2", &g2, &Run::ALL);
    }
    // The 8-wide BVH over the spatial-split tree (the SBVH, Embree's
    // replication budget): its leaf boxes cut triangles, so every case is
    // traced through boxes that hold only parts of them.
    let opts = BuildOptions {
        spatial: 0.2,
        ..Default::default()
    };
    let e = Engine::build(mesh, AccelKind::Bvh8, tri_kind::<T>(), &opts)
        .map_err(|e| format!("bvh8-sbvh: {e}"))?;
    strahl::dispatch!(e, |a| {
        #[allow(clippy::needless_borrow)]
        (&CheckSplit(a))
            .validate(mesh)
            .map_err(|m| format!("bvh8-sbvh: invalid structure: {m}"))?;
        v.visit("bvh8-sbvh", a, &Run::ALL)
    });
    // Structures outside the engine that land later: build, validate and
    // visit them here.
    Ok(())
}

/// The protocol's agreement rule ([`super::agree`]) with the `t` tolerance
/// relative (so that it means something on meshes scaled to 1e-6 too).
pub fn agree_rel(a: &Hit, b: &Hit) -> bool {
    (!a.is_hit() && !b.is_hit())
        || (a.is_hit()
            && b.is_hit()
            && (a.prim == b.prim || (a.t - b.t).abs() <= 1e-4 * a.t.abs().max(b.t.abs())))
}

/// The distance from `x` to the next f32 up.
pub fn ulp(x: f32) -> f32 {
    let a = x.abs();
    f32::from_bits(a.to_bits() + 1) - a
}

pub fn pct(k: usize, n: usize) -> String {
    format!("{:.3}%", 100.0 * k as f64 / n.max(1) as f64)
}

/// Print rows as lines `case: figure [ok|BROKEN]`.
pub fn print_rows(rows: &[Row]) {
    for r in rows {
        println!(
            "{}: {} [{}]",
            r.case,
            r.figure,
            if r.ok { "ok" } else { "BROKEN" }
        );
    }
}

/// Rows as a Markdown table (case, figure, promise, kept).
pub fn markdown(rows: &[Row]) -> String {
    let mut t = Table::new(&["case", "figure", "promise", "kept"]);
    // `|` in a cell (|Δt|) would end it in Markdown
    let cell = |s: &str| s.replace('|', "\\|");
    for r in rows {
        t.row(vec![
            cell(&r.case),
            cell(&r.figure),
            cell(&r.promise),
            if r.ok { "yes" } else { "NO" }.into(),
        ]);
    }
    t.markdown()
}
