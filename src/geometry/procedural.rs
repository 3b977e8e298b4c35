//! Deterministic procedural triangle meshes for tests, benches and the CLI's
//! built-in scenes.
//!
//! Every builder is a pure function of its arguments (random ones draw from
//! [`SplitMix64`], Steele, Lea, Flood, "Fast Splittable Pseudorandom Number
//! Generators", OOPSLA 2014), so a name and a seed identify a mesh exactly on
//! every machine. Sizes are clamped so that indices fit in `u32` and no
//! builder panics on any argument.
//!
//! - [`icosphere`]: the icosahedron subdivided `s` times, `20·4^s` triangles,
//!   edge midpoints cached so neighbours share exact vertices (closed).
//! - [`triangle_soup`]: independent random triangles of varied size.
//! - [`terrain`]: a height field on an `n × n` grid, `2(n-1)²` triangles.
//! - [`degenerate_mix`]: normal triangles mixed with zero-area and duplicate
//!   ones.
//! - [`quad_grid`]: unit quads in the three coordinate planes, integer
//!   coordinates, for axis-parallel rays with `±0` components.
//! - [`box_mesh`]: a closed, welded, tessellated box.

use crate::math::rng::SplitMix64;
use glam::Vec3;
use std::collections::HashMap;

use super::TriangleMesh;

/// The largest subdivision level [`icosphere`] builds (20 971 520 triangles).
pub const MAX_ICOSPHERE_SUBDIVISIONS: u32 = 10;
/// The most triangles [`triangle_soup`] builds.
pub const MAX_SOUP: usize = 1 << 26;
/// The largest grid side [`terrain`] builds (33 554 432 triangles).
pub const MAX_TERRAIN: usize = 4097;
/// The largest grid side [`quad_grid`] builds (25 165 824 triangles).
pub const MAX_QUAD_GRID: usize = 2048;
/// The finest subdivision [`box_mesh`] builds (12 582 912 triangles).
pub const MAX_BOX_SUBDIV: u32 = 1024;
/// The most normal triangles [`degenerate_mix_sized`] builds.
pub const MAX_DEGENERATE: usize = 1 << 24;

/// A closed icosphere: the regular icosahedron (12 vertices, 20 faces) with
/// every triangle split into 4 at its edge midpoints, `subdivisions` times,
/// and the midpoints pushed out onto the sphere. Midpoints are cached per edge,
/// so the two triangles at an edge share its vertex: `20·4^s` triangles and
/// `10·4^s + 2` vertices. Counter-clockwise seen from outside; centred at
/// the origin with radius `|radius|`. `subdivisions` is clamped to
/// [`MAX_ICOSPHERE_SUBDIVISIONS`].
pub fn icosphere(subdivisions: u32, radius: f32) -> TriangleMesh {
    let g = (1.0 + 5.0f32.sqrt()) * 0.5;
    let mut pos: Vec<Vec3> = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ]
    .into_iter()
    .map(|p| Vec3::from(p).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions.min(MAX_ICOSPHERE_SUBDIVISIONS) {
        let mut cache: HashMap<(u32, u32), u32> = HashMap::with_capacity(tris.len() * 3 / 2);
        let mut mid = |a: u32, b: u32, pos: &mut Vec<Vec3>| -> u32 {
            let key = (a.min(b), a.max(b));
            *cache.entry(key).or_insert_with(|| {
                let p = ((pos[key.0 as usize] + pos[key.1 as usize]) * 0.5).normalize();
                pos.push(p);
                (pos.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(tris.len() * 4);
        for &[a, b, c] in &tris {
            let ab = mid(a, b, &mut pos);
            let bc = mid(b, c, &mut pos);
            let ca = mid(c, a, &mut pos);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    let r = radius.abs();
    for p in &mut pos {
        *p *= r;
    }
    TriangleMesh::new(pos, tris)
}

/// `n` independent random triangles inside the unit box `[0, 1]³`, sizes
/// log-uniform between 0.001 and 0.2 (corners within a cube of that half
/// side around a random centre), no vertices shared. `n` is clamped to
/// [`MAX_SOUP`].
pub fn triangle_soup(n: usize, seed: u64) -> TriangleMesh {
    let n = n.min(MAX_SOUP);
    let mut rng = SplitMix64::new(seed);
    let mut pos = Vec::with_capacity(3 * n);
    let mut tris = Vec::with_capacity(n);
    for i in 0..n {
        let [a, b, c] = random_triangle(&mut rng);
        pos.extend_from_slice(&[a, b, c]);
        let k = 3 * i as u32;
        tris.push([k, k + 1, k + 2]);
    }
    TriangleMesh::new(pos, tris)
}

/// One triangle of the soup: half size `s` log-uniform in `[0.001, 0.2)`.
fn random_triangle(rng: &mut SplitMix64) -> [Vec3; 3] {
    let s = 10f32.powf(rng.range(-3.0, -0.7));
    let center = rng.point_in(Vec3::splat(s), Vec3::splat(1.0 - s));
    [0; 3].map(|_| {
        (center + rng.point_in(Vec3::splat(-s), Vec3::splat(s))).clamp(Vec3::ZERO, Vec3::ONE)
    })
}

/// A height field over `[0, 1]²` in x and y, height `z` a seeded sum of six
/// sine waves (amplitudes 0.08/k) plus a little noise; `n × n` shared
/// vertices and `2(n-1)²` triangles, counter-clockwise seen from `+z`. Empty
/// for `n < 2`; `n` is clamped to [`MAX_TERRAIN`].
pub fn terrain(n: usize, seed: u64) -> TriangleMesh {
    let n = n.min(MAX_TERRAIN);
    if n < 2 {
        return TriangleMesh::default();
    }
    let mut rng = SplitMix64::new(seed);
    let waves: Vec<(f32, f32, Vec3)> = (1..=6)
        .map(|k| {
            let amp = 0.08 / k as f32;
            let freq = k as f32 * std::f32::consts::TAU * rng.range(0.5, 1.5);
            let ang = rng.range(0.0, std::f32::consts::TAU);
            let phase = rng.range(0.0, std::f32::consts::TAU);
            (
                amp,
                phase,
                Vec3::new(freq * ang.cos(), freq * ang.sin(), 0.0),
            )
        })
        .collect();
    let scale = 1.0 / (n - 1) as f32;
    let mut pos = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (i as f32 * scale, j as f32 * scale);
            let z = waves
                .iter()
                .map(|&(amp, phase, k)| amp * (k.x * x + k.y * y + phase).sin())
                .sum::<f32>()
                + 0.002 * rng.range(-1.0, 1.0);
            pos.push(Vec3::new(x, y, z));
        }
    }
    let mut tris = Vec::with_capacity(2 * (n - 1) * (n - 1));
    let idx = |i: usize, j: usize| (j * n + i) as u32;
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let (v00, v10, v01, v11) = (idx(i, j), idx(i + 1, j), idx(i, j + 1), idx(i + 1, j + 1));
            tris.push([v00, v10, v11]);
            tris.push([v00, v11, v01]);
        }
    }
    TriangleMesh::new(pos, tris)
}

/// Append three new vertices and return their indices.
fn push(pos: &mut Vec<Vec3>, ps: [Vec3; 3]) -> [u32; 3] {
    let k = pos.len() as u32;
    pos.extend_from_slice(&ps);
    [k, k + 1, k + 2]
}

/// How many triangles of each kind [`degenerate_mix_sized`] makes for `n`
/// normal ones: `(normal, repeated corners, collinear, duplicates)`.
pub fn degenerate_counts(n: usize) -> (usize, usize, usize, usize) {
    let n = n.min(MAX_DEGENERATE);
    (n, n / 2, n / 2, n / 4)
}

/// [`degenerate_mix_sized`] with 300 normal triangles (675 in all).
pub fn degenerate_mix(seed: u64) -> TriangleMesh {
    degenerate_mix_sized(300, seed)
}

/// `n` normal soup triangles (non-zero area) mixed, in a seeded random order,
/// with `n/2` zero-area ones with repeated corners (the same index twice or
/// three times, or the same position in distinct vertices), `n/2` zero-area
/// ones with three distinct collinear corners (on dyadic grid points, so that
/// they are collinear exactly in f32; some on axis-parallel lines), and `n/4`
/// exact duplicates of normal triangles (half reusing the same indices, half
/// copying the positions). See [`degenerate_counts`]; `n` is clamped to
/// [`MAX_DEGENERATE`].
pub fn degenerate_mix_sized(n: usize, seed: u64) -> TriangleMesh {
    let (n, n_rep, n_col, n_dup) = degenerate_counts(n);
    let mut rng = SplitMix64::new(seed);
    let mut pos: Vec<Vec3> = Vec::with_capacity(3 * (n + n_rep + n_col + n_dup));
    let mut tris: Vec<[u32; 3]> = Vec::with_capacity(n + n_rep + n_col + n_dup);
    for _ in 0..n {
        let t = loop {
            let t = random_triangle(&mut rng);
            if (t[1] - t[0]).cross(t[2] - t[0]) != Vec3::ZERO {
                break t;
            }
        };
        let ids = push(&mut pos, t);
        tris.push(ids);
    }
    let pick = |rng: &mut SplitMix64| rng.below(n as u64) as usize;
    for i in 0..n_rep {
        let [a, b, _] = tris[pick(&mut rng)];
        let t = match i % 4 {
            0 => [a, a, b],
            1 => [b, a, b],
            2 => [a, a, a],
            _ => {
                let p = pos[a as usize];
                let q = pos[b as usize];
                let ps = [[p, p, q], [p, q, q], [p, p, p]][rng.below(3) as usize];
                push(&mut pos, ps)
            }
        };
        tris.push(t);
    }
    for i in 0..n_col {
        let grid = |rng: &mut SplitMix64, lo: i64, hi: i64| {
            (lo + rng.below((hi - lo) as u64) as i64) as f32 / 1024.0
        };
        let base = Vec3::new(
            grid(&mut rng, 0, 1024),
            grid(&mut rng, 0, 1024),
            grid(&mut rng, 0, 1024),
        );
        let mut step = Vec3::new(
            grid(&mut rng, -64, 64),
            grid(&mut rng, -64, 64),
            grid(&mut rng, -64, 64),
        );
        if i % 3 == 0 {
            // Axis-parallel line.
            let keep = rng.below(3) as usize;
            let s = step[keep];
            step = Vec3::ZERO;
            step[keep] = if s == 0.0 { 1.0 / 64.0 } else { s };
        } else if step == Vec3::ZERO {
            step.x = 1.0 / 64.0;
        }
        // Corners at 0, 1 and 3 steps (all exact: small multiples of 2^-10),
        // in a random order so the middle point is sometimes first.
        let mut ps = [base, base + step, base + step * 3.0];
        let r = rng.below(6) as usize;
        ps.rotate_left(r % 3);
        if r >= 3 {
            ps.swap(1, 2);
        }
        let ids = push(&mut pos, ps);
        tris.push(ids);
    }
    for i in 0..n_dup {
        let src = tris[pick(&mut rng)];
        let t = if i % 2 == 0 {
            src
        } else {
            let ps = src.map(|k| pos[k as usize]);
            push(&mut pos, ps)
        };
        tris.push(t);
    }
    // Fisher–Yates: interleave the kinds.
    for i in (1..tris.len()).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        tris.swap(i, j);
    }
    TriangleMesh::new(pos, tris)
}

/// Three `n × n` grids of unit quads (two triangles each, `6n²` triangles),
/// one in each coordinate plane `z = 0`, `x = 0`, `y = 0`, each spanning
/// `[-⌊n/2⌋, n - ⌊n/2⌋]` in its two axes, with integer (exact) coordinates
/// and vertices shared within each grid. Aim axis-parallel rays with `±0`
/// components at edges and vertices. The grid in the plane of axis `a` faces
/// `+a` (counter-clockwise seen from there). `n` is clamped to
/// [`MAX_QUAD_GRID`].
pub fn quad_grid(n: usize) -> TriangleMesh {
    let n = n.min(MAX_QUAD_GRID);
    let mut mesh = TriangleMesh::default();
    if n == 0 {
        return mesh;
    }
    let half = (n / 2) as f32;
    let m = n + 1;
    for axis in [2usize, 0, 1] {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let base = mesh.positions.len() as u32;
        for j in 0..m {
            for i in 0..m {
                let mut p = Vec3::ZERO;
                p[u] = i as f32 - half;
                p[v] = j as f32 - half;
                mesh.positions.push(p);
            }
        }
        let idx = |i: usize, j: usize| base + (j * m + i) as u32;
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
                mesh.indices.push([a, b, c]);
                mesh.indices.push([a, c, d]);
            }
        }
    }
    mesh
}

/// A closed box `[min, max]` with each face split into `subdiv × subdiv`
/// quads (two triangles each, `12 subdiv²` triangles), vertices welded across
/// faces and edges (`6 subdiv² + 2` of them), counter-clockwise seen from
/// outside. The corners are `min` and `max` exactly. `subdiv` is clamped to
/// `1..=`[`MAX_BOX_SUBDIV`].
pub fn box_mesh(min: Vec3, max: Vec3, subdiv: u32) -> TriangleMesh {
    let s = subdiv.clamp(1, MAX_BOX_SUBDIV);
    let coord = |axis: usize, l: u32| -> f32 {
        if l == 0 {
            min[axis]
        } else if l == s {
            max[axis]
        } else {
            min[axis] + (max[axis] - min[axis]) * (l as f32 / s as f32)
        }
    };
    let mut mesh = TriangleMesh::default();
    let mut ids: HashMap<[u32; 3], u32> = HashMap::new();
    let mut vertex = |key: [u32; 3], mesh: &mut TriangleMesh| -> u32 {
        *ids.entry(key).or_insert_with(|| {
            mesh.positions.push(Vec3::new(
                coord(0, key[0]),
                coord(1, key[1]),
                coord(2, key[2]),
            ));
            (mesh.positions.len() - 1) as u32
        })
    };
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [0, s] {
            for j in 0..s {
                for i in 0..s {
                    let corner = |di: u32, dj: u32| {
                        let mut k = [0u32; 3];
                        k[axis] = side;
                        k[u] = i + di;
                        k[v] = j + dj;
                        k
                    };
                    let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)]
                        .map(|k| vertex(k, &mut mesh));
                    // (u, v) counter-clockwise faces +axis: keep it on the max
                    // side, reverse it on the min side.
                    if side == s {
                        mesh.indices.push([q[0], q[1], q[2]]);
                        mesh.indices.push([q[0], q[2], q[3]]);
                    } else {
                        mesh.indices.push([q[0], q[2], q[1]]);
                        mesh.indices.push([q[0], q[3], q[2]]);
                    }
                }
            }
        }
    }
    mesh
}

/// The names [`by_name`] knows.
pub const NAMES: &[&str] = &[
    "icosphere",
    "soup",
    "terrain",
    "degenerate",
    "quads",
    "box",
    "stadium",
];

/// The "teapot in a stadium": a detailed icosphere (5 subdivisions, radius
/// 0.01, 20 480 triangles) at the centre of a box 100 units wide of few
/// triangles (a box mesh with 2 subdivisions, 48 triangles).
pub fn stadium() -> TriangleMesh {
    let mut m = box_mesh(Vec3::splat(-50.0), Vec3::splat(50.0), 2);
    m.append(&icosphere(5, 0.01));
    m
}

/// A built-in mesh of 20k–82k triangles by name (see [`NAMES`]), with fixed
/// seeds: `icosphere` (6 subdivisions, 81 920), `soup` (50 000), `terrain`
/// (160², 50 562), `degenerate` (16 000 normal, 36 000 in all), `quads`
/// (n = 90, 48 600), `box` (64 subdivisions, 49 152). `None` for other names.
pub fn by_name(name: &str) -> Option<TriangleMesh> {
    Some(match name {
        "icosphere" => icosphere(6, 1.0),
        "soup" => triangle_soup(50_000, 1),
        "terrain" => terrain(160, 1),
        "degenerate" => degenerate_mix_sized(16_000, 1),
        "quads" => quad_grid(90),
        "box" => box_mesh(Vec3::splat(-1.0), Vec3::splat(1.0), 64),
        "stadium" => stadium(),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every undirected edge used by exactly two triangles, and each directed
    /// edge by exactly one (consistent orientation).
    fn assert_closed(m: &TriangleMesh) {
        let mut undirected: HashMap<(u32, u32), u32> = HashMap::new();
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &m.indices {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                assert_ne!(a, b, "repeated index in {t:?}");
                *undirected.entry((a.min(b), a.max(b))).or_default() += 1;
                *directed.entry((a, b)).or_default() += 1;
            }
        }
        assert!(
            undirected.values().all(|&c| c == 2),
            "an edge not shared by exactly two triangles"
        );
        assert!(
            directed.values().all(|&c| c == 1),
            "inconsistent orientation"
        );
        // Euler characteristic of a sphere: V - E + F = 2 (all vertices used).
        let v = m.positions.len() as i64;
        assert_eq!(v - undirected.len() as i64 + m.len() as i64, 2);
    }

    fn assert_outward(m: &TriangleMesh, center: Vec3) {
        for i in 0..m.len() {
            let [a, b, c] = m.triangle(i);
            let centroid = (a + b + c) / 3.0;
            assert!(
                m.geometric_normal(i).dot(centroid - center) > 0.0,
                "triangle {i} faces inwards"
            );
        }
    }

    fn same(a: &TriangleMesh, b: &TriangleMesh) -> bool {
        a.indices == b.indices
            && a.positions.len() == b.positions.len()
            && a.positions
                .iter()
                .zip(&b.positions)
                .all(|(p, q)| p.to_array().map(f32::to_bits) == q.to_array().map(f32::to_bits))
    }

    #[test]
    fn splitmix_is_deterministic_and_in_range() {
        // The reference sequence of SplitMix64 for seed 0.
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        let mut r = SplitMix64::new(42);
        for _ in 0..10_000 {
            let x = r.next_f32();
            assert!((0.0..1.0).contains(&x));
            assert!(r.below(7) < 7);
        }
        assert_eq!(r.below(0), 0);
    }

    #[test]
    fn icosphere_counts_closed_on_sphere() {
        for s in 0..=4 {
            let m = icosphere(s, 2.5);
            assert_eq!(m.len(), 20 * 4usize.pow(s));
            assert_eq!(
                m.positions.len(),
                10 * 4usize.pow(s) + 2,
                "midpoints welded"
            );
            assert_closed(&m);
            assert_outward(&m, Vec3::ZERO);
            for p in &m.positions {
                assert!((p.length() - 2.5).abs() <= 2.5 * 1e-6, "{p:?}");
            }
        }
        assert_eq!(
            icosphere(99, 1.0).len(),
            20 * 4usize.pow(MAX_ICOSPHERE_SUBDIVISIONS)
        );
    }

    #[test]
    fn box_mesh_counts_closed_exact_corners() {
        for (s, lo, hi) in [
            (1, Vec3::ZERO, Vec3::ONE),
            (3, Vec3::new(-1.0, 0.5, 2.0), Vec3::new(0.25, 4.0, 2.125)),
            (8, Vec3::splat(-1.0), Vec3::splat(1.0)),
        ] {
            let m = box_mesh(lo, hi, s);
            assert_eq!(m.len(), 12 * (s * s) as usize);
            assert_eq!(m.positions.len(), 6 * (s * s) as usize + 2);
            assert_closed(&m);
            assert_outward(&m, (lo + hi) * 0.5);
            let b = m.bounds();
            assert_eq!((b.min, b.max), (lo, hi));
            for p in &m.positions {
                let on_face = (0..3).any(|a| p[a] == lo[a] || p[a] == hi[a]);
                assert!(on_face, "{p:?} is not on the surface");
            }
        }
        assert_eq!(box_mesh(Vec3::ZERO, Vec3::ONE, 0).len(), 12);
    }

    #[test]
    fn soup_counts_bounds_sizes_determinism() {
        let m = triangle_soup(5000, 7);
        assert_eq!(m.len(), 5000);
        assert_eq!(m.positions.len(), 15_000);
        assert!(
            m.positions
                .iter()
                .all(|p| p.cmpge(Vec3::ZERO).all() && p.cmple(Vec3::ONE).all())
        );
        let ext: Vec<f32> = (0..m.len())
            .map(|i| m.triangle_bounds(i).extent().max_element())
            .collect();
        let (lo, hi) = ext
            .iter()
            .fold((f32::INFINITY, 0.0f32), |(l, h), &e| (l.min(e), h.max(e)));
        assert!(hi > 50.0 * lo, "sizes vary: {lo} .. {hi}");
        assert!(same(&m, &triangle_soup(5000, 7)));
        assert!(!same(&m, &triangle_soup(5000, 8)));
        assert!(triangle_soup(0, 1).is_empty());
    }

    #[test]
    fn terrain_counts_shared_vertices_determinism() {
        for n in [2usize, 3, 17, 64] {
            let m = terrain(n, 3);
            assert_eq!(m.len(), 2 * (n - 1) * (n - 1));
            assert_eq!(m.positions.len(), n * n);
            for i in 0..m.len() {
                assert!(m.geometric_normal(i).z > 0.0, "faces +z");
            }
        }
        let m = terrain(17, 3);
        // An interior vertex is shared by 6 triangles.
        let uses = m
            .indices
            .iter()
            .flatten()
            .filter(|&&k| k == 5 * 17 + 5)
            .count();
        assert_eq!(uses, 6);
        assert!(same(&m, &terrain(17, 3)));
        assert!(!same(&m, &terrain(17, 4)));
        assert!(terrain(0, 1).is_empty() && terrain(1, 1).is_empty());
    }

    #[test]
    fn degenerate_mix_has_the_promised_kinds() {
        let m = degenerate_mix(9);
        let (n, rep, col, dup) = degenerate_counts(300);
        assert_eq!(m.len(), n + rep + col + dup);
        let zero_area = (0..m.len())
            .filter(|&i| m.geometric_normal(i) == Vec3::ZERO)
            .count();
        assert_eq!(zero_area, rep + col);
        let distinct_collinear = (0..m.len())
            .filter(|&i| {
                let [a, b, c] = m.triangle(i);
                m.geometric_normal(i) == Vec3::ZERO && a != b && b != c && a != c
            })
            .count();
        assert_eq!(distinct_collinear, col);
        // Duplicates: triangles whose corner positions occur more than once.
        let mut seen: HashMap<[[u32; 3]; 3], usize> = HashMap::new();
        for i in 0..m.len() {
            if m.geometric_normal(i) != Vec3::ZERO {
                *seen
                    .entry(m.triangle(i).map(|p| p.to_array().map(f32::to_bits)))
                    .or_default() += 1;
            }
        }
        let extra: usize = seen.values().map(|c| c - 1).sum();
        assert_eq!(extra, dup);
        // Shuffled: the zero-area ones are not all at the end.
        assert!((0..n).any(|i| m.geometric_normal(i) == Vec3::ZERO));
        assert!(same(&m, &degenerate_mix(9)));
        assert!(!same(&m, &degenerate_mix(10)));
        assert!(
            m.indices
                .iter()
                .flatten()
                .all(|&k| (k as usize) < m.positions.len())
        );
    }

    #[test]
    fn quad_grid_is_exact_and_axis_aligned() {
        for n in [1usize, 2, 5] {
            let m = quad_grid(n);
            assert_eq!(m.len(), 6 * n * n);
            assert_eq!(m.positions.len(), 3 * (n + 1) * (n + 1));
            for i in 0..m.len() {
                let t = m.triangle(i);
                assert!(
                    t.iter().all(|p| p.fract() == Vec3::ZERO),
                    "integer coordinates"
                );
                let plane = (0..3)
                    .find(|&a| t.iter().all(|p| p[a] == 0.0))
                    .expect("in a coordinate plane");
                let nrm = m.geometric_normal(i);
                assert_eq!(nrm[plane], 1.0, "unit quads face +axis");
            }
        }
        assert!(quad_grid(0).is_empty());
    }

    #[test]
    fn by_name_sizes() {
        for &name in NAMES {
            let m = by_name(name).unwrap();
            assert!((20_000..=82_000).contains(&m.len()), "{name}: {}", m.len());
            assert!(
                m.indices
                    .iter()
                    .flatten()
                    .all(|&k| (k as usize) < m.positions.len())
            );
            assert!(m.positions.iter().all(|p| p.is_finite()));
        }
        assert!(by_name("teapot").is_none());
    }
}
