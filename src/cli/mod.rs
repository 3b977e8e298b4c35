//! The command line (clap derive): `bench`, `rays`, `trace`, `compare`.

use crate::accel::registry::{AccelKind, Engine, Mode, TriKind};
use crate::accel::{Algorithm, BuildOptions};
use crate::io::rays::{self, RayKind};
use crate::io::raysets::{DEFAULT_RESOLUTION, SET_NAMES, write_standard_sets};
use crate::measure::bench::{self, DEFAULT_MESH};
use crate::measure::{Table, cpu_model, isa, time};
use crate::trace::driver::{default_threads, with_threads};
use crate::{Error, Result};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "strahl",
    version,
    about = "A data-oriented SIMD ray tracer: SAH BVH, 4-wide BVH, Embree as the reference"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Build an accelerator and measure Mrays/s on the four standard ray sets.
    Bench(BenchArgs),
    /// Write the four standard ray sets of a mesh (primary, shadow, diffuse, random).
    Rays(RaysArgs),
    /// Trace a ray file and write the answer file (.hits or .occl, as the ray file's kind says).
    Trace(TraceArgs),
    /// Compare two answer files by the protocol's agreement rule.
    Compare(CompareArgs),
    /// Run the performance regression suite (perf/suite.toml) and regenerate perf/REPORT.md.
    ///
    /// Every case is timed as a ratio to a reference measured in the same run (Embree where
    /// built, else strahl's bvh2 single-ray kernel), over interleaved passes; a growth ladder
    /// fits build time and Mrays/s against triangle count. Results are JSON lines under
    /// perf/results/; --against a saved run exits with status 1 on a regression beyond the
    /// noise band. See perf/README.md.
    Perf(crate::measure::perf::PerfArgs),
    /// Render a scene file (TOML, see scenes/) to a PNG and/or PFM image with the wavefront
    /// Whitted ray tracer: shadows (transparent ones through glass), mirrors, refraction.
    Render(crate::render::RenderArgs),
    /// Error against run time: a high-sample reference (rendered or read), then per sampler
    /// a series of renders of growing cost, each timed and measured (RMSE, relative MSE)
    /// against it; writes CSV, JSON, a log-log plot of RMSE against time with the fitted
    /// slopes, and an equal-time image grid.
    Converge(crate::measure::converge::ConvergeArgs),
    /// Compare two images of one size (PNG, PPM/PGM, PFM, EXR): RMSE, the largest
    /// difference, the share of pixels that differ.
    Imgdiff(crate::measure::converge::ImgdiffArgs),
}

/// The acceleration structure options shared by the commands.
#[derive(Args, Debug, Clone)]
pub struct AccelArgs {
    /// Acceleration structure.
    #[arg(long, value_enum, default_value = "bvh4")]
    pub accel: AccelKind,
    /// Triangle test: fast (Möller–Trumbore) or watertight (Woop et al. 2013).
    #[arg(long = "triangle", value_enum, default_value = "watertight")]
    pub triangle: TriKind,
    /// BVH builder: binned[N] (SAH, N bins, default 32), sweep (exact SAH), median-prim, median-space.
    #[arg(long, default_value = "binned32")]
    pub builder: String,
    /// Largest leaf of the binary BVH (1..=64).
    #[arg(long, default_value_t = 8)]
    pub max_leaf: usize,
    /// SAH cost of a traversal step (the cost of a triangle test is 1).
    #[arg(long, default_value_t = 1.0)]
    pub traversal_cost: f32,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

impl AccelArgs {
    pub fn build_options(&self) -> Result<BuildOptions> {
        let algorithm = Algorithm::parse(&self.builder).ok_or_else(|| {
            Error::invalid(format!(
                "unknown builder '{}' (binned, binnedN with N in 2..=256, sweep, median-prim, median-space)",
                self.builder
            ))
        })?;
        let o = BuildOptions {
            algorithm,
            max_leaf: self.max_leaf,
            traversal_cost: self.traversal_cost,
            ..Default::default()
        };
        o.check()?;
        Ok(o)
    }
    pub fn threads(&self) -> usize {
        if self.threads == 0 {
            default_threads()
        } else {
            self.threads
        }
    }
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Mesh: an OBJ file (.obj or .obj.gz) or builtin:NAME (icosphere, soup, terrain, degenerate, quads, box).
    #[arg(default_value = DEFAULT_MESH)]
    pub mesh: String,
    #[command(flatten)]
    pub accel: AccelArgs,
    /// Also bench these accelerators (repeatable), e.g. --also bvh2.
    #[arg(long, value_enum)]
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
    #[arg(long, value_enum)]
    pub mode: Vec<Mode>,
    /// Packet kernel: trace the rest of a subtree one ray at a time when fewer lanes than this are active.
    #[arg(long)]
    pub single_below: Option<u32>,
    /// Stream mode: pick packets or single rays per batch by coherence (auto), or force one.
    #[arg(long, value_enum, default_value = "auto")]
    pub stream_policy: crate::trace::stream::StreamPolicy,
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

#[derive(Args, Debug)]
pub struct RaysArgs {
    /// Mesh: an OBJ file or builtin:NAME.
    pub mesh: String,
    /// Output directory; files are NAME.primary.rays, NAME.shadow.rays, ...
    #[arg(short, long)]
    pub out: PathBuf,
    /// Resolution of the primary set.
    #[arg(long, default_value_t = DEFAULT_RESOLUTION)]
    pub res: usize,
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

#[derive(Args, Debug)]
pub struct TraceArgs {
    /// Mesh: an OBJ file or builtin:NAME.
    pub mesh: String,
    /// Ray file (.rays).
    pub rays: PathBuf,
    /// Answer file to write (.hits for closest-hit rays, .occl for occlusion rays).
    #[arg(short, long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub accel: AccelArgs,
    /// Query mode: single rays, packets of 8 consecutive rays, or streams.
    #[arg(long, value_enum, default_value = "single")]
    pub mode: Mode,
    /// Tracer: strahl, or embree (the reference; needs the embree feature).
    #[arg(long, default_value = "strahl")]
    pub engine: String,
    /// Embree's query mode: single, packet8, packet16 or stream (coherent flag for files named *primary* or *shadow*).
    #[arg(long, default_value = "single")]
    pub embree_mode: String,
    /// Embree: the robust scene flag.
    #[arg(long)]
    pub embree_robust: bool,
    /// Embree: build quality high instead of medium.
    #[arg(long)]
    pub embree_high: bool,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// First answer file (.hits or .occl).
    pub a: PathBuf,
    /// Second answer file, of the same kind and length.
    pub b: PathBuf,
    /// Exit with status 1 when the agreeing share is below this (0..=1).
    #[arg(long, default_value_t = 1.0)]
    pub min_agree: f64,
}

/// Run a parsed command; the exit code on success.
pub fn run(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Bench(a) => cmd_bench(a),
        Command::Rays(a) => cmd_rays(a),
        Command::Trace(a) => cmd_trace(a),
        Command::Compare(a) => cmd_compare(a),
        Command::Perf(a) => crate::measure::perf::run(a),
        Command::Render(a) => crate::render::run(a),
        Command::Converge(a) => crate::measure::converge::run(a),
        Command::Imgdiff(a) => crate::measure::converge::run_imgdiff(a),
    }
}

fn check_res(res: usize) -> Result<()> {
    if res == 0 || res > 16384 {
        return Err(Error::invalid(format!(
            "resolution {res} is out of range 1..=16384"
        )));
    }
    Ok(())
}

fn cmd_rays(a: RaysArgs) -> Result<i32> {
    check_res(a.res)?;
    let spec = bench::load_mesh(&a.mesh)?;
    let threads = if a.threads == 0 {
        default_threads()
    } else {
        a.threads
    };
    with_threads(threads, || -> Result<i32> {
        let engine = Engine::build(
            &spec.mesh,
            AccelKind::Bvh4,
            TriKind::Watertight,
            &BuildOptions::default(),
        )?;
        let sets = bench::make_sets(&engine, &spec.view, a.res);
        write_standard_sets(&a.out, &spec.name, &sets)?;
        for (name, set) in sets.iter() {
            println!(
                "{}: {} rays",
                a.out.join(format!("{}.{name}.rays", spec.name)).display(),
                set.len()
            );
        }
        Ok(0)
    })?
}

fn cmd_trace(a: TraceArgs) -> Result<i32> {
    let opts = a.accel.build_options()?;
    let spec = bench::load_mesh(&a.mesh)?;
    let set = rays::read_rays(&a.rays)?;
    let want = match set.kind {
        RayKind::Closest => "hits",
        RayKind::Occlusion => "occl",
    };
    if let Some(ext) = a.out.extension().and_then(|e| e.to_str())
        && (ext == "hits" || ext == "occl")
        && ext != want
    {
        return Err(Error::invalid(format!(
            "{} holds {} rays, so the answer is a .{want} file, not .{ext}",
            a.rays.display(),
            set.kind.name()
        )));
    }
    let threads = a.accel.threads();
    if a.engine == "embree" {
        return trace_embree(&a, &spec.mesh, &set, threads);
    }
    if a.engine != "strahl" {
        return Err(Error::invalid(format!(
            "--engine {}: strahl or embree",
            a.engine
        )));
    }
    with_threads(threads, || -> Result<i32> {
        let engine = Engine::build(&spec.mesh, a.accel.accel, a.accel.triangle, &opts)?;
        let (ans, secs) = time(|| engine.trace(&set, a.mode));
        rays::write_answer(&a.out, &ans)?;
        eprintln!(
            "{}: {} {} rays, {} {} {}, {threads} threads: {:.3} s, {:.2} Mrays/s",
            a.out.display(),
            set.len(),
            set.kind.name(),
            engine.accel.name(),
            engine.tri().name(),
            a.mode.name(),
            secs,
            set.len() as f64 / secs / 1e6
        );
        Ok(0)
    })?
}

#[cfg(not(embree))]
fn trace_embree(
    _: &TraceArgs,
    _: &crate::geometry::TriangleMesh,
    _: &rays::RaySet,
    _: usize,
) -> Result<i32> {
    Err(Error::invalid(
        "--engine embree needs a build with the embree feature: cargo build --release --features embree",
    ))
}

#[cfg(embree)]
fn trace_embree(
    a: &TraceArgs,
    mesh: &crate::geometry::TriangleMesh,
    set: &rays::RaySet,
    threads: usize,
) -> Result<i32> {
    use crate::embree::{EmbreeMode, EmbreeOptions, EmbreeScene, Quality};
    let mode: EmbreeMode = a.embree_mode.parse().map_err(|_| {
        Error::invalid(format!(
            "--embree-mode {}: single, packet8, packet16 or stream",
            a.embree_mode
        ))
    })?;
    let opts = EmbreeOptions {
        quality: if a.embree_high {
            Quality::High
        } else {
            Quality::Medium
        },
        robust: a.embree_robust,
        threads: Some(threads),
    };
    with_threads(threads, || -> Result<i32> {
        let scene = EmbreeScene::new(mesh, opts)?;
        let coherent = a.rays.to_string_lossy().contains("primary")
            || a.rays.to_string_lossy().contains("shadow");
        let (ans, secs) = time(|| match set.kind {
            RayKind::Closest => {
                let mut h = vec![crate::math::Hit::MISS; set.len()];
                scene.intersect(&set.rays, mode, coherent, &mut h);
                rays::Answer::Hits(h)
            }
            RayKind::Occlusion => {
                let mut o = vec![false; set.len()];
                scene.occluded(&set.rays, mode, coherent, &mut o);
                rays::Answer::Occl(o)
            }
        });
        rays::write_answer(&a.out, &ans)?;
        eprintln!(
            "{}: {} {} rays, embree {}, {threads} threads: {:.3} s, {:.2} Mrays/s",
            a.out.display(),
            set.len(),
            set.kind.name(),
            mode.as_str(),
            secs,
            set.len() as f64 / secs / 1e6
        );
        Ok(0)
    })?
}

fn cmd_compare(a: CompareArgs) -> Result<i32> {
    if !(0.0..=1.0).contains(&a.min_agree) {
        return Err(Error::invalid(format!(
            "--min-agree {} is not in 0..=1",
            a.min_agree
        )));
    }
    let x = rays::read_answer(&a.a)?;
    let y = rays::read_answer(&a.b)?;
    let c = rays::compare_answers(&x, &y)
        .map_err(|e| Error::invalid(format!("{} vs {}: {e}", a.a.display(), a.b.display())))?;
    println!("{} vs {}", a.a.display(), a.b.display());
    println!("{c}");
    let share = c.share();
    if share < a.min_agree {
        println!(
            "agreement {:.6}% is below --min-agree {:.6}%",
            share * 100.0,
            a.min_agree * 100.0
        );
        return Ok(1);
    }
    Ok(0)
}

fn cmd_bench(a: BenchArgs) -> Result<i32> {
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
        return crate::measure::tradeoff::run_bench(&a, dir);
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
        return Err(Error::invalid(
            "--vs embree needs a build with the embree feature: cargo build --release --features embree",
        ));
    }
    let opts = a.accel.build_options()?;
    let spec = bench::load_mesh(&a.mesh)?;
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
            let eo = crate::embree::EmbreeOptions {
                quality: if a.embree_high {
                    crate::embree::Quality::High
                } else {
                    crate::embree::Quality::Medium
                },
                robust: a.embree_robust,
                threads: Some(threads),
            };
            let (scene, secs) = time(|| crate::embree::EmbreeScene::new(&spec.mesh, eo));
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
                builder: format!("{:?}", eo.quality).to_lowercase(),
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
                let agree = rays::compare_answers(&results[si].0, &results[ei].0)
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
                e.stream_policy = crate::trace::stream::StreamPolicy::parse(&p.to_ascii_lowercase())
                    .ok_or_else(bad)?
            }
            _ => return Err(bad()),
        }
    }
    Ok(())
}

mod erased {
    /// Anything printed as one JSON line.
    pub trait Json {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string(self).expect("report lines serialise")
        }
    }
}
