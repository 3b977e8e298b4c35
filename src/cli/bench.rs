//! `strahl bench`: build figures and Mrays/s on the four standard ray sets,
//! strahl's modes against each other and (with `--vs embree`) against
//! Embree, interleaved; `--tradeoffs DIR` runs [`crate::measure::tradeoff`]
//! instead.

use super::{AccelArgs, check_res, named};
use crate::accel::registry::{AccelKind, Engine, Mode, TriKind};
use crate::io::raysets::{DEFAULT_RESOLUTION, SET_NAMES, read_standard_sets};
use crate::measure::bench;
use crate::measure::mesh::{DEFAULT_MESH, load_mesh};
use crate::measure::tradeoff::{self, TradeoffOptions};
use crate::measure::{Band, Table, cpu_model, isa, wait_idle};
use crate::trace::driver::with_threads;
use crate::trace::stream::StreamPolicy;
use crate::{Error, Result};
use clap::Args;
use std::path::PathBuf;

/// `strahl bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Mesh: an OBJ file (.obj or .obj.gz), builtin:NAME (icosphere, soup, terrain, degenerate, quads, box)
    /// or builtin:FAMILY:SIZE (icosphere:S, terrain:N, soup:N).
    #[arg(default_value = DEFAULT_MESH)]
    pub mesh: String,
    /// The structure and its build.
    #[command(flatten)]
    pub accel: AccelArgs,
    /// Also bench these accelerators (repeatable), e.g. --also bvh2.
    #[arg(long, value_parser = named::<AccelKind>())]
    pub also: Vec<AccelKind>,
    /// Every accelerator side by side (bvh4, bvh8, bvh2, kdtree, grid, grid2): build time,
    /// memory per triangle and Mrays/s per set, with the best one named.
    #[arg(long)]
    pub compare_accels: bool,
    /// Timed passes per set (after one warm-up), interleaved across engines; the median
    /// is reported, and against Embree the median and quartiles of the per-pass ratio.
    #[arg(long, default_value_t = 7)]
    pub passes: usize,
    /// Read the four sets from DIR/NAME.{primary,shadow,diffuse,random}.rays (the protocol's
    /// ray files, e.g. written by another program) instead of making them; NAME is the mesh's
    /// name (the OBJ file's stem, or the builtin's).
    #[arg(long, value_name = "DIR")]
    pub rays: Option<PathBuf>,
    /// Before measuring, wait up to this many seconds for the one-minute load average to fall
    /// below 0.3; the load seen is printed either way.
    #[arg(long, default_value_t = 0.0, value_name = "SECS")]
    pub idle_wait: f64,
    /// Resolution of the primary set (the protocol uses 1024).
    #[arg(long, default_value_t = DEFAULT_RESOLUTION)]
    pub res: usize,
    /// Only these sets (repeatable): primary, shadow, diffuse, random.
    #[arg(long)]
    pub set: Vec<String>,
    /// Only these modes of strahl's (repeatable; default all).
    #[arg(long, value_parser = named::<Mode>())]
    pub mode: Vec<Mode>,
    /// Packet kernel: trace the rest of a subtree one ray at a time when fewer lanes than this are active.
    #[arg(long)]
    pub single_below: Option<u32>,
    /// Stream mode: pick packets or single rays per batch by coherence (auto), or force one.
    #[arg(long, value_parser = named::<StreamPolicy>(), default_value = "auto")]
    pub stream_policy: StreamPolicy,
    /// Packet kernel: turn off the whole-packet interval early-out (to measure it).
    #[arg(long)]
    pub no_packet_interval: bool,
    /// Only measure whether 512-bit SIMD work lowers the clock: a fixed FMA
    /// loop in f32x8 and f32x16, one dependent chain (latency, a clock
    /// reading) and 12 independent ones (GFLOP/s), on one thread and on all
    /// at once; print the table and exit.
    #[arg(long)]
    pub simd_clock: bool,
    /// Shuffle each set's rays (a fixed permutation, the same for every
    /// engine) before tracing: the rays of a set without the coherence of
    /// their order, as secondary rays gathered from many tiles arrive
    /// (where sorting a wavefront pays, see `--variant stream=sorted`).
    #[arg(long)]
    pub shuffle: bool,
    /// Also time a variant of the first accelerator, interleaved with the others (repeatable):
    /// comma-separated settings interval=on|off, single-below=N, soa=on|off (packet mode: rays
    /// in SoA form made untimed, or transposed in the timed region), stream=auto|sorted|packets|single,
    /// kernel=best|legacy-nodes|fma-nodes|network-order|no-prefetch|leaf-exit|prefetch-one|prefetch-multi,
    /// packet=best|blend-permute|subtree-mask|group,
    /// build=legacy|merged|parallel|in-place|full (the binned builder's steps, same tree),
    /// bins=adaptive|fixed (the fast builder's bins per node: Embree's min(32, 4 + 0.05 n), or all),
    /// small-sweep=N (nodes of at most N <= 32 primitives split by the exact SAH over sorted centroids),
    /// reinsert=N (up to N rounds of reinsertion after the build: subtrees moved where the SAH cost grows least),
    /// spatial=F (spatial splits, SBVH: up to F times the triangle count of extra references; 0.2 is Embree's),
    /// slots=area|index (the wide nodes' children ordered by box area, largest first, or in the binary tree's order).
    #[arg(long)]
    pub variant: Vec<String>,
    /// How each pass is timed: `wall` (seconds of wall-clock time, the
    /// published figures) or `cpu` (the CPU seconds of the process's threads
    /// during the pass: on a machine busy with other work, variants still
    /// compare fairly; Mrays/s are then per CPU-second of all threads).
    #[arg(long, default_value = "wall", value_parser = ["wall", "cpu"])]
    pub clock: String,
    /// Build every structure (and Embree's scene) this many times, interleaved round by
    /// round, and report the median build time (and the medians of its parts); above 1,
    /// after one untimed warm-up round per accuracy pair.
    #[arg(long, default_value_t = 1)]
    pub build_passes: usize,
    /// One JSON object per line instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Run a reference in the same process, interleaved: `embree` (needs the embree feature).
    #[arg(long)]
    pub vs: Option<String>,
    /// Embree: build quality high instead of medium.
    #[arg(long)]
    pub embree_high: bool,
    /// With --vs embree: the accuracy pairs to measure: `fast` (strahl's fast test against
    /// Embree's default scene), `watertight` (strahl's watertight test against Embree with
    /// RTC_SCENE_FLAG_ROBUST), or `both` (default). --triangle is then ignored.
    #[arg(long, value_parser = named::<Pairs>(), default_value = "both")]
    pub pairs: Pairs,
    /// Write the tracer's trade-offs into DIR instead: the fast against the watertight
    /// triangle test (hole rate on closed meshes against Mrays/s) and the BVH builders (SAH
    /// cost and Mrays/s against build time), as CSV, JSON and a PNG plot each.
    #[arg(long, value_name = "DIR")]
    pub tradeoffs: Option<PathBuf>,
}

/// Which accuracy pairs `strahl bench --vs embree` measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pairs {
    /// Both pairs, one after the other.
    Both,
    /// strahl's fast (Möller–Trumbore) test against Embree's default scene.
    Fast,
    /// strahl's watertight test against Embree with `RTC_SCENE_FLAG_ROBUST`.
    Watertight,
}

crate::named_enum!(Pairs, "accuracy pair", [
    Both => "both",
    Fast => "fast",
    Watertight => "watertight",
]);

impl Pairs {
    /// The pairs as (strahl's triangle test, Embree's robust flag).
    fn list(self) -> Vec<(TriKind, bool)> {
        match self {
            Pairs::Both => vec![(TriKind::Fast, false), (TriKind::Watertight, true)],
            Pairs::Fast => vec![(TriKind::Fast, false)],
            Pairs::Watertight => vec![(TriKind::Watertight, true)],
        }
    }
}

/// One group of engines measured together: strahl's engines with one
/// triangle test and, against Embree, the Embree scene of the same
/// accuracy class.
struct Group<'m> {
    tri: TriKind,
    engines: Vec<Engine<'m>>,
    labels: Vec<String>,
    #[cfg(embree)]
    embree: Option<crate::embree::EmbreeScene>,
    #[cfg(not(embree))]
    #[allow(dead_code)]
    embree: Option<std::convert::Infallible>,
    /// The Embree flag of the pair (`robust` or `default`).
    embree_flags: &'static str,
}

/// Embree's own SAH tree for the build table: `rtcBuildBVH` at medium
/// quality over strahl's primitive boxes with the first structure's build
/// options, timed on every build pass, its SAH cost evaluated with strahl's
/// cost function after strahl's collapse ([`bench::bvh_sah_as`]).
#[cfg(embree)]
struct EmbreeTree {
    builder: crate::embree::EmbreeBuilder,
    prims: Vec<crate::accel::build::BuildPrim>,
    opts: crate::accel::BuildOptions,
    secs: Vec<f64>,
    tree: Option<crate::accel::bvh2::Bvh2>,
}

#[cfg(embree)]
impl EmbreeTree {
    /// One more build (the first one's tree is kept).
    fn build(&mut self, cpu: bool) -> Result<()> {
        let (b, secs) = timed(cpu, || self.builder.build(&self.prims, &self.opts));
        let b = b?;
        // With the wall clock, the rtcBuildBVH call and the primitive array
        // only (not the arena's read-back into a Bvh2).
        self.secs.push(if cpu { secs } else { b.build_secs });
        if self.tree.is_none() {
            self.tree = Some(b.bvh2);
        }
        Ok(())
    }

    /// The table's line: the median build, the tree's SAH cost as `accel`.
    fn line(
        &self,
        spec: &crate::measure::mesh::MeshSpec,
        accel: AccelKind,
        threads: usize,
    ) -> bench::BuildLine {
        let tree = self.tree.as_ref().expect("built before its line");
        let ms = crate::measure::Stats::of(&self.secs).median * 1e3;
        let (sah, bytes) = bench::bvh_sah_as(tree, &spec.mesh, accel);
        bench::BuildLine {
            mesh: spec.name.clone(),
            accel: format!("rtcBuildBVH as {}", accel.name()),
            triangle: "-".into(),
            builder: "medium (its SAH tree)".into(),
            threads,
            triangles: spec.mesh.len(),
            build_ms: ms,
            bvh2_ms: ms,
            convert_ms: 0.0,
            nodes: tree.nodes.len(),
            node_bytes: bytes,
            leaf_bytes: 0,
            bytes_per_tri: bytes as f64 / spec.mesh.len().max(1) as f64,
            sah_cost: sah,
            passes_ms: self.secs.iter().map(|s| s * 1e3).collect(),
        }
    }
}

/// Run `strahl bench` (or, with `--tradeoffs`, the trade-off study).
pub fn run(a: BenchArgs) -> Result<i32> {
    check_res(a.res)?;
    for s in &a.set {
        if !SET_NAMES.contains(&s.as_str()) {
            return Err(Error::invalid(format!(
                "unknown set '{s}' (primary, shadow, diffuse, random)"
            )));
        }
    }
    if a.build_passes == 0 || a.build_passes > 1000 {
        return Err(Error::invalid("--build-passes must be in 1..=1000"));
    }
    if a.passes == 0 || a.passes > 1000 {
        return Err(Error::invalid("--passes must be in 1..=1000"));
    }
    if !(0.0..=86_400.0).contains(&a.idle_wait) {
        return Err(Error::invalid("--idle-wait must be in 0..=86400 seconds"));
    }
    if a.simd_clock {
        let threads = crate::measure::machine::threads_or_all(a.accel.threads());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::invalid(format!("thread pool: {e}")))?;
        let lines =
            pool.install(|| crate::measure::simdclock::probe(threads, a.passes, 50_000_000));
        println!(
            "SIMD clock probe: CPU {}, SIMD {}, {} rounds, load average {}",
            cpu_model(),
            isa(),
            a.passes,
            crate::measure::load_average().map_or("unknown".into(), |l| format!("{l:.2}"))
        );
        let mut t = Table::new(&[
            "bits",
            "threads",
            "ns per dependent FMA",
            "implied GHz (4-cycle FMA)",
            "GFLOP/s per thread",
        ]);
        for l in &lines {
            t.row(vec![
                l.bits.to_string(),
                l.threads.to_string(),
                format!("{:.3}", l.latency_ns),
                format!("{:.2}", l.implied_ghz),
                format!("{:.1}", l.gflops_per_thread),
            ]);
        }
        println!("{}", t.markdown());
        return Ok(0);
    }
    if let Some(dir) = &a.tradeoffs {
        let o = TradeoffOptions {
            res: a.res,
            passes: a.passes,
            threads: a.accel.threads(),
            sets: a.set.clone(),
            modes: a.mode.clone(),
            ..Default::default()
        };
        return tradeoff::run_bench(&a.mesh, dir, &o);
    }
    let vs_embree = match a.vs.as_deref() {
        None => false,
        Some("embree") => true,
        Some(other) => {
            return Err(Error::invalid(format!(
                "--vs {other}: the only reference is 'embree'"
            )));
        }
    };
    #[cfg(not(embree))]
    if vs_embree {
        return Err(super::needs_embree("--vs embree"));
    }
    let opts = a.accel.build_options()?;
    let spec = load_mesh(&a.mesh)?;
    let threads = a.accel.threads();
    let mut kinds = vec![a.accel.accel];
    if a.compare_accels {
        kinds.extend([
            AccelKind::Bvh4,
            AccelKind::Bvh8,
            AccelKind::Bvh2,
            AccelKind::KdTree,
            AccelKind::Grid,
            AccelKind::Grid2,
        ]);
        let mut seen = Vec::new();
        kinds.retain(|k| {
            let new = !seen.contains(k);
            seen.push(*k);
            new
        });
    }
    for k in &a.also {
        if !kinds.contains(k) {
            kinds.push(*k);
        }
    }
    let mut labels: Vec<String> = kinds.iter().map(|_| String::new()).collect();
    for v in &a.variant {
        kinds.push(kinds[0]);
        labels.push(v.clone());
    }
    // Read the ray files first: a bad file fails before any build.
    let file_sets = match &a.rays {
        Some(dir) => Some(read_standard_sets(dir, &spec.name)?),
        None => None,
    };
    let pairs: Vec<(TriKind, Option<bool>)> = if vs_embree {
        a.pairs
            .list()
            .into_iter()
            .map(|(t, r)| (t, Some(r)))
            .collect()
    } else {
        vec![(a.accel.triangle, None)]
    };
    // `--clock cpu` times the builds by the process's CPU seconds too.
    let cpu_clock = a.clock == "cpu";
    let emit = |v: &dyn erased::Json| {
        if a.json {
            println!("{}", v.json());
        }
    };
    with_threads(threads, || -> Result<i32> {
        let (load, waited) = wait_idle(0.3, a.idle_wait);
        let load_text = match load {
            Some(l) if waited >= 1.0 => format!("load average {l:.2} after waiting {waited:.0} s"),
            Some(l) => format!("load average {l:.2}"),
            None => "load average unknown".into(),
        };
        if !a.json {
            println!(
                "strahl bench: {} ({} triangles, loaded in {:.2} s), {threads} threads, CPU {}, SIMD {}, {load_text}{}",
                spec.name,
                spec.mesh.len(),
                spec.load_secs,
                cpu_model(),
                isa(),
                if a.clock == "cpu" {
                    ", timed by CPU seconds (Mrays per CPU-second of all threads)"
                } else {
                    ""
                }
            );
        } else {
            println!(
                "{}",
                serde_json::json!({"mesh": spec.name, "machine": true, "threads": threads,
                    "cpu": cpu_model(), "isa": isa(), "load_average": load, "idle_wait_s": waited})
            );
        }
        let mut builds = Table::new(&[
            "engine", "accel", "triangle", "builder", "build ms", "Mtris/s", "nodes", "node B",
            "leaf B", "B/tri", "SAH",
        ]);
        #[cfg_attr(not(embree), allow(unused_mut))]
        let mut build_ratios = Table::new(&[
            "pair",
            "strahl",
            "build ms",
            "embree",
            "build ms",
            "embree ms / strahl ms",
        ]);
        // Embree's own SAH tree (rtcBuildBVH, medium) over strahl's
        // primitive boxes, built once beside the first pair's builds.
        #[cfg(embree)]
        let mut embree_tree = if vs_embree {
            let mut o = variant_build_options(&opts, &labels[0])?;
            if kinds[0] != AccelKind::Bvh2 {
                // The wide BVHs' leaves are 4-triangle blocks (as the registry).
                o.block_size = 4;
            }
            Some(EmbreeTree {
                builder: crate::embree::EmbreeBuilder::new(Some(threads))?,
                prims: crate::accel::build::prims_of_mesh(&spec.mesh),
                opts: o,
                secs: Vec::new(),
                tree: None,
            })
        } else {
            None
        };
        let mut groups: Vec<Group> = Vec::new();
        for &(tri, robust) in &pairs {
            let mut g = Group {
                tri,
                engines: Vec::new(),
                labels: labels.clone(),
                embree: None,
                embree_flags: if robust == Some(true) {
                    "robust"
                } else {
                    "default"
                },
            };
            // With several build passes, one untimed round first: the first
            // builds of a process run on fresh memory (page faults, the
            // allocator's thresholds still growing) and measured up to 1.5x
            // slower for two to four builds, which put the first pair's
            // medians behind the second's on the same tree.
            if a.build_passes > 1 {
                for (&k, label) in kinds.iter().zip(&labels) {
                    let o = variant_build_options(&opts, label)?;
                    drop(Engine::build(&spec.mesh, k, tri, &o)?);
                }
                #[cfg(embree)]
                if let Some(r) = robust {
                    let eo = super::embree_options(a.embree_high, r, threads);
                    drop(crate::embree::EmbreeScene::new(&spec.mesh, eo)?);
                }
            }
            let mut eopts = Vec::new();
            for (&k, label) in kinds.iter().zip(&labels) {
                let o = variant_build_options(&opts, label)?;
                let mut e = build_timed(&spec.mesh, k, tri, &o, cpu_clock)?;
                if let Some(n) = a.single_below {
                    e.set_single_below(n);
                }
                e.stream_policy = a.stream_policy;
                e.set_packet_interval(!a.no_packet_interval);
                apply_variant(&mut e, label)?;
                g.engines.push(e);
                eopts.push(o);
            }
            #[cfg(embree)]
            let eo = robust.map(|r| super::embree_options(a.embree_high, r, threads));
            #[cfg(embree)]
            let mut embree_secs = Vec::new();
            #[cfg(embree)]
            if let Some(eo) = eo {
                let (scene, secs) = timed(cpu_clock, || {
                    crate::embree::EmbreeScene::new(&spec.mesh, eo)
                });
                g.embree = Some(scene?);
                embree_secs.push(secs);
            }
            #[cfg(embree)]
            let tree_here = groups.is_empty();
            #[cfg(embree)]
            if let Some(t) = embree_tree.as_mut().filter(|_| tree_here) {
                t.build(cpu_clock)?;
            }
            // Further builds, interleaved round by round; the first build's
            // structures are the ones traced.
            let mut times: Vec<Vec<(f64, f64)>> = g
                .engines
                .iter()
                .map(|e| vec![(e.info.bvh2_secs, e.info.convert_secs)])
                .collect();
            for _ in 1..a.build_passes {
                for ((&k, o), t) in kinds.iter().zip(&eopts).zip(&mut times) {
                    let e = build_timed(&spec.mesh, k, tri, o, cpu_clock)?;
                    t.push((e.info.bvh2_secs, e.info.convert_secs));
                }
                #[cfg(embree)]
                if let Some(eo) = eo {
                    let (scene, secs) = timed(cpu_clock, || {
                        crate::embree::EmbreeScene::new(&spec.mesh, eo)
                    });
                    drop(scene?);
                    embree_secs.push(secs);
                }
                #[cfg(embree)]
                if let Some(t) = embree_tree.as_mut().filter(|_| tree_here) {
                    t.build(cpu_clock)?;
                }
            }
            for (e, t) in g.engines.iter_mut().zip(&times) {
                let total: Vec<f64> = t.iter().map(|(b, c)| b + c).collect();
                let part = |f: &dyn Fn(&(f64, f64)) -> f64| {
                    crate::measure::Stats::of(&t.iter().map(f).collect::<Vec<_>>()).median
                };
                let (b2, conv) = (part(&|x| x.0), part(&|x| x.1));
                let med = crate::measure::Stats::of(&total).median;
                // The medians of the parts, scaled to sum to the median build.
                let k = if b2 + conv > 0.0 {
                    med / (b2 + conv)
                } else {
                    1.0
                };
                e.info.bvh2_secs = b2 * k;
                e.info.convert_secs = conv * k;
            }
            for (((e, label), o), t) in g.engines.iter().zip(&labels).zip(&eopts).zip(&times) {
                let mut bl = bench::build_line(&spec.name, e, o, threads);
                bl.passes_ms = t.iter().map(|(b, c)| (b + c) * 1e3).collect();
                emit(&bl);
                builds.row(vec![
                    "strahl".into(),
                    if label.is_empty() {
                        bl.accel.clone()
                    } else {
                        format!("{} [{label}]", bl.accel)
                    },
                    bl.triangle.clone(),
                    bl.builder.clone(),
                    format!("{:.1}", bl.build_ms),
                    format!("{:.2}", spec.mesh.len() as f64 / bl.build_ms / 1e3),
                    bl.nodes.to_string(),
                    bl.node_bytes.to_string(),
                    bl.leaf_bytes.to_string(),
                    format!("{:.1}", bl.bytes_per_tri),
                    format!("{:.2}", bl.sah_cost),
                ]);
            }
            #[cfg(embree)]
            if let (Some(eo), Some(scene)) = (eo, &g.embree) {
                let secs = crate::measure::Stats::of(&embree_secs).median;
                let bytes = scene.memory_bytes();
                let bl = bench::BuildLine {
                    mesh: spec.name.clone(),
                    accel: "embree".into(),
                    triangle: g.embree_flags.into(),
                    builder: eo.quality.name().into(),
                    threads,
                    triangles: spec.mesh.len(),
                    build_ms: secs * 1e3,
                    bvh2_ms: 0.0,
                    convert_ms: 0.0,
                    nodes: 0,
                    node_bytes: bytes,
                    leaf_bytes: 0,
                    bytes_per_tri: bytes as f64 / spec.mesh.len().max(1) as f64,
                    sah_cost: f32::NAN,
                    passes_ms: embree_secs.iter().map(|s| s * 1e3).collect(),
                };
                emit(&bl);
                builds.row(vec![
                    "embree".into(),
                    "bvh".into(),
                    bl.triangle.clone(),
                    bl.builder.clone(),
                    format!("{:.1}", bl.build_ms),
                    format!("{:.2}", spec.mesh.len() as f64 / bl.build_ms / 1e3),
                    "-".into(),
                    format!("{bytes} (all)"),
                    "-".into(),
                    format!("{:.1}", bl.bytes_per_tri),
                    "-".into(),
                ]);
                let s_ms = g.engines[0].info.build_secs() * 1e3;
                if let Some(t) = embree_tree.as_ref().filter(|_| tree_here) {
                    let row = t.line(&spec, kinds[0], threads);
                    emit(&row);
                    builds.row(vec![
                        "embree".into(),
                        row.accel.clone(),
                        "-".into(),
                        row.builder.clone(),
                        format!("{:.1}", row.build_ms),
                        format!("{:.2}", spec.mesh.len() as f64 / row.build_ms / 1e3),
                        format!("{} (binary)", row.nodes),
                        format!("{} (strahl's collapse)", row.node_bytes),
                        "-".into(),
                        format!("{:.1}", row.bytes_per_tri),
                        format!("{:.2}", row.sah_cost),
                    ]);
                }
                build_ratios.row(vec![
                    format!("{} / {}", tri.name(), g.embree_flags),
                    format!("{} {}", g.engines[0].accel.name(), tri.name()),
                    format!("{s_ms:.1}"),
                    format!("embree {} {}", eo.quality.name(), g.embree_flags),
                    format!("{:.1}", bl.build_ms),
                    format!("{:.2}", bl.build_ms / s_ms),
                ]);
            }
            groups.push(g);
        }
        if !a.json {
            println!("\n{}", builds.markdown());
            if vs_embree {
                println!("build, strahl against embree:\n{}", build_ratios.markdown());
            }
        }
        // The sets: from files, or made as `strahl rays` makes them (the
        // watertight bvh4's hits), so that both give the same rays.
        let sets = match file_sets {
            Some(s) => s,
            None => {
                let made_by = groups
                    .iter()
                    .flat_map(|g| &g.engines)
                    .find(|e| e.accel == AccelKind::Bvh4 && e.tri() == TriKind::Watertight);
                match made_by {
                    Some(e) => bench::make_sets(e, &spec.view, a.res),
                    None => {
                        let e = Engine::build(
                            &spec.mesh,
                            AccelKind::Bvh4,
                            TriKind::Watertight,
                            &crate::accel::BuildOptions::default(),
                        )?;
                        bench::make_sets(&e, &spec.view, a.res)
                    }
                }
            }
        };
        let mut sets = sets;
        if a.shuffle {
            sets.shuffle(0x5eed);
        }
        let mut summaries = Vec::new();
        for g in &groups {
            summaries.push(bench_group(&a, &spec, g, &sets, threads, &emit)?);
        }
        if vs_embree && !a.json {
            for (g, summary) in groups.iter().zip(&summaries) {
                println!(
                    "strahl {} against embree {} ({threads} threads, {} interleaved passes; ratio: strahl / embree Mrays/s, median [quartiles] of the per-pass ratio):\n{}",
                    g.tri.name(),
                    g.embree_flags,
                    a.passes,
                    summary.markdown()
                );
            }
        }
        Ok(0)
    })?
}

/// Time one group's contenders on every selected set, print each set's
/// table, and return the summary against Embree (empty without it).
fn bench_group(
    a: &BenchArgs,
    spec: &crate::measure::mesh::MeshSpec,
    g: &Group,
    sets: &crate::io::raysets::StandardSets,
    threads: usize,
    emit: &dyn Fn(&dyn erased::Json),
) -> Result<Table> {
    let mut contenders = Vec::new();
    for (e, label) in g.engines.iter().zip(&g.labels) {
        for mode in bench::STRAHL_MODES {
            let asked = a.mode.iter().any(|m| m.name() == *mode);
            let by_default = bench::measured_by_default(mode, e);
            if asked || (a.mode.is_empty() && by_default) {
                let mut c = bench::Contender::strahl(e, mode)?;
                if !label.is_empty() {
                    c.mode = format!("{mode} [{label}]");
                }
                contenders.push(c);
            }
        }
    }
    #[cfg(embree)]
    if let Some(scene) = &g.embree {
        contenders.extend(bench::vs_embree::contenders(scene));
    }
    let mut summary = Table::new(&[
        "set",
        "rays",
        "strahl best",
        "Mrays/s",
        "embree best",
        "Mrays/s",
        "ratio",
        "single / single",
        "agree",
    ]);
    for (name, set) in sets.iter() {
        if !a.set.is_empty() && !a.set.iter().any(|s| s == name) {
            continue;
        }
        let cs: Vec<&bench::Contender> = contenders
            .iter()
            .filter(|c| !(c.accel == "brute" && spec.mesh.len() * set.len() > 20_000_000_000))
            .collect();
        let results = bench::run_interleaved_clock(&cs, name, set, a.passes, a.clock == "cpu");
        let mut table = Table::new(&[
            "engine", "accel", "triangle", "mode", "Mrays/s", "median s", "min s", "max s",
        ]);
        let mut lines = Vec::new();
        for (c, (_, secs)) in cs.iter().zip(&results) {
            let tl = c.line(&spec.name, name, threads, set.len(), secs);
            emit(&tl);
            table.row(vec![
                c.engine.clone(),
                c.accel.clone(),
                c.triangle.clone(),
                c.mode.clone(),
                format!("{:.2}", tl.mrays_per_s),
                format!("{:.4}", tl.seconds.median),
                format!("{:.4}", tl.seconds.min),
                format!("{:.4}", tl.seconds.max),
            ]);
            lines.push(tl);
        }
        if !a.json {
            println!(
                "{name}: {} {} rays, strahl {}\n{}",
                set.len(),
                set.kind.name(),
                g.tri.name(),
                table.markdown()
            );
            if let Some(best) = lines
                .iter()
                .filter(|l| l.engine == "strahl")
                .max_by(|x, y| x.mrays_per_s.total_cmp(&y.mrays_per_s))
            {
                println!(
                    "best strahl on {name}: {} {} ({:.2} Mrays/s)\n",
                    best.accel, best.mode, best.mrays_per_s
                );
            }
        }
        let best = |engine: &str, single: bool| {
            lines
                .iter()
                .enumerate()
                .filter(|(_, l)| l.engine == engine && (!single || l.mode == "single"))
                .max_by(|x, y| x.1.mrays_per_s.total_cmp(&y.1.mrays_per_s))
        };
        // The per-pass ratio: pass i of the two contenders ran in the same round.
        let ratio = |si: usize, ei: usize| {
            let r: Vec<f64> = results[ei]
                .1
                .iter()
                .zip(&results[si].1)
                .map(|(e, s)| e / s)
                .collect();
            Band::of(&r)
        };
        if let (Some((si, sl)), Some((ei, el))) = (best("strahl", false), best("embree", false)) {
            let agree = crate::io::compare::compare_answers(&results[si].0, &results[ei].0)
                .map(|c| c.share())
                .unwrap_or(f64::NAN);
            let band = ratio(si, ei);
            let single = match (best("strahl", true), best("embree", true)) {
                (Some((s1, _)), Some((e1, _))) => Some(ratio(s1, e1)),
                _ => None,
            };
            summary.row(vec![
                name.to_string(),
                set.len().to_string(),
                format!("{} {}", sl.accel, sl.mode),
                format!("{:.2}", sl.mrays_per_s),
                el.mode.clone(),
                format!("{:.2}", el.mrays_per_s),
                band.cell(),
                single.map(|b| b.cell()).unwrap_or_else(|| "-".into()),
                format!("{:.4}%", agree * 100.0),
            ]);
            if a.json {
                println!(
                    "{}",
                    serde_json::json!({"mesh": spec.name, "set": name, "summary": true,
                        "triangle": g.tri.name(), "embree_flags": g.embree_flags,
                        "strahl_best": format!("{} {}", sl.accel, sl.mode), "strahl_mrays_per_s": sl.mrays_per_s,
                        "embree_best": el.mode, "embree_mrays_per_s": el.mrays_per_s,
                        "ratio": band.median, "ratio_q1": band.q1, "ratio_q3": band.q3,
                        "single_ratio": single.map(|b| b.median),
                        "passes": a.passes, "agreement": agree, "threads": threads})
                );
            }
        }
    }
    Ok(summary)
}

/// `f`'s result and its seconds: wall-clock, or with `cpu` the CPU seconds
/// of the process's threads (all of them: rayon's and Embree's) where the
/// system reports them.
fn timed<R>(cpu: bool, f: impl FnOnce() -> R) -> (R, f64) {
    let c0 = if cpu {
        crate::measure::machine::process_cpu_secs()
    } else {
        None
    };
    let (r, wall) = crate::measure::time(f);
    match (
        c0,
        crate::measure::machine::process_cpu_secs().filter(|_| cpu),
    ) {
        (Some(a), Some(b)) => (r, b - a),
        _ => (r, wall),
    }
}

/// [`Engine::build`], its parts' seconds (`info`) scaled to the build's CPU
/// seconds with `cpu` (see [`timed`]).
fn build_timed<'m>(
    mesh: &'m crate::geometry::TriangleMesh,
    k: AccelKind,
    tri: TriKind,
    o: &crate::accel::BuildOptions,
    cpu: bool,
) -> Result<Engine<'m>> {
    let (e, secs) = timed(cpu, || Engine::build(mesh, k, tri, o));
    let mut e = e?;
    let parts = e.info.bvh2_secs + e.info.convert_secs;
    if cpu && parts > 0.0 {
        e.info.bvh2_secs *= secs / parts;
        e.info.convert_secs *= secs / parts;
    }
    Ok(e)
}

/// The build options of a `--variant`: `opts` with its `build=STEP`, if any.
fn variant_build_options(
    opts: &crate::accel::BuildOptions,
    spec: &str,
) -> Result<crate::accel::BuildOptions> {
    let mut o = *opts;
    for kv in spec.split(',') {
        match kv {
            "bins=adaptive" => o.adaptive_bins = true,
            "bins=fixed" => o.adaptive_bins = false,
            "slots=area" => o.area_slots = true,
            "slots=index" => o.area_slots = false,
            _ => {}
        }
        // `NAME=K` with `K` in `0..=max`
        let bounded = |name: &str, what: &str, max: usize| -> Result<Option<usize>> {
            let Some(k) = kv.strip_prefix(name).and_then(|r| r.strip_prefix('=')) else {
                return Ok(None);
            };
            match k.parse().ok().filter(|&k| k <= max) {
                Some(k) => Ok(Some(k)),
                None => Err(Error::invalid(format!(
                    "--variant {spec}: {name}={k} is not a {what} 0..={max}"
                ))),
            }
        };
        if let Some(k) = bounded(
            "small-sweep",
            "node size",
            crate::accel::build::SMALL_SWEEP_MAX,
        )? {
            o.small_sweep = k;
        }
        if let Some(k) = bounded(
            "reinsert",
            "round count",
            crate::accel::build::REINSERT_MAX as usize,
        )? {
            o.reinsert = k as u32;
        }
        if let Some(f) = kv.strip_prefix("spatial=") {
            o.spatial = f
                .parse()
                .ok()
                .filter(|f: &f32| (0.0..=crate::accel::build::SPATIAL_MAX).contains(f))
                .ok_or_else(|| {
                    Error::invalid(format!(
                        "--variant {spec}: spatial={f} is not a share 0..={}",
                        crate::accel::build::SPATIAL_MAX
                    ))
                })?;
        }
        if let Some(step) = kv.strip_prefix("build=") {
            o.steps = crate::accel::build::Steps::parse(step).ok_or_else(|| {
                Error::invalid(format!(
                    "--variant {spec}: unknown builder step '{step}' (legacy, merged, parallel, in-place, full)"
                ))
            })?;
        }
    }
    Ok(o)
}

/// Apply `--variant` settings to an engine.
fn apply_variant(e: &mut Engine, spec: &str) -> Result<()> {
    for kv in spec.split(',').filter(|s| !s.is_empty()) {
        if kv.starts_with("build=")
            || kv.starts_with("bins=")
            || kv.starts_with("small-sweep=")
            || kv.starts_with("reinsert=")
            || kv.starts_with("spatial=")
            || kv == "slots=area"
            || kv == "slots=index"
        {
            // Applied to the build options before the build.
            continue;
        }
        let bad = || {
            Error::invalid(format!(
                "--variant {spec}: cannot read '{kv}' (interval=on|off, single-below=N, soa=on|off, stream=auto|sorted|packets|single, kernel={}, packet={})",
                crate::accel::bvh::Kernel1::ALL
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join("|"),
                crate::accel::bvh::KernelP::ALL
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join("|")
            ))
        };
        let (k, v) = kv.split_once('=').ok_or_else(bad)?;
        match (k, v) {
            ("interval", "on") => e.set_packet_interval(true),
            ("interval", "off") => e.set_packet_interval(false),
            ("single-below", n) => e.set_single_below(n.parse().map_err(|_| bad())?),
            ("kernel", k) => {
                let k = crate::accel::bvh::Kernel1::parse(k).ok_or_else(bad)?;
                if !e.set_kernel1(k) {
                    return Err(Error::invalid(format!(
                        "--variant {spec}: kernel= applies to the wide BVHs (bvh4, bvh8) only"
                    )));
                }
            }
            ("packet", k) => {
                let k = crate::accel::bvh::KernelP::parse(k).ok_or_else(bad)?;
                if !e.set_kernelp(k) {
                    return Err(Error::invalid(format!(
                        "--variant {spec}: packet= applies to the wide BVHs (bvh4, bvh8) only"
                    )));
                }
            }
            ("soa", "on") => e.packet_soa = true,
            ("soa", "off") => e.packet_soa = false,
            ("stream", p) => {
                e.stream_policy = StreamPolicy::parse(&p.to_ascii_lowercase()).ok_or_else(bad)?
            }
            _ => return Err(bad()),
        }
    }
    Ok(())
}

mod erased {
    //! JSON lines of any serialisable value, behind one `dyn` type.
    /// Anything printed as one JSON line.
    pub trait Json {
        /// The value as one line of JSON.
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string(self).expect("report lines serialise")
        }
    }
}
