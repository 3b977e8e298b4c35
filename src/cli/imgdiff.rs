//! `strahl imgdiff`: compare two images of one size.

use crate::Result;
use crate::measure::converge::{self, ImgdiffOptions};
use clap::Args;
use std::path::PathBuf;

/// `strahl imgdiff`.
#[derive(Args, Debug, Clone)]
pub struct ImgdiffArgs {
    /// First image: .png, .ppm/.pgm/.pnm (8-bit), .pfm or .exr (float).
    pub a: PathBuf,
    /// Second image, of the same size and kind (8-bit or float).
    pub b: PathBuf,
    /// Leave out this many pixels at each edge.
    #[arg(long, default_value_t = 0)]
    pub ignore_border: u32,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Run `strahl imgdiff`.
pub fn run(a: ImgdiffArgs) -> Result<i32> {
    converge::run_imgdiff(ImgdiffOptions {
        a: a.a,
        b: a.b,
        ignore_border: a.ignore_border,
        json: a.json,
    })
}
