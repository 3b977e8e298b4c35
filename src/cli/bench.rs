//! `strahl bench`: build figures and Mrays/s on the four standard ray sets,
//! strahl's modes against each other and (with `--vs embree`) against
//! Embree, interleaved; `--tradeoffs DIR` runs [`crate::measure::tradeoff`]
//! instead.

use super::{AccelArgs, check_res, named};
use crate::accel::registry::{AccelKind, Engine, Mode};
use crate::io::raysets::{DEFAULT_RESOLUTION, SET_NAMES};
use crate::measure::bench;
use crate::measure::mesh::{DEFAULT_MESH, load_mesh};
use crate::measure::tradeoff::{self, TradeoffOptions};
use crate::measure::{Table, cpu_model, isa};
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
    /// Timed passes per set (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 5)]
    pub passes: usize,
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
    /// Also time a variant of the first accelerator, interleaved with the others (repeatable):
    /// comma-separated settings interval=on|off, single-below=N, stream=auto|sorted|packets|single.
    #[arg(long)]
    pub variant: Vec<String>,
    /// One JSON object per line instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Run a reference in the same process, interleaved: `embree` (needs the embree feature).
    #[arg(long)]
    pub vs: Option<String>,
    /// Embree: build quality high instead of medium.
    #[arg(long)]
    pub embree_high: bool,
    /// Embree: the robust scene flag (watertight, tmin handling).
    #[arg(long)]
    pub embree_robust: bool,
    /// Write the tracer's trade-offs into DIR instead: the fast against the watertight
    /// triangle test (hole rate on closed meshes against Mrays/s) and the BVH builders (SAH
    /// cost and Mrays/s against build time), as CSV, JSON and a PNG plot each.
    #[arg(long, value_name = "DIR")]
    pub tradeoffs: Option<PathBuf>,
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
    if a.passes == 0 || a.passes > 1000 {
        return Err(Error::invalid("--passes must be in 1..=1000"));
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
    let emit = |v: &dyn erased::Json| {
        if a.json {
            println!("{}", v.json());
        }
    };
    with_threads(threads, || -> Result<i32> {
        if !a.json {
            println!(
                "strahl bench: {} ({} triangles, loaded in {:.2} s), {threads} threads, CPU {}, SIMD {}",
                spec.name,
                spec.mesh.len(),
                spec.load_secs,
                cpu_model(),
                isa()
            );
        }
        let mut engines = Vec::new();
        let mut builds = Table::new(&[
            "engine", "accel", "triangle", "builder", "build ms", "Mtris/s", "nodes", "node B",
            "leaf B", "B/tri", "SAH",
        ]);
        let mut labels: Vec<String> = kinds.iter().map(|_| String::new()).collect();
        let mut kinds = kinds.clone();
        for v in &a.variant {
            kinds.push(kinds[0]);
            labels.push(v.clone());
        }
        for (&k, label) in kinds.iter().zip(&labels) {
            let mut e = Engine::build(&spec.mesh, k, a.accel.triangle, &opts)?;
            if let Some(n) = a.single_below {
                e.set_single_below(n);
            }
            e.stream_policy = a.stream_policy;
            e.set_packet_interval(!a.no_packet_interval);
            apply_variant(&mut e, label)?;
            let bl = bench::build_line(&spec.name, &e, &opts, threads);
            emit(&bl);
            builds.row(vec![
                "strahl".into(),
                bl.accel.clone(),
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
            engines.push(e);
        }
        #[cfg(embree)]
        let embree_scene = if vs_embree {
            let eo = super::embree_options(a.embree_high, a.embree_robust, threads);
            let (scene, secs) =
                crate::measure::time(|| crate::embree::EmbreeScene::new(&spec.mesh, eo));
            let scene = scene?;
            let bytes = scene.memory_bytes();
            let bl = bench::BuildLine {
                mesh: spec.name.clone(),
                accel: "embree".into(),
                triangle: if eo.robust {
                    "robust".into()
                } else {
                    "default".into()
                },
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
            Some(scene)
        } else {
            None
        };
        if !a.json {
            println!("\n{}", builds.markdown());
        }
        let mut contenders = Vec::new();
        for (e, label) in engines.iter().zip(&labels) {
            for mode in bench::STRAHL_MODES {
                if a.mode.is_empty() || a.mode.iter().any(|m| m.name() == *mode) {
                    let mut c = bench::Contender::strahl(e, mode)?;
                    if !label.is_empty() {
                        c.mode = format!("{mode} [{label}]");
                    }
                    contenders.push(c);
                }
            }
        }
        #[cfg(embree)]
        if let Some(scene) = &embree_scene {
            contenders.extend(bench::vs_embree::contenders(scene));
        }
        // The sets are made with the first engine's hits (bvh4 by default).
        let sets = bench::make_sets(&engines[0], &spec.view, a.res);
        let mut summary = Table::new(&[
            "set",
            "rays",
            "strahl best",
            "Mrays/s",
            "embree best",
            "Mrays/s",
            "ratio",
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
            let results = bench::run_interleaved_refs(&cs, name, set, a.passes);
            let mut table = Table::new(&[
                "engine", "accel", "mode", "Mrays/s", "median s", "min s", "max s",
            ]);
            let mut lines = Vec::new();
            for (c, (_, secs)) in cs.iter().zip(&results) {
                let tl = c.line(&spec.name, name, threads, set.len(), secs);
                emit(&tl);
                table.row(vec![
                    c.engine.clone(),
                    c.accel.clone(),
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
                    "{name}: {} {} rays\n{}",
                    set.len(),
                    set.kind.name(),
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
            let best = |engine: &str| {
                lines
                    .iter()
                    .enumerate()
                    .filter(|(_, l)| l.engine == engine)
                    .max_by(|x, y| x.1.mrays_per_s.total_cmp(&y.1.mrays_per_s))
            };
            if let (Some((si, sl)), Some((ei, el))) = (best("strahl"), best("embree")) {
                let agree = crate::io::compare::compare_answers(&results[si].0, &results[ei].0)
                    .map(|c| c.share())
                    .unwrap_or(f64::NAN);
                summary.row(vec![
                    name.to_string(),
                    set.len().to_string(),
                    format!("{} {}", sl.accel, sl.mode),
                    format!("{:.2}", sl.mrays_per_s),
                    el.mode.clone(),
                    format!("{:.2}", el.mrays_per_s),
                    format!("{:.2}", sl.mrays_per_s / el.mrays_per_s),
                    format!("{:.4}%", agree * 100.0),
                ]);
                if a.json {
                    println!(
                        "{}",
                        serde_json::json!({"mesh": spec.name, "set": name, "summary": true,
                            "strahl_best": format!("{} {}", sl.accel, sl.mode), "strahl_mrays_per_s": sl.mrays_per_s,
                            "embree_best": el.mode, "embree_mrays_per_s": el.mrays_per_s,
                            "ratio": sl.mrays_per_s / el.mrays_per_s, "agreement": agree, "threads": threads})
                    );
                }
            }
        }
        if vs_embree && !a.json {
            println!(
                "strahl against embree ({threads} threads):\n{}",
                summary.markdown()
            );
        }
        Ok(0)
    })?
}

/// Apply `--variant` settings to an engine.
fn apply_variant(e: &mut Engine, spec: &str) -> Result<()> {
    for kv in spec.split(',').filter(|s| !s.is_empty()) {
        let bad = || {
            Error::invalid(format!(
                "--variant {spec}: cannot read '{kv}' (interval=on|off, single-below=N, stream=auto|sorted|packets|single)"
            ))
        };
        let (k, v) = kv.split_once('=').ok_or_else(bad)?;
        match (k, v) {
            ("interval", "on") => e.set_packet_interval(true),
            ("interval", "off") => e.set_packet_interval(false),
            ("single-below", n) => e.set_single_below(n.parse().map_err(|_| bad())?),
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
