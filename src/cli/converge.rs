//! `strahl converge`: error against run time; the study itself is
//! [`crate::measure::converge`].

use super::named;
use crate::Result;
use crate::io::part::Shard;
use crate::measure::converge::{
    self, ConvergeOptions, DEFAULT_REFERENCE_SPP, DEFAULT_SAMPLERS, DEFAULT_SPP, DEFAULT_THRESHOLDS,
};
use crate::render::sampling::SamplerKind;
use crate::trace::driver::time;
use clap::Args;
use std::path::PathBuf;

/// `strahl converge`.
#[derive(Args, Debug, Clone)]
pub struct ConvergeArgs {
    /// Scene file (TOML), or builtin:card / builtin:whitted.
    #[arg(required_unless_present = "merge")]
    pub scene: Option<PathBuf>,
    /// Output directory (made if missing): converge.csv, converge.json,
    /// converge.png, equal_time.png, and reference.pfm when rendered here;
    /// with --shard K/N the shard's part, converge-part-K-of-N.strahl.
    #[arg(short, long, required_unless_present = "merge")]
    pub out: Option<PathBuf>,
    /// Run only the renders whose index is K mod N (0 is the reference, then
    /// the series in the CSV's order) and write them as a part file into
    /// the output directory, for --merge.
    #[arg(long, value_name = "K/N", value_parser = super::parse_shard, conflicts_with = "merge")]
    pub shard: Option<Shard>,
    /// Merge the parts in DIR (converge-part-*.strahl, every shard once)
    /// into the files one run writes, in DIR; the study's options are the
    /// parts'.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scene", "out"])]
    pub merge: Option<PathBuf>,
    /// Samplers to compare, comma-separated: grid, random, poisson, jitter,
    /// adaptive, hammersley, sobol; sobol+variance and random+variance: the
    /// series' spp on average under variance allocation.
    #[arg(long, default_value = DEFAULT_SAMPLERS)]
    pub samplers: String,
    /// Read the reference image (.pfm, or .exr) instead of rendering one; its
    /// size is the size of the renders unless --width is given (then they
    /// must agree).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Samples per pixel of the rendered reference (16 times the series' largest
    /// count by default, so that its own noise adds 3% to their RMSE).
    #[arg(long, default_value_t = DEFAULT_REFERENCE_SPP)]
    pub reference_spp: u32,
    /// Sampler of the rendered reference.
    #[arg(long, value_parser = named::<SamplerKind>(), default_value = "jitter")]
    pub reference_sampler: SamplerKind,
    /// Samples per pixel of the uniform samplers' renders, comma-separated.
    #[arg(long, default_value = DEFAULT_SPP)]
    pub spp_series: String,
    /// Refinement thresholds of the adaptive sampler's renders, comma-separated.
    #[arg(long, default_value = DEFAULT_THRESHOLDS)]
    pub thresholds: String,
    /// Image width (the height follows the scene's aspect); default 128, or
    /// the reference's size.
    #[arg(long)]
    pub width: Option<u32>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Seed of the series' renders (the rendered reference uses another,
    /// derived from it, so that its noise is independent of theirs).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time each render this many times and keep the fastest (the images
    /// are the same: rendering is deterministic).
    #[arg(long, default_value_t = 1)]
    pub repeats: u32,
    /// Time budget of the equal-time grid in seconds (default: the longest
    /// time that every sampler reaches).
    #[arg(long)]
    pub budget: Option<f64>,
}

impl ConvergeArgs {
    /// The study's options.
    pub fn options(self) -> ConvergeOptions {
        ConvergeOptions {
            scene: self.scene.unwrap_or_default(),
            out: self.out.unwrap_or_default(),
            samplers: self.samplers,
            reference: self.reference,
            reference_spp: self.reference_spp,
            reference_sampler: self.reference_sampler,
            spp_series: self.spp_series,
            thresholds: self.thresholds,
            width: self.width,
            threads: self.threads,
            seed: self.seed,
            repeats: self.repeats,
            budget: self.budget,
        }
    }
}

/// Run `strahl converge`.
pub fn run(a: ConvergeArgs) -> Result<i32> {
    if let Some(dir) = &a.merge {
        return converge::run_merge(dir);
    }
    match a.shard {
        Some(s) => {
            let (path, secs) = time(|| converge::converge_shard(&a.clone().options(), s));
            println!("wrote {} (shard {s}) in {:.3} s", path?.display(), secs);
            Ok(0)
        }
        None => converge::run(a.options()),
    }
}
