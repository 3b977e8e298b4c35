//! `--baseline-rev REV`: build another revision of strahl for an A/B run.
//!
//! The revision is checked out with `git worktree add --detach` into a
//! scratch folder under `target/perf-ab/` of the current checkout, built
//! there with `cargo build --release` and the features of this build (`--features
//! embree` where Embree is linked, else `STRAHL_EMBREE=0`), with
//! `CARGO_TARGET_DIR=target/perf-ab/target` shared by every such build (so a
//! second revision builds incrementally), and with cargo's configuration as
//! found from the worktree (its own `.cargo/config.toml` and, since the
//! worktree lies inside this checkout, this one's: the same `target-cpu`) and
//! this process's environment (`RUSTFLAGS`). The binary is copied to
//! `target/perf-ab/bin/strahl-COMMIT-FEATURES` (reused by later runs) and the
//! worktree is removed, also when the build fails.

use crate::measure::machine::features;
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Run `git ARGS` in `dir`: its trimmed stdout, or its stderr as the error.
fn git(dir: &Path, args: &[&str]) -> std::result::Result<String, String> {
    let o = Command::new("git")
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run git: {e}"))?;
    if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).trim().to_string())
    } else {
        Err(String::from_utf8_lossy(&o.stderr).trim().to_string())
    }
}

/// The full commit id of `rev` in the repository around `dir`.
pub fn resolve_rev(dir: &Path, rev: &str) -> Result<String> {
    if rev.starts_with('-') {
        return Err(Error::invalid(format!("'{rev}' is not a revision")));
    }
    git(dir, &["rev-parse", "--show-toplevel"]).map_err(|e| {
        Error::invalid(format!(
            "--baseline-rev needs a git checkout ({}: {e})",
            dir.display()
        ))
    })?;
    git(
        dir,
        &[
            "rev-parse",
            "--verify",
            "--quiet",
            &format!("{rev}^{{commit}}"),
        ],
    )
    .ok()
    .filter(|s| !s.is_empty())
    .ok_or_else(|| {
        Error::invalid(format!(
            "unknown revision '{rev}' (git rev-parse found no commit of that name)"
        ))
    })
}

/// Removes a scratch worktree when dropped.
struct Scratch {
    top: PathBuf,
    dir: PathBuf,
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let d = self.dir.to_string_lossy().into_owned();
        if git(&self.top, &["worktree", "remove", "--force", &d]).is_err() {
            let _ = std::fs::remove_dir_all(&self.dir);
            let _ = git(&self.top, &["worktree", "prune"]);
        }
    }
}

/// Build `rev` of the repository around `dir` as described in the [module
/// docs](self); the path of its binary. `progress`: cargo's output on stderr.
pub fn build_rev(dir: &Path, rev: &str, progress: bool) -> Result<PathBuf> {
    let sha = resolve_rev(dir, rev)?;
    let top = PathBuf::from(git(dir, &["rev-parse", "--show-toplevel"]).map_err(Error::invalid)?);
    let root = top.join("target").join("perf-ab");
    let short = &sha[..12.min(sha.len())];
    let bin = root
        .join("bin")
        .join(format!("strahl-{short}-{}", features()));
    if bin.is_file() {
        if progress {
            eprintln!(
                "perf: baseline {rev} = {short}: {} (built before)",
                bin.display()
            );
        }
        return Ok(bin);
    }
    let wt = root.join(format!("worktree-{short}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&wt);
    std::fs::create_dir_all(&root).map_err(|e| Error::io(&root, e))?;
    let wts = wt.to_string_lossy().into_owned();
    git(&top, &["worktree", "add", "--detach", &wts, &sha]).map_err(|e| {
        Error::invalid(format!(
            "cannot check out {rev} ({short}) into {}: {e}",
            wt.display()
        ))
    })?;
    let scratch = Scratch {
        top: top.clone(),
        dir: wt.clone(),
    };
    let target = root.join("target");
    let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    cmd.args(["build", "--release", "--bin", "strahl"])
        .current_dir(&wt)
        .env("CARGO_TARGET_DIR", &target)
        .stdin(Stdio::null());
    if cfg!(embree) {
        cmd.args(["--features", "embree"]);
    } else {
        cmd.env("STRAHL_EMBREE", "0");
    }
    if !progress {
        cmd.stdout(Stdio::null()).stderr(Stdio::null());
    } else {
        eprintln!(
            "perf: building baseline {rev} = {short} in {} (CARGO_TARGET_DIR={})",
            wt.display(),
            target.display()
        );
    }
    let status = cmd
        .status()
        .map_err(|e| Error::invalid(format!("cannot run cargo: {e}")))?;
    if !status.success() {
        return Err(Error::invalid(format!(
            "building {rev} ({short}) failed: `cargo build --release` in {} exited with {status}{}",
            wt.display(),
            if progress {
                " (its output is above)"
            } else {
                ""
            }
        )));
    }
    let built = target.join("release").join("strahl");
    let dest_dir = root.join("bin");
    std::fs::create_dir_all(&dest_dir).map_err(|e| Error::io(&dest_dir, e))?;
    let tmp = dest_dir.join(format!(".strahl-{short}.{}.tmp", std::process::id()));
    std::fs::copy(&built, &tmp).map_err(|e| Error::io(&built, e))?;
    std::fs::rename(&tmp, &bin).map_err(|e| Error::io(&bin, e))?;
    drop(scratch);
    Ok(bin)
}
