//! `strahl bench`: build figures and Mrays/s on the four standard ray sets.
//!
//! Throughput follows the protocol: wall clock over the whole set, after one
//! untimed warm-up pass, as the median of several passes, thread count
//! stated. Build time is reported separately.

use crate::accel::BuildOptions;
use crate::accel::registry::{AccelKind, Engine, Mode, TriKind};
use crate::io::rays::{Answer, RaySet};
use crate::io::raysets::{StandardSets, View, primary_rays, sets_from_primary_hits};
use crate::math::Hit;
use crate::measure::{Stats, isa, time};

/// The standard sets of a mesh at `res` x `res`, made with `engine`'s hits.
pub fn make_sets(engine: &Engine, view: &View, res: usize) -> StandardSets {
    let primary = primary_rays(engine.mesh, view, res, res);
    let mut hits = vec![Hit::MISS; primary.len()];
    engine.first_hits(&primary.rays, &mut hits);
    sets_from_primary_hits(engine.mesh, view, primary, &hits, res * res)
}

/// One timed trace of one set.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TraceLine {
    /// The mesh's name.
    pub mesh: String,
    /// The ray set's name (primary, shadow, diffuse, random).
    pub set: String,
    /// `strahl` or `embree`.
    pub engine: String,
    /// The structure (`bvh4`, ...; Embree's is `bvh`).
    pub accel: String,
    /// The triangle test (Embree: `robust` or `default`).
    pub triangle: String,
    /// The query mode (with a variant's label in brackets).
    pub mode: String,
    /// Worker threads.
    pub threads: usize,
    /// Rays in the set.
    pub rays: usize,
    /// Rays over the median pass time, in millions per second.
    pub mrays_per_s: f64,
    /// The pass times in seconds.
    pub seconds: Stats,
    /// The SIMD instruction sets of the build ([`isa`]).
    pub isa: String,
}

/// One build.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BuildLine {
    /// The mesh's name.
    pub mesh: String,
    /// The structure (Embree: `embree`).
    pub accel: String,
    /// The triangle test (Embree: `robust` or `default`).
    pub triangle: String,
    /// The builder (Embree: its build quality).
    pub builder: String,
    /// Worker threads.
    pub threads: usize,
    /// Triangles in the mesh.
    pub triangles: usize,
    /// The whole build, in milliseconds.
    pub build_ms: f64,
    /// Of which the binary BVH.
    pub bvh2_ms: f64,
    /// Of which the conversion to the wide structure.
    pub convert_ms: f64,
    /// Nodes of the structure.
    pub nodes: usize,
    /// Bytes of the nodes (Embree: of everything).
    pub node_bytes: usize,
    /// Bytes of the leaves.
    pub leaf_bytes: usize,
    /// The structure's bytes per triangle (mesh buffers excluded).
    pub bytes_per_tri: f64,
    /// The SAH cost of the structure (NaN where it has none).
    pub sah_cost: f32,
    /// Every build's milliseconds, in the order they ran (`strahl bench
    /// --build-passes N` builds N times; `build_ms` is their median).
    pub passes_ms: Vec<f64>,
}

/// The build figures of a strahl engine.
pub fn build_line(mesh: &str, e: &Engine, opts: &BuildOptions, threads: usize) -> BuildLine {
    BuildLine {
        mesh: mesh.to_string(),
        accel: e.accel.name().into(),
        triangle: e.tri().name().into(),
        builder: match opts.algorithm {
            crate::accel::Algorithm::Binned(_) => {
                let mut notes = Vec::new();
                if opts.steps != crate::accel::build::Steps::Full {
                    notes.push(opts.steps.name().to_string());
                }
                if !opts.adaptive_bins && opts.steps > crate::accel::build::Steps::Legacy {
                    notes.push("fixed bins".into());
                }
                if notes.is_empty() {
                    opts.algorithm.name()
                } else {
                    format!("{} ({})", opts.algorithm.name(), notes.join(", "))
                }
            }
            _ => opts.algorithm.name(),
        },
        threads,
        triangles: e.mesh.len(),
        build_ms: e.info.build_secs() * 1e3,
        bvh2_ms: e.info.bvh2_secs * 1e3,
        convert_ms: e.info.convert_secs * 1e3,
        nodes: e.info.nodes,
        node_bytes: e.info.node_bytes,
        leaf_bytes: e.info.leaf_bytes,
        bytes_per_tri: e.info.bytes_per_tri(e.mesh.len()),
        sah_cost: e.info.sah_cost,
        passes_ms: vec![e.info.build_secs() * 1e3],
    }
}

/// The SAH cost that `strahl bench` reports for `accel` (the wide tree's,
/// [`crate::accel::bvh::Bvh::sah_cost`], with `C_t = C_i = 1`) of a binary
/// tree built by any builder over `mesh`, and the structure's bytes (nodes
/// and leaf blocks): collapsed as strahl collapses its own (the fast
/// blocks; the cost does not depend on the triangle test). NaN and 0 for
/// structures that are not BVHs.
pub fn bvh_sah_as(
    b2: &crate::accel::bvh2::Bvh2,
    mesh: &crate::geometry::TriangleMesh,
    accel: AccelKind,
) -> (f32, usize) {
    use crate::accel::bvh::{Bvh4, Bvh8};
    use crate::geometry::Fast;
    match accel {
        AccelKind::Bvh4 => {
            let b = Bvh4::<Fast>::from_bvh2(b2, mesh);
            (b.sah_cost(1.0, 1.0), b.bytes())
        }
        AccelKind::Bvh8 => {
            let b = Bvh8::<Fast>::from_bvh2(b2, mesh);
            (b.sah_cost(1.0, 1.0), b.bytes())
        }
        AccelKind::Bvh2 => (b2.sah_cost(1.0, 1.0), b2.bytes()),
        _ => (f32::NAN, 0),
    }
}

/// `(accel, triangle)` pairs in a stable order.
pub fn configs(accels: &[AccelKind], tris: &[TriKind]) -> Vec<(AccelKind, TriKind)> {
    accels
        .iter()
        .flat_map(|&a| tris.iter().map(move |&t| (a, t)))
        .collect()
}

/// strahl's query modes.
pub const STRAHL_MODES: &[&str] = &["single", "packet", "packet16", "stream"];

/// Whether `strahl bench` times `mode` of `e` when no `--mode` is given:
/// every mode, but `packet16` only where it is a kernel of its own (the
/// wide BVHs) and its vectors are one 512-bit register (a build with
/// AVX-512F); without AVX-512 each `f32x16` operation is two 256-bit ones
/// and the 16-wide packets measured 4-15 % slower than the 8-wide ones
/// (bunny, bvh8, AMD EPYC with AVX2, 2026-12-22), so they are left to
/// `--mode packet16`.
pub fn measured_by_default(mode: &str, e: &Engine) -> bool {
    mode != "packet16" || (e.has_packet16() && packet16_by_default())
}

/// Whether `f32x16` is one register in this build (AVX-512F), so that the
/// 16-wide packets are measured by default.
pub fn packet16_by_default() -> bool {
    cfg!(target_feature = "avx512f")
}

/// One way of tracing a set, timed against the others in the same run.
pub struct Contender<'a> {
    /// `strahl` or `embree`.
    pub engine: String,
    /// The structure.
    pub accel: String,
    /// The triangle test.
    pub triangle: String,
    /// The query mode (and a variant's label).
    pub mode: String,
    /// What traces the rays.
    pub side: Side<'a>,
}

/// The engine behind a [`Contender`].
pub enum Side<'a> {
    /// strahl's engine in one of its modes.
    Strahl {
        /// The engine.
        engine: &'a Engine<'a>,
        /// The mode.
        mode: Mode,
    },
    /// Embree's scene in one of its modes.
    #[cfg(embree)]
    Embree {
        /// The scene.
        scene: &'a crate::embree::EmbreeScene,
        /// The mode.
        mode: crate::embree::EmbreeMode,
    },
}

/// A contender's rays for one set, in the engine's own layout: what
/// [`run_interleaved_refs`] makes before the timed region, so that the timed
/// region holds the engine's work only. strahl traces its own rays where
/// they are; Embree's are converted into its structures (an
/// [`EmbreeBatch`](crate::embree::EmbreeBatch)) and restored between passes,
/// untimed.
pub enum Prepared<'s> {
    /// strahl: the set and its answer buffer.
    Strahl {
        /// The engine.
        engine: &'s Engine<'s>,
        /// The mode.
        mode: Mode,
        /// The rays.
        set: &'s RaySet,
        /// The packet modes' rays in SoA form (made untimed, as Embree's
        /// rays are converted into its packets untimed).
        soa: Soa,
        /// The answers of the last pass.
        answer: Answer,
    },
    /// Embree: the set in Embree's layout.
    #[cfg(embree)]
    Embree {
        /// The scene.
        scene: &'s crate::embree::EmbreeScene,
        /// The rays in Embree's layout (and its answers after a pass).
        batch: crate::embree::EmbreeBatch,
        /// The set's kind and size, for the answer buffer.
        empty: Answer,
    },
}

/// A packet mode's rays in SoA form, at its width.
pub enum Soa {
    /// Not a packet mode (or SoA off: the packets are made in the timed
    /// region).
    None,
    /// 8-lane packets.
    Lanes8(crate::math::packet::SoaRays<wide::f32x8>),
    /// 16-lane packets.
    Lanes16(crate::math::packet::SoaRays<wide::f32x16>),
}

impl Prepared<'_> {
    /// Untimed, before each pass: restore what the last pass overwrote.
    pub fn reset(&mut self) {
        match self {
            Prepared::Strahl { .. } => {}
            #[cfg(embree)]
            Prepared::Embree { batch, .. } => batch.reset(),
        }
    }

    /// The timed work: trace every ray of the set once.
    pub fn trace(&mut self) {
        match self {
            Prepared::Strahl {
                engine,
                mode,
                set,
                soa,
                answer,
            } => match soa {
                Soa::Lanes8(soa) => engine.trace_packets_soa(soa, answer),
                Soa::Lanes16(soa) => engine.trace_packets_soa(soa, answer),
                Soa::None => engine.trace_into(set, answer, *mode),
            },
            #[cfg(embree)]
            Prepared::Embree { scene, batch, .. } => batch.trace(scene),
        }
    }

    /// The answers of the last pass, in the protocol's form.
    pub fn answer(&self) -> Answer {
        match self {
            Prepared::Strahl { answer, .. } => answer.clone(),
            #[cfg(embree)]
            Prepared::Embree { batch, empty, .. } => {
                let mut a = empty.clone();
                match &mut a {
                    Answer::Hits(h) => batch.hits(h),
                    Answer::Occl(o) => batch.occluded(o),
                }
                .expect("the batch was made for the set's kind");
                a
            }
        }
    }
}

impl<'a> Contender<'a> {
    /// strahl's engine in a mode (one of [`STRAHL_MODES`]).
    pub fn strahl(e: &'a Engine<'a>, mode: &str) -> crate::Result<Self> {
        let m = Mode::parse(mode).ok_or_else(|| {
            crate::Error::invalid(format!(
                "unknown mode '{mode}' (known: {})",
                STRAHL_MODES.join(", ")
            ))
        })?;
        Ok(Contender {
            engine: "strahl".into(),
            accel: e.accel.name().into(),
            triangle: e.tri().name().into(),
            mode: mode.into(),
            side: Side::Strahl { engine: e, mode: m },
        })
    }

    /// `engine accel mode`.
    pub fn label(&self) -> String {
        format!("{} {} {}", self.engine, self.accel, self.mode)
    }

    /// The set `set_name` in this contender's layout (untimed).
    pub fn prepare<'s>(&'s self, set_name: &str, set: &'s RaySet) -> Prepared<'s> {
        #[cfg(not(embree))]
        let _ = set_name;
        match &self.side {
            Side::Strahl { engine, mode } => Prepared::Strahl {
                engine,
                mode: *mode,
                set,
                soa: match mode {
                    Mode::Packet if engine.packet_soa => {
                        Soa::Lanes8(crate::math::packet::SoaRays::new(&set.rays))
                    }
                    Mode::Packet16 if engine.packet_soa => {
                        Soa::Lanes16(crate::math::packet::SoaRays::new(&set.rays))
                    }
                    _ => Soa::None,
                },
                answer: Answer::empty_for(set),
            },
            #[cfg(embree)]
            Side::Embree { scene, mode } => {
                let empty = Answer::empty_for(set);
                let occl = matches!(empty, Answer::Occl(_));
                Prepared::Embree {
                    scene,
                    batch: scene.prepare(&set.rays, *mode, coherent(set_name), occl),
                    empty,
                }
            }
        }
    }

    /// The line of one timed set: the pass times `secs` of `rays` rays.
    pub fn line(
        &self,
        mesh: &str,
        set: &str,
        threads: usize,
        rays: usize,
        secs: &[f64],
    ) -> TraceLine {
        let s = Stats::of(secs);
        TraceLine {
            mesh: mesh.to_string(),
            set: set.to_string(),
            engine: self.engine.clone(),
            accel: self.accel.clone(),
            triangle: self.triangle.clone(),
            mode: self.mode.clone(),
            threads,
            rays,
            mrays_per_s: rays as f64 / s.median / 1e6,
            seconds: s,
            isa: isa(),
        }
    }
}

/// Time every contender on `set`: each converts the set into its own layout
/// first (untimed: [`Contender::prepare`]), runs one warm-up pass, then
/// `passes` rounds in which each contender runs once, interleaved, so that
/// drift on a shared machine hits all of them alike; only the trace itself
/// is timed ([`Prepared::trace`]; Embree's rays are restored between passes
/// outside it). Returns each one's last answer and pass times.
pub fn run_interleaved_refs(
    cs: &[&Contender],
    set_name: &str,
    set: &RaySet,
    passes: usize,
) -> Vec<(Answer, Vec<f64>)> {
    run_interleaved_clock(cs, set_name, set, passes, false)
}

/// [`run_interleaved_refs`], each pass timed by the CPU seconds of the
/// process's threads where `cpu` is set and the system reports them
/// ([`crate::measure::machine::process_cpu_secs`]): on a machine shared
/// with other work this leaves out the time the other processes ran, so
/// variants compare fairly while a build runs beside them (the figures are
/// then CPU-seconds per ray summed over the threads: compare ratios, not
/// Mrays/s across clocks).
pub fn run_interleaved_clock(
    cs: &[&Contender],
    set_name: &str,
    set: &RaySet,
    passes: usize,
    cpu: bool,
) -> Vec<(Answer, Vec<f64>)> {
    let cpu_now = || {
        if cpu {
            crate::measure::machine::process_cpu_secs()
        } else {
            None
        }
    };
    let mut prepared: Vec<Prepared> = cs.iter().map(|c| c.prepare(set_name, set)).collect();
    for p in &mut prepared {
        p.trace();
    }
    let mut secs: Vec<Vec<f64>> = cs.iter().map(|_| Vec::new()).collect();
    for _ in 0..passes.max(1) {
        for (p, s) in prepared.iter_mut().zip(&mut secs) {
            p.reset();
            let c0 = cpu_now();
            let wall = time(|| p.trace()).1;
            s.push(match (c0, cpu_now()) {
                (Some(a), Some(b)) => b - a,
                _ => wall,
            });
        }
    }
    prepared.iter().map(|p| p.answer()).zip(secs).collect()
}

/// Whether a standard set is coherent (for Embree's stream flag).
pub fn coherent(set_name: &str) -> bool {
    matches!(set_name, "primary" | "shadow")
}

#[cfg(embree)]
pub mod vs_embree {
    //! Embree's side of `strahl bench --vs embree`.
    use super::{Contender, Side};
    use crate::embree::{EmbreeMode, EmbreeScene};

    /// One contender per Embree mode.
    pub fn contenders(scene: &EmbreeScene) -> Vec<Contender<'_>> {
        EmbreeMode::ALL
            .iter()
            .map(|&m| Contender {
                engine: "embree".into(),
                accel: "bvh".into(),
                triangle: if scene.options().robust {
                    "robust".into()
                } else {
                    "default".into()
                },
                mode: m.name().into(),
                side: Side::Embree { scene, mode: m },
            })
            .collect()
    }
}
