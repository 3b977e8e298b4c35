//! The robustness suite: the stiff and extreme cases, each with a measured
//! figure and the bound that strahl promises (docs/robustness.md).
//!
//! `cargo test --release --test edges -- --nocapture` prints the table of
//! these cases (`--test watertight -- --nocapture` prints the rows of
//! section 1). Each case is computed once per process (the table and the
//! case's own test share it) and asserted by its own test.
//!
//! The degenerate meshes of section 6 that share one point have 2^16
//! triangles by default; `STRAHL_EDGES_FULL=1` gives them the 2^20 of the
//! issue (a few minutes more). Their builds are held to a count, not a time:
//! a grid's insertion work within twice `WORK_PER_TRI` per triangle and one
//! per cell (`Grid::build_work`), whatever the size; the bad rays of
//! section 5 to the triangle tests they cost, counted (`Counted`), against
//! those of good rays. Times are printed, never asserted.
//!
//! 1. watertightness (tests/suite/watertight.rs; the harness is
//!    tests/suite/common/robust.rs);
//! 2. axis-parallel rays with `±0` components from the planes of boxes,
//!    grazing rays, rays that start on a surface;
//! 3. spheres far away, tiny and huge against an f64 reference;
//! 4. self-intersection of secondary rays far from the origin (the
//!    renderer's `offset_ray_origin`, on triangle meshes and in a render);
//! 5. NaN, infinite and zero-direction rays: misses, and what they cost;
//! 6. degenerate geometry: bounded builds, correct queries;
//! 7. needles and fans: the watertight test's `t` on slivers against an
//!    f64 reference, within its stated bound.

use crate::common;

use common::robust::{
    Check, NoValidate, Row, Run, Validate, Visit, agree_rel, assert_rows, each_accel, markdown,
    pct, trace_run, ulp,
};
use glam::{DVec3, Vec3};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;
use strahl::accel::bvh::Bvh;
use strahl::accel::bvh2::Bvh2Tracer;
use strahl::accel::grid::{Grid, Grid2, GridOptions, WORK_PER_TRI};
use strahl::accel::kdtree::KdOptions;
use strahl::accel::kdtree::KdTree;
use strahl::accel::registry::{AccelKind, Engine};
use strahl::accel::validate::validate_bvh2;
use strahl::accel::{Algorithm, BuildOptions, Bvh4, Bvh8, MAX_DEPTH};
use strahl::geometry::aabox::AaBox;
use strahl::geometry::plane::Plane;
use strahl::geometry::procedural;
use strahl::geometry::sphere::{Sphere, pack8};
use strahl::geometry::triangle::BlockHits;
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight};
use strahl::math::packet::{Packet, Packet8, PacketLanes};
use strahl::math::rng::SplitMix64;
use strahl::math::{Aabb, Hit, Ray, TravRay};
use strahl::trace::Intersector;
use strahl::trace::brute::Brute;

const EPS: f64 = f32::EPSILON as f64;

/// Every case's rows, in the order of the issue (section 1 is
/// tests/suite/watertight.rs's).
fn all_rows() -> Vec<Row> {
    let mut rows = Vec::new();
    for case in [
        axis_planes as fn() -> &'static [Row],
        grazing,
        on_surface,
        spheres,
        self_intersection,
        render_far,
        invalid_rays,
        degenerate,
        needles_and_fans,
    ] {
        rows.extend_from_slice(case());
    }
    rows
}

/// The table of every case: the rows are the cases' own (memoised, shared
/// with their tests, not computed again), printed, and held to their
/// promises here too (so that `--test edges table` alone checks them all).
#[test]
fn table() {
    let rows = all_rows();
    println!("\n{}", markdown(&rows));
    assert_rows(&rows);
}

/// Memoise a case's rows for the process.
macro_rules! once {
    ($body:expr) => {{
        static CELL: OnceLock<Vec<Row>> = OnceLock::new();
        CELL.get_or_init(|| $body).as_slice()
    }};
}

// ------------------------------------------------------------ helpers

/// Every accelerator and mode checked against expected answers:
/// `check(i, closest, any)` for every ray.
struct Expect<'a> {
    rays: &'a [Ray],
    check: &'a dyn Fn(usize, &Hit, bool) -> bool,
    runs: usize,
    wrong: usize,
    examples: Vec<String>,
}

impl Visit for Expect<'_> {
    fn visit<A: Intersector>(&mut self, name: &str, a: &A, runs: &[Run]) {
        for &run in runs {
            let (h, o) = trace_run(a, self.rays, run);
            self.runs += 1;
            for i in 0..self.rays.len() {
                if !(self.check)(i, &h[i], o[i]) {
                    self.wrong += 1;
                    if self.examples.len() < 5 {
                        self.examples.push(format!(
                            "{name}/{}: ray {i} {:?}: closest {:?}, any {}",
                            run.name(),
                            self.rays[i],
                            h[i],
                            o[i]
                        ));
                    }
                }
            }
        }
    }
}

/// Check every accelerator and mode with test `T`: wrong answers, runs.
fn expect_all<T: TriangleTest>(
    mesh: &TriangleMesh,
    rays: &[Ray],
    check: &dyn Fn(usize, &Hit, bool) -> bool,
) -> (usize, usize) {
    let mut e = Expect {
        rays,
        check,
        runs: 0,
        wrong: 0,
        examples: Vec::new(),
    };
    if let Err(m) = each_accel::<T, _>(mesh, true, &mut e) {
        e.wrong += 1;
        e.examples.push(m);
    }
    for x in &e.examples {
        eprintln!("{}: {x}", T::NAME);
    }
    (e.wrong, e.runs)
}

/// Closest hits through one accelerator: brute force, one ray at a time.
fn brute_hits<T: TriangleTest>(mesh: &TriangleMesh, rays: &[Ray]) -> Vec<Hit> {
    let b = Brute::<T>::new(mesh);
    rays.iter().map(|r| b.first_hit(r)).collect()
}

fn sci(x: f64) -> String {
    format!("{x:.2e}")
}

// ------------------------------------------------- 2. axis-parallel rays

/// Rays along the axes with `±0` in the other components, from the planes
/// of an axis-aligned box: in its faces, along its edges, through its
/// corners, and one ulp outside. Against the welded box mesh (every
/// accelerator and mode), the solid box primitive (`AaBox`, scalar and
/// 8-wide) and the BVH's conservative slab test (`Aabb::intersect`).
fn axis_planes() -> &'static [Row] {
    once!({
        let mut rows = Vec::new();
        for (label, c, h) in [
            ("origin", Vec3::ZERO, 1.0f32),
            ("+1e6", Vec3::new(1e6, 7e5, -4e5), 4.0),
        ] {
            let (lo, hi) = (c - Vec3::splat(h), c + Vec3::splat(h));
            let mut rays = Vec::new();
            let mut inside = Vec::new();
            let mut boundary = Vec::new();
            // Positions across the box in units of h, exact in f32, and one
            // ulp beyond each face.
            let pos = |a: usize, p: f32| -> (f32, bool) {
                match p {
                    _ if p > 1.0 => (hi[a].next_up(), false),
                    _ if p < -1.0 => (lo[a].next_down(), false),
                    _ => (c[a] + p * h, true),
                }
            };
            let ps = [-2.0f32, -1.0, -0.5, 0.0, 0.375, 1.0, 2.0];
            for a in 0..3 {
                let (b, cc) = ((a + 1) % 3, (a + 2) % 3);
                for s in [1.0f32, -1.0] {
                    for &pb in &ps {
                        for &pc in &ps {
                            for zb in [0.0f32, -0.0] {
                                for zc in [0.0f32, -0.0] {
                                    let (ob, ib) = pos(b, pb);
                                    let (oc, ic) = pos(cc, pc);
                                    let mut o = Vec3::ZERO;
                                    o[a] = c[a] - s * 3.0 * h;
                                    o[b] = ob;
                                    o[cc] = oc;
                                    let mut d = Vec3::ZERO;
                                    d[a] = s;
                                    d[b] = zb;
                                    d[cc] = zc;
                                    rays.push(Ray::new(o, d, 0.0, f32::INFINITY));
                                    inside.push(ib && ic);
                                    boundary.push(pb.abs() == 1.0 || pc.abs() == 1.0);
                                }
                            }
                        }
                    }
                }
            }
            let n = rays.len();
            let t_want = 2.0 * h;
            let mesh = procedural::box_mesh(lo, hi, 4);
            let check = |i: usize, hit: &Hit, any: bool| {
                any == inside[i]
                    && if inside[i] {
                        hit.is_hit() && (hit.t - t_want).abs() <= 1e-6 * t_want
                    } else {
                        !hit.is_hit()
                    }
            };
            let (wrong, runs) = expect_all::<Watertight>(&mesh, &rays, &check);
            // The fast test on the same rays: boundary hits it misses.
            let fast = brute_hits::<Fast>(&mesh, &rays);
            let nb = (0..n).filter(|&i| inside[i] && boundary[i]).count();
            let fast_miss = (0..n)
                .filter(|&i| inside[i] && boundary[i] && !fast[i].is_hit())
                .count();
            // The box primitive, scalar and 8-wide, and the BVH slab test.
            let bx = AaBox::new(lo, hi);
            let mut prim_wrong = 0;
            let mut slab_wrong = 0;
            for (k, chunk) in rays.chunks(8).enumerate() {
                let (o8, d8, t0, t1) = pack8(chunk);
                let (m8, t8) = bx.intersect8(o8, d8, t0, t1);
                for (l, r) in chunk.iter().enumerate() {
                    let i = 8 * k + l;
                    let a = (0..3).find(|&a| r.dir[a].abs() == 1.0).unwrap();
                    let s = bx.intersect(r, r.tmax);
                    let ok = match s {
                        Some(hit) => {
                            let mut nrm = Vec3::ZERO;
                            nrm[a] = -r.dir[a];
                            inside[i]
                                && hit.t == t_want
                                && hit.normal == nrm
                                && m8 >> l & 1 == 1
                                && t8.as_array()[l] == t_want
                        }
                        None => !inside[i] && m8 >> l & 1 == 0,
                    };
                    prim_wrong += !ok as usize;
                    let tr = TravRay::new(r);
                    let slab = Aabb::new(lo, hi).intersect(tr.org, tr.inv_dir, r.tmin, r.tmax);
                    if inside[i] && slab.is_none() {
                        slab_wrong += 1;
                    }
                }
            }
            rows.push(Row::new(
                format!("2. axis-parallel ±0 rays from box planes, {label} ({n} rays, {nb} on faces/edges/corners)"),
                format!(
                    "watertight mesh: {wrong} wrong in {runs} accel/mode runs; AaBox: {prim_wrong} wrong; \
                     BVH slab test: {slab_wrong} culled; fast mesh test misses {} of boundary hits",
                    pct(fast_miss, nb)
                ),
                "hit iff inside the closed face, t exact; slab test never culls",
                wrong == 0 && prim_wrong == 0 && slab_wrong == 0,
            ));
        }
        rows
    })
}

#[test]
fn axis_parallel_rays_from_box_planes() {
    assert_rows(axis_planes());
}

// ------------------------------------------------------ 2. grazing rays

/// Möller–Trumbore in f64 on the f32 inputs widened exactly: the reference
/// `t` (the rounding of f64 is 2^-29 of f32's).
fn mt64(o: DVec3, d: DVec3, p: [Vec3; 3]) -> Option<f64> {
    let [p0, p1, p2] = p.map(|v| v.as_dvec3());
    let (e1, e2) = (p1 - p0, p2 - p0);
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - p0;
    let u = tv.dot(pv) * inv;
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    let t = e2.dot(qv) * inv;
    (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t >= 0.0).then_some(t)
}

/// The closest reference hit over a mesh.
fn ref_hit(mesh: &TriangleMesh, r: &Ray) -> Option<f64> {
    let (o, d) = (r.org.as_dvec3(), r.dir.as_dvec3());
    (0..mesh.len())
        .filter_map(|i| mt64(o, d, mesh.triangle(i)))
        .min_by(f64::total_cmp)
}

/// A tessellated plane (16 x 16 quads, 16 units wide) through the origin with
/// a generic normal, and rays that meet it at 1e-1 to 1e-6 radians from
/// inside it; and rays exactly in the planes of the axis-aligned quad grid.
/// The reference is f64 on the same f32 rays and triangles. Near grazing,
/// `t` is ill-conditioned: a rounding of the hit triangle's position across
/// the ray of about `eps |p - o|` moves the crossing by that over `sin θ`, so
/// the error is measured in units of `eps / sin θ`.
fn grazing() -> &'static [Row] {
    once!({
        let n = Vec3::new(0.3, 0.9, 0.2).normalize();
        let u = n.cross(Vec3::X).normalize();
        let v = n.cross(u);
        let g = 16usize;
        let mut mesh = TriangleMesh::default();
        for j in 0..=g {
            for i in 0..=g {
                mesh.positions
                    .push(u * (i as f32 - 8.0) + v * (j as f32 - 8.0));
            }
        }
        let idx = |i: usize, j: usize| (j * (g + 1) + i) as u32;
        for j in 0..g {
            for i in 0..g {
                let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
                mesh.indices.push([a, b, c]);
                mesh.indices.push([a, c, d]);
            }
        }
        let mut rng = SplitMix64::new(41);
        let mut rays = Vec::new();
        let mut sines = Vec::new();
        for k in 1..=6 {
            let theta = 10f32.powi(-k);
            for _ in 0..200 {
                let target = u * rng.range(-6.0, 6.0) + v * rng.range(-6.0, 6.0);
                let phi = rng.range(0.0, std::f32::consts::TAU);
                let w = u * phi.cos() + v * phi.sin();
                let d = (w * theta.cos() - n * theta.sin()).normalize();
                let l = rng.range(1.0, 6.0);
                let o = target - d * l;
                let r = Ray::new(o, d, 0.0, f32::INFINITY);
                // The sine of the actual f32 ray against the plane.
                sines.push(-(r.dir.as_dvec3().normalize().dot(n.as_dvec3())));
                rays.push(r);
            }
        }
        let want: Vec<Option<f64>> = rays.iter().map(|r| ref_hit(&mesh, r)).collect();
        let hits_ref = want.iter().filter(|w| w.is_some()).count();
        // Error of a t in units of eps / sin(theta).
        let err = |i: usize, t: f32| -> f64 {
            let w = want[i].unwrap_or(f64::NAN);
            ((t as f64 - w) / w).abs() * sines[i].abs() / EPS
        };
        const K: f64 = 16.0;
        let check = |i: usize, hit: &Hit, any: bool| match want[i] {
            Some(_) => hit.is_hit() && any && err(i, hit.t) <= K,
            None => !hit.is_hit() && !any,
        };
        let (wrong, runs) = expect_all::<Watertight>(&mesh, &rays, &check);
        let worst = |hits: &[Hit]| {
            let mut e = 0f64;
            let mut rel = 0f64;
            let mut miss = 0;
            for (i, h) in hits.iter().enumerate() {
                match (want[i], h.is_hit()) {
                    (Some(w), true) => {
                        e = e.max(err(i, h.t));
                        rel = rel.max(((h.t as f64 - w) / w).abs());
                    }
                    (Some(_), false) => miss += 1,
                    _ => {}
                }
            }
            (e, rel, miss)
        };
        let (e_wt, rel_wt, _) = worst(&brute_hits::<Watertight>(&mesh, &rays));
        let (e_fast, _, miss_fast) = worst(&brute_hits::<Fast>(&mesh, &rays));
        let mut rows = vec![Row::new(
            format!(
                "2. grazing rays, 1e-1..1e-6 rad to a tessellated plane ({} rays, {hits_ref} hit in f64)",
                rays.len()
            ),
            format!(
                "watertight: {wrong} wrong in {runs} accel/mode runs; max |Δt|/t = {} = {:.2} ε/sin θ; \
                 fast: {:.2} ε/sin θ, {miss_fast} misses",
                sci(rel_wt),
                e_wt,
                e_fast
            ),
            "every f64 hit found, |Δt|/t ≤ 16 ε/sin θ",
            wrong == 0,
        )];
        // Exactly in the plane of axis-aligned quads: never a hit, never NaN.
        let quads = procedural::quad_grid(8);
        let mut rays = Vec::new();
        for k in 0..400 {
            let a = k % 3;
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            let mut o = Vec3::ZERO;
            o[b] = rng.range(-6.0, 6.0);
            o[c] = rng.range(-6.0, 6.0);
            // In the plane x_a = 0 but off the other two planes' lines.
            let mut d = Vec3::ZERO;
            let phi = rng.range(0.0, std::f32::consts::TAU);
            d[b] = phi.cos();
            d[c] = phi.sin();
            d[a] = if k % 2 == 0 { 0.0 } else { -0.0 };
            rays.push(Ray::new(o, d, 0.0, f32::INFINITY));
        }
        let want: Vec<Option<f64>> = rays.iter().map(|r| ref_hit(&quads, r)).collect();
        // quad_grid: 128 triangles in z = 0, then x = 0, then y = 0.
        let grid_of = |a: usize| [1usize, 2, 0][a];
        let own_plane =
            |i: usize, hit: &Hit| hit.is_hit() && hit.prim as usize / 128 == grid_of(i % 3);
        let sane = |hit: &Hit, any: bool| {
            !hit.t.is_nan() && !hit.u.is_nan() && !hit.v.is_nan() && any == hit.is_hit()
        };
        // Watertight: exactly the f64 answer (the other grids are crossed
        // on their edge lines); fast: never its own plane, never NaN.
        let check = |i: usize, hit: &Hit, any: bool| {
            sane(hit, any) && !own_plane(i, hit) && hit.is_hit() == want[i].is_some()
        };
        let check_f = |i: usize, hit: &Hit, any: bool| sane(hit, any) && !own_plane(i, hit);
        let (wrong, runs) = expect_all::<Watertight>(&quads, &rays, &check);
        let (wrong_f, runs_f) = expect_all::<Fast>(&quads, &rays, &check_f);
        rows.push(Row::new(
            format!(
                "2. rays exactly in a triangle's plane (axis-aligned quads, {} rays)",
                rays.len()
            ),
            format!(
                "in-plane triangles never hit, no NaN: watertight {wrong} wrong in {runs} runs, \
                 fast {wrong_f} wrong in {runs_f} runs"
            ),
            "no hit on the plane's own triangles, no NaN",
            wrong == 0 && wrong_f == 0,
        ));
        rows
    })
}

#[test]
fn grazing_and_in_plane_rays() {
    assert_rows(grazing());
}

// ------------------------------------------------- 2. rays from a surface

/// Rays that start on a closed mesh (a point of a triangle in f32, on its
/// edges and vertices too), `tmin = 0`: rays into the mesh (into every
/// triangle around the start) must hit (the start triangle at `t` about 0,
/// or the far side); rays out of a convex mesh can only touch their start
/// point.
fn on_surface() -> &'static [Row] {
    once!({
        let mut rows = Vec::new();
        for (label, scale, offset) in [
            ("origin", 1.0f32, Vec3::ZERO),
            ("+1e6", 4.0, Vec3::new(1e6, 7e5, -4e5)),
        ] {
            let mut mesh = procedural::icosphere(3, 1.0);
            mesh.transform(scale, offset);
            let mut rng = SplitMix64::new(7);
            let mut rays = Vec::new();
            let mut inward = Vec::new();
            let mut start = Vec::new();
            let mut cosines = Vec::new();
            for k in 0..2000 {
                let i = rng.below(mesh.len() as u64) as usize;
                let [p0, p1, p2] = mesh.triangle(i);
                let (b1, b2) = match k % 4 {
                    0 => (0.0, rng.next_f32()),
                    1 => (rng.next_f32(), 0.0),
                    2 => ([0.0, 1.0][rng.below(2) as usize], 0.0),
                    _ => {
                        let (a, b) = (rng.next_f32(), rng.next_f32());
                        if a + b > 1.0 {
                            (1.0 - a, 1.0 - b)
                        } else {
                            (a, b)
                        }
                    }
                };
                let p = p0 + (p1 - p0) * b1 + (p2 - p0) * b2;
                let n = mesh.geometric_normal(i).normalize();
                let into = k % 2 == 0;
                // Into (or out of) every triangle around the start point:
                // from an edge or a vertex, a ray inward for one triangle
                // may leave the (convex) mesh past its neighbour.
                let around: Vec<Vec3> = (0..mesh.len())
                    .filter(|&j| mesh.indices[i].iter().any(|v| mesh.indices[j].contains(v)))
                    .map(|j| mesh.geometric_normal(j).normalize())
                    .collect();
                let d = loop {
                    let d = rng.unit_vector();
                    let ok = around.iter().all(|m| {
                        let c = d.dot(*m);
                        (into && c < -0.05) || (!into && c > 0.05)
                    });
                    if ok {
                        break d;
                    }
                };
                rays.push(Ray::new(p, d, 0.0, f32::INFINITY));
                inward.push(into);
                start.push(i);
                cosines.push(d.dot(n).abs());
            }
            // Triangles that share a corner with triangle i.
            let touches =
                |i: usize, j: usize| mesh.indices[i].iter().any(|v| mesh.indices[j].contains(v));
            // An outward hit is the start point seen again: on the start
            // triangle or a neighbour, within a few ulps of the point across
            // the surface (the point itself is rounded to an ulp).
            let ulps = |i: usize, t: f32| {
                t as f64 * cosines[i] as f64 / ulp(rays[i].org.abs().max_element()) as f64
            };
            let check = |i: usize, hit: &Hit, any: bool| {
                let t_ok = !hit.is_hit() || (hit.t >= 0.0 && hit.t.is_finite());
                t_ok && any == hit.is_hit()
                    && if inward[i] {
                        hit.is_hit()
                    } else {
                        !hit.is_hit()
                            || (touches(start[i], hit.prim as usize) && ulps(i, hit.t) <= 4.0)
                    }
            };
            let (wrong, runs) = expect_all::<Watertight>(&mesh, &rays, &check);
            let h = brute_hits::<Watertight>(&mesh, &rays);
            let n_in = inward.iter().filter(|&&x| x).count();
            let near = |i: usize| h[i].is_hit() && ulps(i, h[i].t) <= 4.0;
            let at_start_in = (0..rays.len()).filter(|&i| inward[i] && near(i)).count();
            let out_hits: Vec<usize> = (0..rays.len())
                .filter(|&i| !inward[i] && h[i].is_hit())
                .collect();
            let worst_out = out_hits
                .iter()
                .map(|&i| ulps(i, h[i].t))
                .fold(0.0, f64::max);
            rows.push(Row::new(
                format!("2. rays starting on a closed mesh, {label} (icosphere-3, {} rays)", rays.len()),
                format!(
                    "{wrong} wrong in {runs} accel/mode runs; inward: all hit, {} at the start point; \
                     outward: {} touch the start point (at most {worst_out:.2} ulps across), none beyond",
                    pct(at_start_in, n_in),
                    pct(out_hits.len(), rays.len() - n_in)
                ),
                "inward rays hit; outward ones only touch their start (≤ 4 ulps across)",
                wrong == 0,
            ));
        }
        rows
    })
}

#[test]
fn rays_starting_on_a_surface() {
    assert_rows(on_surface());
}

// ------------------------------------------------------------ 3. spheres

/// The f64 reference on the f32 ray and sphere widened exactly: the smallest
/// root in `[tmin, tmax]` (the stable quadratic in f64), and the impact
/// parameter (the distance of the centre from the ray's line).
fn sphere_ref(s: &Sphere, r: &Ray) -> (Option<f64>, f64) {
    let o = r.org.as_dvec3();
    let d = r.dir.as_dvec3();
    let f = o - s.center.as_dvec3();
    let rr = (s.radius as f64).powi(2);
    let a = d.dot(d);
    let b = f.dot(d);
    let c = f.dot(f) - rr;
    let perp = f - d * (b / a);
    let disc = rr - perp.length_squared();
    if disc < 0.0 {
        return (None, perp.length());
    }
    let q = -(b + b.signum() * (a * disc).sqrt());
    let (t1, t2) = (q / a, c / q);
    let (lo, hi) = (t1.min(t2), t1.max(t2));
    let t = [lo, hi]
        .into_iter()
        .find(|&t| t >= r.tmin as f64 && t <= r.tmax as f64);
    (t, perp.length())
}

/// Errors of one sphere case, in units of eps.
#[derive(Default)]
struct SphereErr {
    rays: usize,
    hits: usize,
    /// `|t - t_ref| / t_ref / eps`.
    t: f64,
    /// `|p - p_ref| / |p| / eps`, `p = org + t dir` in f32 as a renderer
    /// computes it, `|p|` the largest coordinate of `p`, `org` or `t dir`.
    p: f64,
    /// The largest angle between the normal and the reference, in eps.
    normal: f64,
    /// Hit/miss disagreements off the silhouette (impact parameter further
    /// than `8 eps |o - c|` from the radius).
    wrong: usize,
    /// The same at the silhouette (allowed: the hit/miss there is decided by
    /// the rounding of the input).
    silhouette: usize,
}

fn sphere_errors(s: &Sphere, rays: &[Ray], e: &mut SphereErr) {
    for chunk in rays.chunks(8) {
        let (o8, d8, t0, t1) = pack8(chunk);
        let (m8, t8) = s.intersect8(o8, d8, t0, t1);
        for (l, r) in chunk.iter().enumerate() {
            e.rays += 1;
            let got = s.intersect(r, r.tmax);
            // The 8-wide form is the scalar one, bit for bit.
            let lane = (m8 >> l & 1 == 1).then(|| t8.as_array()[l]);
            if got.map(|h| h.t.to_bits()) != lane.map(f32::to_bits) {
                e.wrong += 1;
            }
            let (want, perp) = sphere_ref(s, r);
            let edge = (perp - s.radius as f64).abs()
                <= 8.0 * EPS * (r.org - s.center).as_dvec3().length().max(s.radius as f64);
            match (got, want) {
                (Some(h), Some(w)) => {
                    e.hits += 1;
                    e.t = e.t.max(((h.t as f64 - w) / w).abs() / EPS);
                    let p = r.at(h.t).as_dvec3();
                    let pr = r.org.as_dvec3() + r.dir.as_dvec3() * w;
                    // The f32 sum `o + t d` is exact to the size of its terms.
                    let mag = pr
                        .abs()
                        .max_element()
                        .max(r.org.abs().max_element() as f64)
                        .max((r.dir * h.t).abs().max_element() as f64)
                        .max(f64::MIN_POSITIVE);
                    e.p = e.p.max((p - pr).abs().max_element() / mag / EPS);
                    let nr = (pr - s.center.as_dvec3()).normalize();
                    let ang = h.normal.as_dvec3().cross(nr).length();
                    e.normal = e.normal.max(ang / EPS);
                }
                (None, None) => {}
                _ if edge => e.silhouette += 1,
                _ => e.wrong += 1,
            }
        }
    }
}

/// Rays from `o` towards points of the sphere's central disc (within 0.9
/// r of the centre, across the direction of view), half of them with a
/// normalised direction.
fn rays_at(s: &Sphere, o: Vec3, n: usize, rng: &mut SplitMix64) -> Vec<Ray> {
    let view = (s.center - o).normalize();
    let a = view.any_orthonormal_vector();
    let b = view.cross(a);
    (0..n)
        .map(|i| {
            let (x, y) = loop {
                let (x, y) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                if x * x + y * y <= 0.81 {
                    break (x, y);
                }
            };
            let target = s.center + (a * x + b * y) * s.radius;
            let d = target - o;
            let d = if i % 2 == 0 { d } else { d.normalize() };
            Ray::new(o, d, 0.0, f32::INFINITY)
        })
        .collect()
}

/// Spheres far from the camera (1e5 to 1e7, radius 1 and 1e-3 of the
/// distance), tiny ones (radius 1e-4 at 1 to 100) and a huge one (radius
/// 1e6) as a ground seen from 1 to 1000 above it, to the horizon: `t`, the
/// hit point and the normal against the f64 reference.
fn spheres() -> &'static [Row] {
    once!({
        let mut rng = SplitMix64::new(3);
        let dir0 = Vec3::new(0.48, -0.6, 0.64);
        let cams = [Vec3::ZERO, Vec3::new(3.7, -1.2, 0.4)];
        let mut far = SphereErr::default();
        for dist in [1e5f32, 1e6, 1e7] {
            for r in [1.0, 1e-3 * dist] {
                let s = Sphere::new(dir0 * dist, r);
                for o in cams {
                    let rays = rays_at(&s, o, 200, &mut rng);
                    sphere_errors(&s, &rays, &mut far);
                }
            }
        }
        let mut tiny = SphereErr::default();
        for dist in [1.0f32, 10.0, 100.0] {
            let s = Sphere::new(dir0 * dist, 1e-4);
            for o in cams {
                let rays = rays_at(&s, o, 200, &mut rng);
                sphere_errors(&s, &rays, &mut tiny);
            }
        }
        let mut ground = SphereErr::default();
        let g = Sphere::new(Vec3::new(0.0, -1e6, 0.0), 1e6);
        for h in [1.0f32, 10.0, 100.0, 1000.0] {
            for _ in 0..300 {
                let o = Vec3::new(rng.range(-100.0, 100.0), h, rng.range(-100.0, 100.0));
                // Below the horizon, log-uniform from 1e-4 to 1.5 radians.
                let alpha = 10f32.powf(rng.range(-4.0, 0.18));
                let phi = rng.range(0.0, std::f32::consts::TAU);
                let d = Vec3::new(
                    alpha.cos() * phi.cos(),
                    -alpha.sin(),
                    alpha.cos() * phi.sin(),
                );
                sphere_errors(&g, &[Ray::new(o, d, 0.0, f32::INFINITY)], &mut ground);
            }
        }
        let row = |case: &str, e: &SphereErr, t_bound: f64, p_bound: f64, n_bound: f64| {
            Row::new(
                format!("3. {case} ({} rays, {} hits)", e.rays, e.hits),
                format!(
                    "max |Δt|/t = {:.2} ε, max |Δp|/|p| = {:.2} ε, normal within {:.2} ε rad; \
                     {} wrong, {} silhouette rays differ",
                    e.t, e.p, e.normal, e.wrong, e.silhouette
                ),
                &format!("|Δt|/t ≤ {t_bound} ε, |Δp|/|p| ≤ {p_bound} ε, normal ≤ {n_bound} ε"),
                e.wrong == 0 && e.t <= t_bound && e.p <= p_bound && e.normal <= n_bound,
            )
        };
        vec![
            row(
                "far spheres, 1e5..1e7 away, r = 1 and 1e-3 d",
                &far,
                4.0,
                6.0,
                4.0,
            ),
            row("tiny spheres, r = 1e-4 at 1..100", &tiny, 4.0, 6.0, 4.0),
            row(
                "huge sphere as a ground, r = 1e6, eye 1..1000 above",
                &ground,
                4.0,
                6.0,
                4.0,
            ),
        ]
    })
}

#[test]
fn spheres_far_tiny_and_huge() {
    assert_rows(spheres());
}

// ------------------------------------------------- 4. self-intersection

/// A tessellated sheet of `g x g` quads over `[x0, x1] x [z0, z1]` at height
/// `y(x, z)`, facing up (+y).
fn sheet(x: [f32; 2], z: [f32; 2], g: usize, y: impl Fn(f32, f32) -> f32) -> TriangleMesh {
    let mut m = TriangleMesh::default();
    for j in 0..=g {
        for i in 0..=g {
            let px = x[0] + (x[1] - x[0]) * (i as f32 / g as f32);
            let pz = z[0] + (z[1] - z[0]) * (j as f32 / g as f32);
            m.positions.push(Vec3::new(px, y(px, pz), pz));
        }
    }
    let idx = |i: usize, j: usize| (j * (g + 1) + i) as u32;
    for j in 0..g {
        for i in 0..g {
            let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            // Counter-clockwise seen from above: the normal points up.
            m.indices.push([a, c, b]);
            m.indices.push([a, d, c]);
        }
    }
    m
}

/// Secondary rays from hit points far from the origin (about 1e6, where an
/// ulp is 1/16), started at `strahl::render::offset::offset_ray_origin`
/// (Wächter and Binder 2019) with `tmin = 0`: leaving a convex icosphere or
/// a flat tessellated floor they must miss everything; entering the sphere
/// they must hit its far side, not the start. The hit point is taken both
/// from the barycentrics (`(1-u-v) p0 + u p1 + v p2`) and as `o + t d`. For
/// comparison, the same rays started at the hit point itself (`tmin = 0`)
/// and with a global epsilon (`tmin = 1e-4`).
fn self_intersection() -> &'static [Row] {
    use strahl::render::offset::offset_ray_origin;
    once!({
        let c = Vec3::new(1e6, 7e5, -4e5);
        let mut ball = procedural::icosphere(4, 1.0);
        ball.transform(100.0, c);
        let flat = sheet(
            [1e6 - 500.0, 1e6 + 500.0],
            [-4e5 - 500.0, -4e5 + 500.0],
            32,
            |_, _| 7e5,
        );
        let tilted = sheet(
            [1e6 - 500.0, 1e6 + 500.0],
            [-4e5 - 500.0, -4e5 + 500.0],
            32,
            |x, z| 7e5 + 0.3 * (x - 1e6) - 0.2 * (z + 4e5),
        );
        let mut rows = Vec::new();
        for (label, mesh, closed) in [
            ("icosphere-4 r = 100", &ball, true),
            ("flat floor 32²", &flat, false),
            ("tilted floor 32²", &tilted, false),
        ] {
            let engine = Engine::build(
                mesh,
                AccelKind::Bvh4,
                strahl::accel::registry::TriKind::Watertight,
                &BuildOptions::default(),
            )
            .unwrap();
            let b = mesh.bounds();
            let eye = b.center() + Vec3::new(150.0, 600.0, 800.0);
            let mut rng = SplitMix64::new(11);
            // Primary hits.
            let mut hits = Vec::new();
            while hits.len() < 1500 {
                let target =
                    b.min + b.extent() * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                let r = Ray::new(eye, (target - eye).normalize(), 0.0, f32::INFINITY);
                let h = engine.first_hit(&r);
                if h.is_hit() {
                    hits.push((r, h));
                }
            }
            // (ray, start triangle, leaves outward) for each start variant.
            let mut sets: Vec<Vec<(Ray, u32, bool)>> = vec![Vec::new(); 3];
            for (k, (r, h)) in hits.iter().enumerate() {
                let [p0, p1, p2] = mesh.triangle(h.prim as usize);
                let bary = p0 * (1.0 - h.u - h.v) + p1 * h.u + p2 * h.v;
                let along = r.at(h.t);
                let mut n = mesh.geometric_normal(h.prim as usize).normalize();
                if n.dot(r.dir) > 0.0 {
                    n = -n;
                }
                // Reflected-like (out) and, for the closed sphere,
                // transmitted-like (in) directions, 3° or more off the surface.
                let out = k % 2 == 0 || !closed;
                let side = if out { n } else { -n };
                let d = loop {
                    let d = rng.unit_vector();
                    if d.dot(side) > 0.05 {
                        break d;
                    }
                };
                let p = if k % 4 < 2 { bary } else { along };
                sets[0].push((
                    Ray::new(offset_ray_origin(p, side), d, 0.0, f32::INFINITY),
                    h.prim,
                    out,
                ));
                sets[1].push((Ray::new(p, d, 0.0, f32::INFINITY), h.prim, out));
                sets[2].push((Ray::new(p, d, 1e-4, f32::INFINITY), h.prim, out));
            }
            // Right: out of a convex or flat surface nothing is hit; into the
            // sphere, its far side.
            let right = |start: u32, out: bool, h: &Hit| {
                if out {
                    !h.is_hit()
                } else {
                    h.is_hit() && h.prim != start && h.t > 1.0
                }
            };
            let rehits = |set: &[(Ray, u32, bool)]| {
                set.iter()
                    .filter(|(r, start, out)| !right(*start, *out, &engine.first_hit(r)))
                    .count()
            };
            let (offset, plain, eps) = (rehits(&sets[0]), rehits(&sets[1]), rehits(&sets[2]));
            let rays: Vec<Ray> = sets[0].iter().map(|x| x.0).collect();
            let check = |i: usize, h: &Hit, any: bool| {
                let (_, start, out) = sets[0][i];
                right(start, out, h) && any == h.is_hit()
            };
            let (wrong, runs) = expect_all::<Watertight>(mesh, &rays, &check);
            let n = rays.len();
            rows.push(Row::new(
                format!("4. secondary rays at 1e6 from a {label} ({n} rays, offset_ray_origin)"),
                format!(
                    "offset: {wrong} wrong in {runs} accel/mode runs; without it: \
                     {} re-hit from the hit point, {} with tmin = 1e-4",
                    pct(plain, n),
                    pct(eps, n)
                ),
                "no re-hit of the surface with the offset origin (and some without it: the case is stiff)",
                wrong == 0 && offset == 0 && plain > 0,
            ));
        }
        rows
    })
}

#[test]
fn secondary_rays_far_from_the_origin() {
    assert_rows(self_intersection());
}

/// A rendered scene 1e6 from the origin (about (1e6, 7e5, -4e5), an ulp is
/// 1/16): a flat tessellated floor and a tilted ramp beside it (nowhere
/// below the floor's edge), matte, lit straight from above, so that nothing
/// casts a shadow on anything. Every pixel is the background or lit as the
/// closed form says; a pixel at the ambient level alone is acne (a shadow
/// ray that hit its own surface).
///
/// (The offset is 256 ulps, 16 units at 1e6: where the ramp dipped 30 below
/// the floor's edge, points of the ramp within 16 units of the step had
/// their shadow rays start under the floor, and 6 pixels came out dark.
/// That is the offset's reach, not acne; the scene keeps clear of it.)
fn render_far() -> &'static [Row] {
    use strahl::render::{self, OffsetMode, RenderOptions};
    once!({
        let dir = std::env::temp_dir().join(format!("strahl-edges-render-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let obj = |m: &TriangleMesh| {
            let mut s = String::new();
            for p in &m.positions {
                s.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
            }
            for t in &m.indices {
                s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
            }
            s
        };
        let floor = sheet(
            [1e6, 1e6 + 300.0],
            [-4e5 - 300.0, -4e5 + 300.0],
            16,
            |_, _| 7e5,
        );
        let ramp = sheet(
            [1e6 - 300.0, 1e6],
            [-4e5 - 300.0, -4e5 + 300.0],
            16,
            |x, z| 7e5 + 30.0 + 0.4 * (1e6 - x) + 0.1 * (z + 4e5),
        );
        std::fs::write(dir.join("floor.obj"), obj(&floor)).unwrap();
        std::fs::write(dir.join("ramp.obj"), obj(&ramp)).unwrap();
        let cos_ramp = ramp.geometric_normal(0).normalize().y;
        let text = r#"
[render]
width = 96
height = 72
ambient = 0.2

[camera]
eye = [1000000, 700250, -399650]
look_at = [1000000, 700000, -400050]
fov = 50

[background]
color = 0

[[lights]]
type = "directional"
direction = [0, -1, 0]
color = 1

[materials.matte]
ambient = 0.5
diffuse = 0.8

[[shapes]]
type = "mesh"
file = "floor.obj"
material = "matte"

[[shapes]]
type = "mesh"
file = "ramp.obj"
material = "matte"
"#;
        let scene = strahl::scene::parse(text, &dir.join("far.toml")).unwrap();
        assert!(scene.features.triangles && !scene.features.spheres);
        let count = |offset: OffsetMode| {
            let opts = RenderOptions {
                offset,
                ..RenderOptions::of(&scene)
            };
            let film = render::render(&scene, &opts, &|_| {}, &|_| {})
                .unwrap()
                .film;
            let (mut lit, mut acne, mut other) = (0, 0, 0);
            for y in 0..72 {
                for x in 0..96 {
                    let v = film.get(x, y).x;
                    let near = |w: f32| (v - w).abs() <= 1e-3 * w.max(1e-3);
                    if v == 0.0 {
                    } else if near(0.1 + 0.8) || near(0.1 + 0.8 * cos_ramp) {
                        lit += 1;
                    } else if near(0.1) {
                        acne += 1;
                    } else {
                        other += 1;
                    }
                }
            }
            (lit, acne, other)
        };
        let (lit, acne, other) = count(OffsetMode::Robust);
        let (lit_e, acne_e, _) = count(OffsetMode::Epsilon(1e-4));
        std::fs::remove_dir_all(&dir).ok();
        vec![Row::new(
            "4. render at 1e6: tessellated floor and ramp, 96x72, shadow rays",
            format!(
                "robust offset: {acne} acne pixels of {}, {other} unexplained; \
                 global epsilon 1e-4: {acne_e} of {}",
                lit + acne,
                lit_e + acne_e
            ),
            "no acne",
            acne == 0 && other == 0 && lit > 2000,
        )]
    })
}

#[test]
fn no_acne_in_a_render_far_from_the_origin() {
    assert_rows(render_far());
}

// --------------------------------------------- 5. NaN, inf, zero directions

/// Rays that no kernel may hit anything with: NaN or infinite origin or
/// direction components, zero directions (both signs), NaN, inverted and
/// infinite-only intervals.
fn bad_rays(n: usize, seed: u64) -> Vec<Ray> {
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|i| {
            let o = Vec3::new(
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
            );
            let d = rng.unit_vector();
            let mut r = Ray::new(o, d, 0.0, inf);
            let a = i / 12 % 3;
            match i % 12 {
                0 => r.org[a] = nan,
                1 => r.dir[a] = nan,
                2 => r.org[a] = if i % 2 == 0 { inf } else { -inf },
                3 => r.dir[a] = if i % 2 == 0 { inf } else { -inf },
                4 => r.dir = Vec3::ZERO,
                5 => r.dir = Vec3::new(-0.0, 0.0, -0.0),
                6 => r.tmin = nan,
                7 => r.tmax = nan,
                8 => (r.tmin, r.tmax) = (2.0, 1.0),
                9 => (r.tmin, r.tmax) = (inf, inf),
                10 => r.dir = Vec3::splat(nan),
                _ => {
                    r.org = Vec3::splat(nan);
                    r.dir = Vec3::splat(inf);
                    r.tmin = -inf;
                }
            }
            r
        })
        .collect()
}

/// The time of one call of `f`, in seconds (printed, never asserted).
fn secs_of(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64()
}

/// Triangle tests done by [`Counted`] kernels (only the bad-ray case traces
/// with them, one run at a time, so a difference of two readings is one
/// run's count, whatever threads the run used).
static TRI_TESTS: AtomicU64 = AtomicU64::new(0);

/// A triangle test that counts its ray-triangle tests (one per triangle
/// and ray: a block counts its four lanes, a packet its active lanes) in
/// [`TRI_TESTS`] and answers as `T` does.
#[derive(Clone, Copy, Debug, Default)]
struct Counted<T>(T);

fn count(n: u32) {
    TRI_TESTS.fetch_add(n as u64, Ordering::Relaxed);
}

impl<T: TriangleTest> TriangleTest for Counted<T> {
    const NAME: &'static str = T::NAME;
    type Block = T::Block;
    type Ray1 = T::Ray1;
    fn setup(ray: &Ray) -> T::Ray1 {
        T::setup(ray)
    }
    fn setup_lane<V: PacketLanes>(p: &Packet<V>, l: usize) -> T::Ray1 {
        T::setup_lane(p, l)
    }
    fn intersect(r: &T::Ray1, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
        count(1);
        T::intersect(r, p, tmax)
    }
    fn make_block(tris: &[([Vec3; 3], u32)]) -> Self::Block {
        T::make_block(tris)
    }
    fn block_ids(b: &Self::Block) -> &[u32; 4] {
        T::block_ids(b)
    }
    fn block_triangle(b: &Self::Block, i: usize) -> [Vec3; 3] {
        T::block_triangle(b, i)
    }
    fn intersect_block<const EARLY_EXIT: bool>(
        r: &T::Ray1,
        b: &Self::Block,
        tmax: f32,
    ) -> BlockHits {
        count(4);
        T::intersect_block::<EARLY_EXIT>(r, b, tmax)
    }
    fn intersect_p<V: PacketLanes>(
        p: &Packet<V>,
        b: &Self::Block,
        i: usize,
        tmax: V,
        active: u32,
    ) -> (u32, V, V, V) {
        count(active.count_ones());
        T::intersect_p(p, b, i, tmax, active)
    }
}

/// The triangle tests of `f` (one run of [`Counted`] kernels).
fn tests_of(f: impl FnOnce()) -> u64 {
    let before = TRI_TESTS.load(Ordering::SeqCst);
    f();
    TRI_TESTS.load(Ordering::SeqCst) - before
}

/// Every structure of the engine's kinds (brute force aside) built directly
/// with the counting test `Counted<T>` (the engine builds only `Fast` and
/// `Watertight`), and visited in every mode. Returns the names visited.
fn each_counted<T: TriangleTest, V: Visit>(mesh: &TriangleMesh, v: &mut V) -> Vec<&'static str> {
    type C<T> = Counted<T>;
    let opts = BuildOptions::default();
    let b2 = strahl::accel::build::build_mesh(mesh, &opts).unwrap();
    v.visit("bvh2", &b2.tracer::<C<T>>(mesh), &Run::ALL);
    v.visit(
        "bvh4",
        &Bvh4::<C<T>>::build(mesh, &opts).unwrap(),
        &Run::ALL,
    );
    v.visit(
        "bvh8",
        &Bvh8::<C<T>>::build(mesh, &opts).unwrap(),
        &Run::ALL,
    );
    let kd = KdTree::<C<T>>::build(mesh, &KdOptions::default()).unwrap();
    v.visit("kdtree", &kd, &Run::ALL);
    let g = Grid::<C<T>>::build(mesh, &GridOptions::default()).unwrap();
    v.visit("grid", &g, &Run::ALL);
    let g2 = Grid2::<C<T>>::build(mesh, &GridOptions::default()).unwrap();
    v.visit("grid2", &g2, &Run::ALL);
    vec!["bvh2", "bvh4", "bvh8", "kdtree", "grid", "grid2"]
}

/// Every accelerator and mode on a set of bad rays (all must miss), on a
/// set of good rays, and on the two mixed (the good rays' answers must not
/// change); with `counted`, the triangle tests of the bad set against the
/// good set's (the structures are then `Counted` ones), and both times.
struct BadRays<'a> {
    good: &'a [Ray],
    bad: &'a [Ray],
    mixed: &'a [Ray],
    counted: bool,
    runs: usize,
    wrong: usize,
    /// The largest bad/good ratio of triangle tests, and its run.
    worst: (f64, String),
    /// Triangle tests of the bad and the good sets, over every counted run.
    tests: (u64, u64),
    /// Seconds of the bad and the good sets, over every counted run.
    secs: (f64, f64),
}

impl Visit for BadRays<'_> {
    fn visit<A: Intersector>(&mut self, name: &str, a: &A, runs: &[Run]) {
        for &run in runs {
            self.runs += 1;
            let (mut h, mut o) = (Vec::new(), Vec::new());
            let tb = tests_of(|| {
                self.secs.0 += secs_of(|| (h, o) = trace_run(a, self.bad, run));
            });
            let missed = h
                .iter()
                .zip(&o)
                .filter(|(h, o)| !h.is_hit() && !**o)
                .count();
            self.wrong += self.bad.len() - missed;
            let (mut gh, mut go) = (Vec::new(), Vec::new());
            let tg = tests_of(|| {
                self.secs.1 += secs_of(|| (gh, go) = trace_run(a, self.good, run));
            });
            let (mh, mo) = trace_run(a, self.mixed, run);
            for i in 0..self.mixed.len() {
                let same = if i % 2 == 0 {
                    let (g, m) = (&gh[i / 2], &mh[i]);
                    g.prim == m.prim && g.t.to_bits() == m.t.to_bits() && go[i / 2] == mo[i]
                } else {
                    !mh[i].is_hit() && !mo[i]
                };
                self.wrong += !same as usize;
            }
            if self.counted {
                self.tests.0 += tb;
                self.tests.1 += tg;
                // A run whose good set did no test would hide a bad set's.
                let ratio = if tg == 0 {
                    f64::INFINITY
                } else {
                    tb as f64 / tg as f64
                };
                if ratio > self.worst.0 || self.worst.1.is_empty() {
                    self.worst = (ratio, format!("{name}/{}", run.name()));
                }
            }
        }
    }
}

/// NaN, infinite and zero-direction rays through every accelerator and mode
/// (they miss; the rays around them in a packet or stream keep their
/// answers; a set of them costs far less than a set of good rays) and
/// through the primitives' own tests (triangles scalar and 4-wide, spheres,
/// planes and boxes scalar and 8-wide).
fn invalid_rays() -> &'static [Row] {
    once!({
        let mesh = procedural::icosphere(4, 1.0);
        let n = 1 << 14;
        let bad = bad_rays(n, 5);
        let mut rng = SplitMix64::new(6);
        let good: Vec<Ray> = (0..n)
            .map(|_| {
                let o = Vec3::new(
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                );
                Ray::new(o, rng.unit_vector(), 0.0, f32::INFINITY)
            })
            .collect();
        let mixed: Vec<Ray> = good.iter().zip(&bad).flat_map(|(g, b)| [*g, *b]).collect();
        let mut v = BadRays {
            good: &good,
            bad: &bad,
            mixed: &mixed,
            counted: false,
            runs: 0,
            wrong: 0,
            worst: (0.0, String::new()),
            tests: (0, 0),
            secs: (0.0, 0.0),
        };
        let err_w = each_accel::<Watertight, _>(&mesh, true, &mut v).err();
        let err_f = each_accel::<Fast, _>(&mesh, false, &mut v).err();
        let built = err_w.is_none() && err_f.is_none();
        // The cost: the same structures, counting their triangle tests.
        v.counted = true;
        let counted = each_counted::<Watertight, _>(&mesh, &mut v);
        let kinds: Vec<&str> = AccelKind::ALL
            .iter()
            .filter(|&&k| k != AccelKind::Brute)
            .map(|k| k.name())
            .collect();
        let all_counted = kinds.iter().all(|k| counted.contains(k));
        if !all_counted {
            eprintln!("bad rays: kinds {kinds:?}, counted {counted:?}");
        }
        let mut rows = vec![Row::new(
            format!(
                "5. NaN/inf/zero-direction rays, every accel and mode ({n} bad, {n} good, mixed)"
            ),
            format!(
                "{} wrong in {} runs; triangle tests of the bad set / the good set: {} / {} in all, \
                 worst run {:.3} ({}); time {:.3} s / {:.3} s",
                v.wrong, v.runs, v.tests.0, v.tests.1, v.worst.0, v.worst.1, v.secs.0, v.secs.1
            ),
            "all miss, neighbours unchanged, a bad set costs no more triangle tests than a good one \
             in any run",
            built && all_counted && v.wrong == 0 && v.worst.0 <= 1.0,
        )];
        // The primitives' own tests.
        let mut wrong = Vec::new();
        let tri = mesh.triangle(0);
        let blk_f = Fast::make_block(&[(tri, 0)]);
        let blk_w = Watertight::make_block(&[(tri, 0)]);
        let sphere = Sphere::new(Vec3::ZERO, 1.0);
        let plane = Plane::from_point_normal(Vec3::ZERO, Vec3::new(0.2, 1.0, -0.3)).unwrap();
        let bx = AaBox::new(Vec3::splat(-1.0), Vec3::ONE);
        let mut hits = [0usize; 4];
        for chunk in bad.chunks(8) {
            let (o8, d8, t0, t1) = pack8(chunk);
            let wide = [
                sphere.intersect8(o8, d8, t0, t1).0,
                plane.intersect8(o8, d8, t0, t1).0,
                bx.intersect8(o8, d8, t0, t1).0,
            ];
            for (l, r) in chunk.iter().enumerate() {
                let (tf, tw) = (Fast::setup(r), Watertight::setup(r));
                let s = [
                    Fast::intersect(&tf, tri, r.tmax).is_some()
                        || Fast::intersect_block::<true>(&tf, &blk_f, r.tmax).mask != 0
                        || Watertight::intersect(&tw, tri, r.tmax).is_some()
                        || Watertight::intersect_block::<true>(&tw, &blk_w, r.tmax).mask != 0,
                    sphere.intersect(r, r.tmax).is_some() || wide[0] >> l & 1 == 1,
                    plane.intersect(r, r.tmax).is_some() || wide[1] >> l & 1 == 1,
                    bx.intersect(r, r.tmax).is_some() || wide[2] >> l & 1 == 1,
                ];
                for k in 0..4 {
                    if s[k] {
                        hits[k] += 1;
                        if hits[k] <= 2 {
                            wrong.push(format!(
                                "{}: {r:?}",
                                ["triangle", "sphere", "plane", "box"][k]
                            ));
                        }
                    }
                }
            }
        }
        for w in &wrong {
            eprintln!("bad ray hit: {w}");
        }
        rows.push(Row::new(
            format!("5. NaN/inf/zero-direction rays, primitive tests ({n} rays)"),
            format!(
                "hits: triangle {}, sphere {}, plane {}, box {}",
                hits[0], hits[1], hits[2], hits[3]
            ),
            "no hit",
            hits.iter().all(|&h| h == 0),
        ));
        rows
    })
}

#[test]
fn nan_inf_and_zero_direction_rays() {
    assert_rows(invalid_rays());
}

// ------------------------------------------------- 6. degenerate geometry

/// Depth and bytes of a structure where its type has them (autoref
/// specialisation, as `watertight::Check`).
trait Stats {
    /// `(depth, its limit, bytes)`.
    fn stats(&self) -> Option<(usize, usize, usize)>;
}

impl<T: TriangleTest, const N: usize> Stats for Check<'_, Bvh<T, N>> {
    fn stats(&self) -> Option<(usize, usize, usize)> {
        let b = self.0;
        let mut depth = 0;
        let mut stack = vec![(b.root, 1usize)];
        while let Some((r, d)) = stack.pop() {
            depth = depth.max(d);
            if r.is_inner() && !r.is_empty() {
                for &c in &b.nodes[r.index()].child {
                    if !c.is_empty() {
                        stack.push((c, d + 1));
                    }
                }
            }
        }
        Some((depth, MAX_DEPTH, b.bytes()))
    }
}

impl<T: TriangleTest> Stats for Check<'_, Bvh2Tracer<'_, T>> {
    fn stats(&self) -> Option<(usize, usize, usize)> {
        let b = self.0.bvh;
        Some((bvh2_depth(b), MAX_DEPTH, b.bytes()))
    }
}

impl<T: TriangleTest> Stats for Check<'_, KdTree<T>> {
    fn stats(&self) -> Option<(usize, usize, usize)> {
        let kd = self.0;
        let mut depth = 0;
        let mut stack = vec![(0usize, 1usize)];
        while let Some((i, d)) = stack.pop() {
            depth = depth.max(d);
            let n = &kd.nodes[i];
            if !n.is_leaf() {
                stack.push((i + 1, d + 1));
                stack.push((n.above() as usize, d + 1));
            }
        }
        // The tree's own limit (at most MAX_KD_DEPTH), and the leaf level.
        Some((depth, kd.max_depth + 1, kd.bytes()))
    }
}

impl<T: TriangleTest> Stats for Check<'_, Grid<T>> {
    fn stats(&self) -> Option<(usize, usize, usize)> {
        Some((1, 1, self.0.bytes()))
    }
}

impl<T: TriangleTest> Stats for Check<'_, Grid2<T>> {
    fn stats(&self) -> Option<(usize, usize, usize)> {
        Some((2, 2, self.0.bytes()))
    }
}

trait NoStats {
    fn stats(&self) -> Option<(usize, usize, usize)> {
        None
    }
}

impl<A> NoStats for &Check<'_, A> {}

/// A grid build's insertion work where the structure is a grid (autoref
/// specialisation, as [`Stats`]): `(kept, spent, bound)`, the kept lists'
/// work (`build_work`), the whole build's (`build_work_spent`), and the
/// bound of the kept work: twice `WORK_PER_TRI` per triangle and one per
/// cell for each level (the fine grids of `Grid2` share one more budget).
trait Work {
    fn work(&self, tris: usize) -> Option<(u64, u64, u64)>;
}

impl<T: TriangleTest> Work for Check<'_, Grid<T>> {
    fn work(&self, tris: usize) -> Option<(u64, u64, u64)> {
        let g = self.0;
        let bound = 2 * (WORK_PER_TRI * tris as u64 + g.cell_count() as u64);
        Some((g.build_work(), g.build_work_spent(), bound))
    }
}

impl<T: TriangleTest> Work for Check<'_, Grid2<T>> {
    fn work(&self, tris: usize) -> Option<(u64, u64, u64)> {
        let g = self.0;
        let bound = 2 * (2 * WORK_PER_TRI * tris as u64 + g.cell_count() as u64);
        Some((g.build_work(), g.build_work_spent(), bound))
    }
}

trait NoWork {
    fn work(&self, _tris: usize) -> Option<(u64, u64, u64)> {
        None
    }
}

impl<A> NoWork for &Check<'_, A> {}

/// One grid build on a degenerate mesh: its case and structure, the build
/// seconds (printed only) and its work `(kept, spent, bound)` ([`Work`]).
#[derive(Clone, Debug)]
struct GridBuild {
    case: String,
    name: String,
    secs: f64,
    work: (u64, u64, u64),
}

fn bvh2_depth(b: &strahl::accel::Bvh2) -> usize {
    let mut depth = 0;
    let mut stack = vec![(0usize, 1usize)];
    while let Some((i, d)) = stack.pop() {
        depth = depth.max(d);
        let n = &b.nodes[i];
        if !n.is_leaf() {
            stack.push((n.first as usize, d + 1));
            stack.push((n.first as usize + 1, d + 1));
        }
    }
    depth
}

/// Progress on stderr with `STRAHL_VERBOSE=1`.
fn verbose(msg: &str) {
    if std::env::var_os("STRAHL_VERBOSE").is_some() {
        eprintln!("{msg}");
    }
}

/// The figures of one degenerate mesh over every accelerator.
#[derive(Default)]
struct Degen {
    /// `name: depth/limit, bytes per triangle, build seconds` per structure.
    lines: Vec<String>,
    worst_bytes: (f64, String),
    over_depth: Vec<String>,
    refused: Vec<String>,
    /// The grids' builds (the case is filled in by [`degenerate_row`]).
    grids: Vec<GridBuild>,
    wrong: usize,
    runs: usize,
}

/// Run a build on a rayon pool of its own (all cores) and time it. On the
/// global pool a build's `join` can wait behind another test's long
/// parallel loop (the test harness runs tests side by side): the kd-tree on
/// 100k triangles in one plane took 26 s instead of 0.6 s that way, and the
/// binary BVH 8 s instead of 0.05 s. The cores are still shared with the
/// other tests.
fn timed_build<R: Send>(build: impl FnOnce() -> R + Send) -> (R, f64) {
    strahl::trace::driver::with_threads(0, || {
        let t = Instant::now();
        let r = build();
        (r, t.elapsed().as_secs_f64())
    })
    .expect("a rayon pool")
}

/// Build every accelerator over `mesh` (through the engine, so that a build
/// error is an answer: bounded memory may mean a refusal), validate it, record depth and bytes, and check `rays` against
/// brute force.
// `(&Check(a))`: the borrow picks the specialised impl (autoref).
#[allow(clippy::needless_borrow)]
fn degen_case(mesh: &TriangleMesh, rays: &[Ray]) -> Degen {
    let mut d = Degen::default();
    let t = Instant::now();
    let want = brute_hits::<Watertight>(mesh, rays);
    verbose(&format!(
        "{} tris: brute force {:.2}s",
        mesh.len(),
        t.elapsed().as_secs_f64()
    ));
    let n = mesh.len().max(1) as f64;
    for &kind in AccelKind::ALL {
        if kind == AccelKind::Brute {
            continue;
        }
        let (e, secs) = timed_build(|| {
            Engine::build(
                mesh,
                kind,
                strahl::accel::registry::TriKind::Watertight,
                &BuildOptions::default(),
            )
        });
        let e = match e {
            Ok(e) => e,
            Err(err) => {
                d.refused.push(format!("{}: {err}", kind.name()));
                continue;
            }
        };
        let name = kind.name();
        verbose(&format!("{} tris: {name} built in {secs:.2}s", mesh.len()));
        strahl::dispatch!(e, |a| {
            let t = Instant::now();
            if let Err(m) = (&Check(a)).validate(mesh) {
                d.wrong += 1;
                d.over_depth.push(format!("{name}: invalid: {m}"));
            }
            verbose(&format!(
                "  {name} validated in {:.2}s",
                t.elapsed().as_secs_f64()
            ));
            if let Some(work) = (&Check(a)).work(mesh.len()) {
                d.grids.push(GridBuild {
                    case: String::new(),
                    name: name.to_string(),
                    secs,
                    work,
                });
            }
            if let Some((depth, limit, bytes)) = (&Check(a)).stats() {
                let bpt = bytes as f64 / n;
                d.lines
                    .push(format!("{name} {depth}/{limit} {bpt:.0} B {secs:.2}s"));
                if bpt > d.worst_bytes.0 {
                    d.worst_bytes = (bpt, name.to_string());
                }
                if depth > limit {
                    d.over_depth
                        .push(format!("{name}: depth {depth} > {limit}"));
                }
            }
            // Single rays and packets (streams trace the same kernels).
            for run in [Run::Single, Run::Packet] {
                let t = Instant::now();
                let (h, o) = trace_run(a, rays, run);
                verbose(&format!(
                    "  {name}/{} {:.2}s",
                    run.name(),
                    t.elapsed().as_secs_f64()
                ));
                d.runs += 1;
                for i in 0..rays.len() {
                    if !agree_rel(&h[i], &want[i]) || o[i] != want[i].is_hit() {
                        d.wrong += 1;
                        if d.wrong <= 3 {
                            eprintln!(
                                "{name}/{}: ray {i} {:?}: {:?}, brute force {:?}",
                                run.name(),
                                rays[i],
                                h[i],
                                want[i]
                            );
                        }
                    }
                }
            }
        });
    }
    // The other binary-BVH builders.
    for alg in [
        Algorithm::Sweep,
        Algorithm::MedianPrim,
        Algorithm::MedianSpace,
    ] {
        let opts = BuildOptions {
            algorithm: alg,
            ..Default::default()
        };
        let (b, secs) = timed_build(|| strahl::accel::build::build_mesh(mesh, &opts));
        let b = b.unwrap();
        if let Err(m) = validate_bvh2(&b, mesh) {
            d.wrong += 1;
            d.over_depth
                .push(format!("bvh2 {}: invalid: {m}", alg.name()));
        }
        let depth = bvh2_depth(&b);
        if depth > MAX_DEPTH {
            d.over_depth
                .push(format!("bvh2 {}: depth {depth}", alg.name()));
        }
        let bpt = b.bytes() as f64 / n;
        d.lines.push(format!(
            "bvh2-{} {depth}/{MAX_DEPTH} {bpt:.0} B {secs:.2}s",
            alg.name()
        ));
        let tr = b.tracer::<Watertight>(mesh);
        let h: Vec<Hit> = rays.iter().map(|r| tr.first_hit(r)).collect();
        d.runs += 1;
        d.wrong += (0..rays.len())
            .filter(|&i| !agree_rel(&h[i], &want[i]))
            .count();
    }
    d
}

/// Rays at a mesh: from random points around its box towards random
/// triangles' centroids, and random rays through the box.
fn rays_at_mesh(mesh: &TriangleMesh, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = SplitMix64::new(seed);
    let b = mesh.bounds();
    let c = b.center();
    let size = b.extent().max_element().max(1e-3);
    (0..n)
        .map(|k| {
            let o = c + rng.unit_vector() * (2.0 * size);
            let target = if k % 4 == 3 {
                b.min + b.extent() * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32())
            } else {
                let [p0, p1, p2] = mesh.triangle(rng.below(mesh.len() as u64) as usize);
                (p0 + p1 + p2) / 3.0
            };
            Ray::new(o, (target - o).normalize_or(Vec3::X), 0.0, f32::INFINITY)
        })
        .collect()
}

/// Bytes per triangle promised for every structure on degenerate input.
const BYTES_PER_TRI: f64 = 1024.0;

/// The degenerate meshes: a label, the mesh, the number of rays.
fn degenerate_mesh(k: usize) -> (String, TriangleMesh, usize) {
    let mut rng = SplitMix64::new(9 + k as u64);
    let flat = |rng: &mut SplitMix64, n: usize, z: &dyn Fn(f32, f32) -> f32| {
        let mut m = TriangleMesh::default();
        for i in 0..n {
            let (x, y) = (rng.next_f32(), rng.next_f32());
            for _ in 0..3 {
                let (u, v) = (x + rng.range(-0.01, 0.01), y + rng.range(-0.01, 0.01));
                m.positions.push(Vec3::new(u, v, z(u, v)));
            }
            let k = 3 * i as u32;
            m.indices.push([k, k + 1, k + 2]);
        }
        m
    };
    let million = million_size();
    match k {
        0 => (
            "zero-area and duplicate triangles (degenerate_mix)".into(),
            procedural::degenerate_mix_sized(20_000, 3),
            512,
        ),
        1 => (
            "100k triangles in the plane z = 0.5".into(),
            flat(&mut rng, 100_000, &|_, _| 0.5),
            256,
        ),
        2 => (
            "100k triangles in the plane x + y + z = 1".into(),
            flat(&mut rng, 100_000, &|u, v| 1.0 - u - v),
            256,
        ),
        3 => {
            // Slivers from the shared corner at the origin to the unit sphere.
            let mut fan = TriangleMesh::default();
            fan.positions.push(Vec3::ZERO);
            for i in 0..million {
                let a = rng.unit_vector();
                let b = (a + rng.unit_vector() * 0.02).normalize();
                fan.positions.push(a);
                fan.positions.push(b);
                fan.indices.push([0, 2 * i as u32 + 1, 2 * i as u32 + 2]);
            }
            (
                format!("{} triangles sharing one corner (a fan)", pow2(million)),
                fan,
                64,
            )
        }
        4 => (
            format!("{} copies of one triangle", pow2(million)),
            TriangleMesh::new(
                vec![
                    Vec3::ZERO,
                    Vec3::new(1.0, 0.0, 0.25),
                    Vec3::new(0.0, 1.0, 0.5),
                ],
                vec![[0, 1, 2]; million],
            ),
            32,
        ),
        _ => (
            format!("{} triangles with every corner at one point", pow2(million)),
            TriangleMesh::new(vec![Vec3::splat(0.5)], vec![[0, 0, 0]; million]),
            32,
        ),
    }
}

/// The size of the meshes that share one point: 2^16 triangles, or the
/// issue's 2^20 with `STRAHL_EDGES_FULL=1` (the promises are the same:
/// depth, bytes per triangle, validity, agreement, and the grids' work per
/// triangle, none of which grows with the size; the full size adds a few
/// minutes).
fn million_size() -> usize {
    match std::env::var("STRAHL_EDGES_FULL").as_deref() {
        Ok("1") => 1 << 20,
        _ => 1 << 16,
    }
}

/// `2^k` for a power of two.
fn pow2(n: usize) -> String {
    format!("2^{}", n.trailing_zeros())
}

/// One degenerate mesh over every accelerator, as a table row, with its
/// grids' builds.
fn degenerate_row(k: usize) -> (Row, Vec<GridBuild>) {
    let (label, mesh, nrays) = degenerate_mesh(k);
    let rays = rays_at_mesh(&mesh, nrays, 100 + k as u64);
    let d = degen_case(&mesh, &rays);
    for l in &d.over_depth {
        eprintln!("{label}: {l}");
    }
    let ok = d.wrong == 0 && d.over_depth.is_empty() && d.worst_bytes.0 <= BYTES_PER_TRI;
    let mut figure = format!(
        "{} wrong in {} runs of {} rays; depth/limit, bytes per triangle, build: {}",
        d.wrong,
        d.runs,
        rays.len(),
        d.lines.join(", ")
    );
    if !d.refused.is_empty() {
        figure.push_str(&format!("; refused: {}", d.refused.join("; ")));
    }
    let row = Row::new(
        format!("6. {label} ({} triangles)", mesh.len()),
        figure,
        "depth within each limit, ≤ 1 KiB per triangle, valid, agrees with brute force",
        ok,
    );
    let grids = d
        .grids
        .into_iter()
        .map(|g| GridBuild {
            case: row.case.clone(),
            ..g
        })
        .collect();
    (row, grids)
}

/// Zero-area triangles, duplicates, all triangles in one plane, and 2^16
/// (2^20 with `STRAHL_EDGES_FULL=1`) triangles sharing one point (a fan around a shared corner, one
/// triangle repeated, every corner at the same point): builds stay within
/// their depth limits and a bounded number of bytes per triangle (or refuse
/// with an error), every tree validates, and queries agree with brute force.
fn degenerate() -> &'static [Row] {
    once!({
        let mut rows = degenerate_small().to_vec();
        rows.extend_from_slice(degenerate_million());
        rows
    })
}

fn degenerate_small() -> &'static [Row] {
    once!((0..3).map(|k| degenerate_row(k).0).collect())
}

/// The rows of the meshes that share one point, and their grids' builds.
type Million = (Vec<Row>, Vec<GridBuild>);

fn million() -> &'static Million {
    static CELL: OnceLock<Million> = OnceLock::new();
    CELL.get_or_init(|| {
        let mut m = Million::default();
        for k in 3..6 {
            let (row, grids) = degenerate_row(k);
            m.1.extend(grids);
            m.0.push(row);
        }
        m
    })
}

fn degenerate_million() -> &'static [Row] {
    &million().0
}

#[test]
fn degenerate_small_meshes() {
    assert_rows(degenerate_small());
}

#[test]
fn degenerate_million_triangles_sharing_a_point() {
    assert_rows(degenerate_million());
}

/// The grid builds on the meshes that share one point are held to their
/// work. They used to visit every cell of each triangle's bounding box (and
/// test the triangle against it) before the reference limit could refuse,
/// so their time grew with the sum of the boxes' cells: on fans of 2^12,
/// 2^14 and 2^16 slivers the grid took 0.1, 0.9 and 10.6 s and the
/// two-level grid 0.5, 18 and 186 s, and 2^20 copies of one triangle ran
/// for over 10 minutes. Now a large box is narrowed to the triangle's rows,
/// and the resolution is lowered until the insertion work is within
/// `WORK_PER_TRI` per triangle (src/accel/grid): the kept lists' work,
/// counted while filling them, is at most twice that budget and one per
/// cell (the fill stops past twice; [`Work`]), and the whole build, the
/// resolutions tried and given up included, at most twice that bound (at
/// 2^16 and 2^20 it spends less than the bound). The seconds are printed as
/// information.
#[test]
fn degenerate_grids_are_held_to_their_work() {
    let grids = &million().1;
    assert_eq!(
        grids.len(),
        6,
        "grid and grid2 on each mesh sharing one point"
    );
    for g in grids {
        let (kept, spent, bound) = g.work;
        eprintln!(
            "{}: {} built in {:.2} s, insertion work {kept} kept, {spent} spent, bound {bound}",
            g.case, g.name, g.secs
        );
        assert!(kept > 0, "{}: {}: no work counted", g.case, g.name);
        assert!(
            kept <= bound,
            "{}: {}: insertion work {kept} > {bound}",
            g.case,
            g.name
        );
        assert!(
            spent >= kept && spent <= 2 * bound,
            "{}: {}: build spent {spent} for a bound of {bound}",
            g.case,
            g.name
        );
    }
}

// ------------------------------------------- 7. needles and fans: t accuracy

/// The unit roundoff of f32 and `γ_k = k u / (1 - k u)` (Higham).
const U: f64 = f32::EPSILON as f64 / 2.0;
fn gamma(k: f64) -> f64 {
    k * U / (1.0 - k * U)
}

/// A cone of `n` slivers: apex at `apex`, base circle of `radius` around
/// `base` in the plane `y = base.y`. For a small radius every triangle is a
/// needle, all sharing the apex (a finely tessellated cone or a fan).
fn cone(n: usize, apex: Vec3, base: Vec3, radius: f32) -> TriangleMesh {
    let mut v = vec![apex];
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        v.push(
            base + Vec3::new(
                (radius as f64 * a.cos()) as f32,
                0.0,
                (radius as f64 * a.sin()) as f32,
            ),
        );
    }
    let f = (0..n as u32)
        .map(|i| [0, 1 + i, 1 + (i + 1) % n as u32])
        .collect();
    TriangleMesh::new(v, f)
}

/// A planar fan of `n` slivers around `centre` in a tilted plane.
fn flat_fan(n: usize, centre: Vec3, radius: f32) -> TriangleMesh {
    let (e1, e2) = (
        Vec3::new(1.0, 0.3, 0.1).normalize(),
        Vec3::new(-0.2, 0.4, 1.0).normalize(),
    );
    let mut v = vec![centre];
    for i in 0..n {
        let a = std::f32::consts::TAU * i as f32 / n as f32;
        v.push(centre + radius * (a.cos() * e1 + a.sin() * e2));
    }
    let f = (0..n as u32)
        .map(|i| [0, 1 + i, 1 + (i + 1) % n as u32])
        .collect();
    TriangleMesh::new(v, f)
}

/// `n` free needles: length 1 to 10, width from 1e-3 down to 1e-6 of the
/// length, in random directions around `centre`.
fn needles(n: usize, centre: Vec3, rng: &mut SplitMix64) -> TriangleMesh {
    let mut v = Vec::new();
    let mut f = Vec::new();
    for i in 0..n {
        let dir = |rng: &mut SplitMix64| {
            Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            )
            .normalize()
        };
        let p0 = centre + 5.0 * dir(rng);
        let along = dir(rng);
        let len = rng.range(1.0, 10.0);
        let side = along.cross(dir(rng)).normalize();
        let w = len * 10f32.powf(-3.0 - 3.0 * (i % 4) as f32 / 3.0);
        let k = v.len() as u32;
        v.extend([p0, p0 + len * along, p0 + len * along + w * side]);
        f.push([k, k + 1, k + 2]);
    }
    TriangleMesh::new(v, f)
}

/// Rays at random points inside random triangles of `mesh`, from 0.5 to 20
/// away, at angles to the plane whose cosine is at least 0.05.
fn rays_at_slivers(mesh: &TriangleMesh, n: usize, rng: &mut SplitMix64) -> Vec<Ray> {
    let mut rays = Vec::with_capacity(n);
    while rays.len() < n {
        let i = (rng.next_u64() % mesh.len() as u64) as usize;
        let p = mesh.triangle(i).map(|q| q.as_dvec3());
        let nrm = (p[1] - p[0]).cross(p[2] - p[0]);
        if nrm.length() == 0.0 {
            continue;
        }
        let nrm = nrm.normalize();
        let (a, b) = (rng.range(0.1, 0.8) as f64, rng.range(0.1, 0.8) as f64);
        let (a, b) = if a + b > 0.9 {
            (0.9 - a, 0.9 - b)
        } else {
            (a, b)
        };
        let target = p[0] + a * (p[1] - p[0]) + b * (p[2] - p[0]);
        let d = DVec3::new(
            rng.range(-1.0, 1.0) as f64,
            rng.range(-1.0, 1.0) as f64,
            rng.range(-1.0, 1.0) as f64,
        );
        if d.length() < 0.1 {
            continue;
        }
        let d = d.normalize();
        if d.dot(nrm).abs() < 0.05 {
            continue;
        }
        let dist = rng.range(0.5, 20.0) as f64;
        let o = target - d * dist;
        let scale = 10f64.powf(rng.range(-1.0, 1.0) as f64);
        rays.push(Ray::new(
            o.as_vec3(),
            (d * scale).as_vec3(),
            0.0,
            f32::INFINITY,
        ));
    }
    rays
}

/// The plane's `t` in f64 for the f32 ray and corners, and the cosine of
/// the ray's angle to the plane's normal.
fn plane_t_ref(r: &Ray, p: [Vec3; 3]) -> (f64, f64) {
    let p = p.map(|q| q.as_dvec3());
    let (o, d) = (r.org.as_dvec3(), r.dir.as_dvec3());
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    (
        n.dot(p[0] - o) / n.dot(d),
        n.dot(d) / (n.length() * d.length()),
    )
}

/// The 2013 paper's `t` (sheared barycentrics, no FMA), for the figure of
/// what the plane equation replaced.
fn wbw_t(r: &Ray, p: [Vec3; 3]) -> f32 {
    let d = r.dir;
    let a = d.abs();
    let kz = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
    if d[kz] < 0.0 {
        std::mem::swap(&mut kx, &mut ky);
    }
    let (sx, sy, sz) = (d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
    let q = p.map(|q| q - r.org);
    let xy = |q: Vec3| (q[kx] - sx * q[kz], q[ky] - sy * q[kz], sz * q[kz]);
    let ((ax, ay, az), (bx, by, bz), (cx, cy, cz)) = (xy(q[0]), xy(q[1]), xy(q[2]));
    let (u, v, w) = (cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax);
    (u * az + v * bz + w * cz) / (u + v + w)
}

#[derive(Default)]
struct TAcc {
    rays: usize,
    hits: usize,
    /// Hits whose triangle or `t` differs between the wide BVH (single
    /// rays, packets) and brute force.
    mismatch: usize,
    max_rel: f64,
    max_ratio: f64,
    old_max_rel: f64,
    old_over: usize,
}

/// `t` of every hit against the f64 plane and the bound
/// `|Δt|/t ≤ (γ11 |p0 - o| / (t |d|) + γ11) / |cos θ| + u` (the
/// octahedral normal's direction is within 6 u, the rest as before: a
/// rounding for `p0 - o`, the dot products' products and sums, the division).
fn t_accuracy(mesh: &TriangleMesh, rays: &[Ray], acc: &mut TAcc) {
    let bvh = Bvh4::<Watertight>::build(mesh, &BuildOptions::default()).unwrap();
    let brute = Brute::<Watertight>::new(mesh);
    for chunk in rays.chunks(8) {
        let mut packet = [Hit::MISS; 8];
        Intersector::trace8::<false>(&bvh, &Packet8::new(chunk), &mut packet);
        for (r, hp) in chunk.iter().zip(packet) {
            acc.rays += 1;
            let h = bvh.first_hit(r);
            let hb = brute.first_hit(r);
            if h.prim != hb.prim
                || h.t.to_bits() != hb.t.to_bits()
                || h.prim != hp.prim
                || h.t.to_bits() != hp.t.to_bits()
            {
                acc.mismatch += 1;
            }
            if !h.is_hit() {
                continue;
            }
            acc.hits += 1;
            let tri = mesh.triangle(h.prim as usize);
            let (t_ref, cos) = plane_t_ref(r, tri);
            let rel = (h.t as f64 - t_ref).abs() / t_ref.abs();
            let a = (tri[0].as_dvec3() - r.org.as_dvec3()).length();
            let bound = (gamma(11.0) * a / (t_ref.abs() * r.dir.as_dvec3().length()) + gamma(11.0))
                / cos.abs()
                + U;
            acc.max_rel = acc.max_rel.max(rel);
            acc.max_ratio = acc.max_ratio.max(rel / bound);
            let old = (wbw_t(r, tri) as f64 - t_ref).abs() / t_ref.abs();
            acc.old_max_rel = acc.old_max_rel.max(old);
            acc.old_over += (old > bound) as usize;
        }
    }
}

fn needles_and_fans() -> &'static [Row] {
    once!({
        let mut rng = SplitMix64::new(77);
        let cases: Vec<(String, TriangleMesh)> = vec![
            (
                "cone of 4096 needles (length 2, base radius 0.01, aspect ~1.3e5)".into(),
                cone(
                    4096,
                    Vec3::new(1.5, 2.0, -0.5),
                    Vec3::new(1.5, 0.0, -0.5),
                    0.01,
                ),
            ),
            (
                "flat fan of 8192 slivers (radius 3, tilted, off the origin)".into(),
                flat_fan(8192, Vec3::new(5.0, -3.0, 2.0), 3.0),
            ),
            (
                "2000 free needles, width 1e-3 to 1e-6 of their length".into(),
                needles(2000, Vec3::new(-4.0, 1.0, 3.0), &mut rng),
            ),
        ];
        cases
            .iter()
            .map(|(name, mesh)| {
                let rays = rays_at_slivers(mesh, 4000, &mut rng);
                let mut acc = TAcc::default();
                t_accuracy(mesh, &rays, &mut acc);
                Row::new(
                    format!("7. {name} ({} rays, {} hits)", acc.rays, acc.hits),
                    format!(
                        "max |Δt|/t = {:.2} ε, at most {:.2} of the bound; the 2013 barycentric t: max {:.2} ε, {} hits beyond the bound; {} answers differ between bvh4 single, packet and brute force",
                        acc.max_rel / EPS,
                        acc.max_ratio,
                        acc.old_max_rel / EPS,
                        acc.old_over,
                        acc.mismatch
                    ),
                    "|Δt|/t ≤ (γ11 |p0 − o| / (t |d|) + γ11) / |cos θ| + u for every hit; modes agree bit for bit",
                    acc.hits * 2 > acc.rays && acc.max_ratio <= 1.0 && acc.mismatch == 0,
                )
            })
            .collect()
    })
}

#[test]
fn watertight_t_on_needles_and_fans() {
    let rows = needles_and_fans();
    for r in rows {
        eprintln!("{}: {}", r.case, r.figure);
    }
    assert_rows(rows);
}
