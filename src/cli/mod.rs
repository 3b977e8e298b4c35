//! The command line (clap derive): [`Cli`], its [`Command`]s and the
//! dispatch, [`run`]. Each subcommand has its file here, with its clap
//! arguments and the code that checks them and hands the measuring and
//! tracing layers plain option structs; every clap type of the crate lives
//! in this module.
//!
//! The named choices ([`crate::names::Named`]: `--accel`, `--triangle`,
//! `--mode`, ...) are parsed with [`named`], which lists their names as the
//! possible values in `--help`.

pub mod bench;
pub mod compare;
pub mod converge;
pub mod imgdiff;
pub mod merge;
pub mod perf;
pub mod rays;
pub mod render;
pub mod trace;

pub use bench::BenchArgs;
pub use compare::CompareArgs;
pub use converge::ConvergeArgs;
pub use imgdiff::ImgdiffArgs;
pub use merge::MergeArgs;
pub use perf::PerfArgs;
pub use rays::RaysArgs;
pub use render::RenderArgs;
pub use trace::TraceArgs;

use crate::accel::registry::{AccelKind, TriKind};
use crate::accel::{Algorithm, BuildOptions};
use crate::measure::machine::threads_or_all;
use crate::names::Named;
use crate::{Error, Result};
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand};

/// `strahl`: the parsed command line.
#[derive(Parser, Debug)]
#[command(
    name = "strahl",
    version,
    about = "A data-oriented SIMD ray tracer: SAH BVH, 4-wide BVH, Embree as the reference"
)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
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
    Perf(PerfArgs),
    /// The worker of `strahl perf`'s A/B runs (JSON lines on stdin/stdout; not for people).
    #[command(name = "perf-worker", hide = true)]
    PerfWorker(perf::WorkerArgs),
    /// Render a scene file (TOML, see scenes/) to a PNG and/or PFM image with the wavefront
    /// Whitted ray tracer: shadows (transparent ones through glass), mirrors, refraction.
    Render(render::RenderArgs),
    /// Merge the part files of a sharded render (`strahl render --shard K/N -o part-K.strahl`)
    /// into its image: checks that they are one render's, every shard once, and writes the
    /// image the render in one process makes, bit for bit.
    Merge(MergeArgs),
    /// Error against run time: a high-sample reference (rendered or read), then per sampler
    /// a series of renders of growing cost, each timed and measured (RMSE, relative MSE)
    /// against it; writes CSV, JSON, a log-log plot of RMSE against time with the fitted
    /// slopes, and an equal-time image grid.
    Converge(ConvergeArgs),
    /// Compare two images of one size (PNG, PPM/PGM, PFM, EXR): RMSE, the largest
    /// difference, the share of pixels that differ.
    Imgdiff(ImgdiffArgs),
}

/// Parse `--shard K/N` for clap.
pub fn parse_shard(s: &str) -> std::result::Result<crate::io::part::Shard, String> {
    crate::io::part::Shard::parse(s).map_err(|e| e.to_string())
}

/// Run a parsed command; the exit code on success.
pub fn run(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Bench(a) => bench::run(a),
        Command::Rays(a) => rays::run(a),
        Command::Trace(a) => trace::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Perf(a) => perf::run(a),
        Command::PerfWorker(a) => perf::run_worker(a),
        Command::Render(a) => render::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Converge(a) => converge::run(a),
        Command::Imgdiff(a) => imgdiff::run(a),
    }
}

/// The value parser of a named choice ([`Named`]): `#[arg(value_parser =
/// named::<AccelKind>())]`. Its names are the possible values that `--help`
/// and the error list.
pub fn named<T: Named + Send + Sync>() -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(T::ALL.iter().map(|v| Named::name(*v)))
        .map(|s: String| <T as Named>::parse(&s).expect("clap passes only the possible values"))
}

/// The acceleration structure options shared by the commands.
#[derive(Args, Debug, Clone)]
pub struct AccelArgs {
    /// Acceleration structure.
    #[arg(long, value_parser = named::<AccelKind>(), default_value = "bvh4")]
    pub accel: AccelKind,
    /// Triangle test: fast (Möller–Trumbore) or watertight (Woop et al. 2013).
    #[arg(long = "triangle", value_parser = named::<TriKind>(), default_value = "watertight")]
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
    /// BVH builder: spatial splits (SBVH) with up to this share of the triangle count
    /// again as extra references (0: none; Embree's high quality: 0.2; at most 1).
    #[arg(long, default_value_t = 0.0, value_name = "SHARE")]
    pub spatial_splits: f32,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

impl AccelArgs {
    /// The builder's options, checked.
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
            spatial: self.spatial_splits,
            ..Default::default()
        };
        o.check()?;
        Ok(o)
    }

    /// The worker threads (one per core for 0).
    pub fn threads(&self) -> usize {
        threads_or_all(self.threads)
    }
}

/// Check a primary set resolution (`--res`).
fn check_res(res: usize) -> Result<()> {
    if res == 0 || res > 16384 {
        return Err(Error::invalid(format!(
            "resolution {res} is out of range 1..=16384"
        )));
    }
    Ok(())
}

/// Embree's options from the `--embree-high` and `--embree-robust` flags.
#[cfg(embree)]
fn embree_options(high: bool, robust: bool, threads: usize) -> crate::embree::EmbreeOptions {
    use crate::embree::{EmbreeOptions, Quality};
    EmbreeOptions {
        quality: if high { Quality::High } else { Quality::Medium },
        robust,
        threads: Some(threads),
    }
}

/// The message of a flag that needs a build with Embree.
#[cfg(not(embree))]
fn needs_embree(flag: &str) -> Error {
    Error::invalid(format!(
        "{flag} needs a build with the embree feature: cargo build --release --features embree"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// A subcommand's `--help`.
    fn long_help(sub: &str) -> String {
        Cli::command()
            .find_subcommand_mut(sub)
            .unwrap()
            .render_long_help()
            .to_string()
    }

    #[test]
    fn named_choices_list_their_names() {
        let cli =
            Cli::try_parse_from(["strahl", "trace", "m", "r", "-o", "x", "--accel", "kdtree"])
                .unwrap();
        let Command::Trace(t) = cli.command else {
            panic!("not trace")
        };
        assert_eq!(t.accel.accel, AccelKind::KdTree);
        assert_eq!(t.accel.triangle, TriKind::Watertight);
        let e = Cli::try_parse_from(["strahl", "bench", "--accel", "octree"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("octree") && e.contains("bvh4") && e.contains("grid2"),
            "{e}"
        );
        let help = long_help("bench");
        for n in ["bvh8", "kdtree", "watertight", "packets", "stream"] {
            assert!(help.contains(n), "{n} not in --help:\n{help}");
        }
        let cli = Cli::try_parse_from([
            "strahl",
            "converge",
            "s.toml",
            "-o",
            "out",
            "--reference-sampler",
            "grid",
        ])
        .unwrap();
        let Command::Converge(c) = cli.command else {
            panic!("not converge")
        };
        assert_eq!(
            c.reference_sampler,
            crate::render::sampling::SamplerKind::Grid
        );
        let help = long_help("converge");
        assert!(
            help.contains("hammersley") && help.contains("adaptive"),
            "{help}"
        );
    }
}
