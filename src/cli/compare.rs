//! `strahl compare`: two answer files by the protocol's agreement rule.

use crate::io::rays;
use crate::{Error, Result};
use clap::Args;
use std::path::PathBuf;

/// `strahl compare`.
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

/// Run `strahl compare`; 1 when the agreement is below `--min-agree`.
pub fn run(a: CompareArgs) -> Result<i32> {
    if !(0.0..=1.0).contains(&a.min_agree) {
        return Err(Error::invalid(format!(
            "--min-agree {} is not in 0..=1",
            a.min_agree
        )));
    }
    let x = rays::read_answer(&a.a)?;
    let y = rays::read_answer(&a.b)?;
    let c = crate::io::compare::compare_answers(&x, &y)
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
