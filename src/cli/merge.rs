//! `strahl merge`: the part files of a sharded render into its image
//! ([`crate::render::shard::merge`]).

use super::render::image_outputs;
use crate::error::Result;
use crate::render::film::ImageFormat;
use crate::render::shard;
use crate::trace::driver::time;
use clap::Args;
use std::path::PathBuf;

/// `strahl merge`.
#[derive(Args, Debug, Clone)]
pub struct MergeArgs {
    /// The part files (`strahl render --shard K/N -o part-K.strahl`), every shard of one render once.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Output image: .png (8-bit, as the scene's [film] said) or .pfm (linear radiance).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Also write the linear radiance to this HDR file (.pfm).
    #[arg(long)]
    pub hdr: Option<PathBuf>,
}

/// Run `strahl merge`: check the outputs, read and check the parts, merge,
/// write the image(s). Nothing is written when anything fails.
pub fn run(a: MergeArgs) -> Result<i32> {
    let outputs = image_outputs(&a.out, a.hdr.as_ref())?;
    let (merged, merge_secs) = time(|| shard::merge(&a.parts));
    let m = merged?;
    let (written, write_secs) = time(|| -> Result<()> {
        for (p, fmt) in &outputs {
            match fmt {
                ImageFormat::Png => m.film.write_png(p, &m.film_settings)?,
                ImageFormat::Pfm => m.film.write_pfm(p)?,
            }
        }
        Ok(())
    });
    written?;
    let names: Vec<String> = outputs.iter().map(|o| o.0.display().to_string()).collect();
    println!(
        "{}: {} x {} of {}, merged from {} shards ({} tiles)",
        names.join(", "),
        m.film.width,
        m.film.height,
        m.scene,
        m.shards,
        m.tiles
    );
    println!("time: merge {merge_secs:.3} s, write {write_secs:.3} s");
    Ok(0)
}
