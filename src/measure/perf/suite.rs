//! The suite file (`perf/suite.toml`, `perf/quick.toml`): settings, cases
//! and the growth ladder, read and checked once. Accelerators, triangle
//! tests and query modes are parsed into [`AccelKind`], [`TriKind`] and
//! [`Mode`] as the file is read, so an unknown name is an error naming the
//! file (and the line), and nothing later parses them again.

use super::DEFAULT_MIN_BAND;
use crate::accel::registry::{AccelKind, Mode, TriKind};
use crate::io::raysets::SET_NAMES;
use crate::measure::mesh::MeshSource;
use crate::names::Named;
use crate::{Error, Result};
use serde::{Deserialize, Deserializer};
use std::path::{Path, PathBuf};

/// A suite: settings, cases and an optional growth ladder.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    /// The file it was read from (for messages).
    #[serde(skip)]
    pub path: PathBuf,
    /// `[settings]`.
    #[serde(default)]
    pub settings: Settings,
    /// The `[[case]]` tables, in file order.
    #[serde(default, rename = "case")]
    pub cases: Vec<Case>,
    /// `[growth]`, if the suite has a ladder.
    #[serde(default)]
    pub growth: Option<Growth>,
}

/// `[settings]`: what every case shares unless it says otherwise.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Timed, interleaved passes per case (after one warm-up).
    #[serde(default = "default_passes")]
    pub passes: usize,
    /// Resolution of the primary set (`res` x `res` rays; the random set has as many).
    #[serde(default = "default_res")]
    pub res: usize,
    /// Worker threads (0: one per core).
    #[serde(default = "default_threads_setting")]
    pub threads: usize,
    /// The smallest noise band, a fraction (0.02 = 2%).
    #[serde(default = "default_min_band")]
    pub min_band: f64,
    /// Builds per mesh in the growth ladder (the median is kept).
    #[serde(default = "default_build_passes")]
    pub build_passes: usize,
}

fn default_passes() -> usize {
    7
}
fn default_res() -> usize {
    512
}
fn default_threads_setting() -> usize {
    2
}
fn default_min_band() -> f64 {
    DEFAULT_MIN_BAND
}
fn default_build_passes() -> usize {
    3
}
fn default_accel() -> AccelKind {
    AccelKind::Bvh4
}
fn default_triangle() -> TriKind {
    TriKind::Watertight
}
fn default_mode() -> Mode {
    Mode::Single
}
fn default_sets() -> Vec<String> {
    SET_NAMES.iter().map(|s| s.to_string()).collect()
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            passes: default_passes(),
            res: default_res(),
            threads: default_threads_setting(),
            min_band: default_min_band(),
            build_passes: default_build_passes(),
        }
    }
}

/// `[[case]]`: one timed configuration.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// A unique name: the key by which runs are compared.
    pub name: String,
    /// `builtin:NAME`, `builtin:FAMILY:SIZE` or an OBJ path.
    pub mesh: String,
    /// One of the standard sets: primary, shadow, diffuse, random.
    pub set: String,
    /// The structure (bvh4 when absent).
    #[serde(default = "default_accel", deserialize_with = "named")]
    pub accel: AccelKind,
    /// The triangle test (watertight when absent).
    #[serde(default = "default_triangle", deserialize_with = "named")]
    pub triangle: TriKind,
    /// One of strahl's query modes (single when absent).
    #[serde(default = "default_mode", deserialize_with = "named")]
    pub mode: Mode,
    /// Worker threads; the settings' when absent (0: one per core).
    #[serde(default)]
    pub threads: Option<usize>,
}

/// `[growth]`: a ladder of meshes of rising size.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Growth {
    /// Mesh names, as in a case; missing files are skipped.
    pub meshes: Vec<String>,
    /// The sets traced (all four when absent).
    #[serde(default = "default_sets")]
    pub sets: Vec<String>,
    /// strahl's triangle test (watertight when absent).
    #[serde(default = "default_triangle", deserialize_with = "named")]
    pub triangle: TriKind,
    /// The ladder's worker threads (the settings' when absent).
    #[serde(default)]
    pub threads: Option<usize>,
    /// The ladder's passes (the settings' when absent).
    #[serde(default)]
    pub passes: Option<usize>,
    /// The ladder's primary set resolution (the settings' when absent).
    #[serde(default)]
    pub res: Option<usize>,
}

/// A named choice from its name in the file; the message lists the names.
fn named<'de, D: Deserializer<'de>, T: Named>(d: D) -> std::result::Result<T, D::Error> {
    let s = String::deserialize(d)?;
    T::parse(&s).ok_or_else(|| serde::de::Error::custom(T::unknown(&s)))
}

impl Suite {
    /// Read and check a suite file.
    pub fn load(path: &Path) -> Result<Suite> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Suite::parse(&text, path)
    }

    /// Parse and check a suite; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Suite> {
        let mut s: Suite = toml::from_str(text)
            .map_err(|e| Error::format(path, e.to_string().trim_end().to_string()))?;
        s.path = path.to_path_buf();
        s.check()?;
        Ok(s)
    }

    fn err(&self, msg: impl Into<String>) -> Error {
        Error::format(&self.path, msg)
    }

    fn check(&self) -> Result<()> {
        let st = &self.settings;
        if !(1..=1000).contains(&st.passes) {
            return Err(self.err(format!(
                "settings.passes = {} is not in 1..=1000",
                st.passes
            )));
        }
        if !(1..=16384).contains(&st.res) {
            return Err(self.err(format!("settings.res = {} is not in 1..=16384", st.res)));
        }
        if st.threads > 4096 {
            return Err(self.err(format!(
                "settings.threads = {} is more than 4096",
                st.threads
            )));
        }
        if !(0.0..1.0).contains(&st.min_band) {
            return Err(self.err(format!(
                "settings.min_band = {} is not in 0..1 (a fraction)",
                st.min_band
            )));
        }
        if !(1..=100).contains(&st.build_passes) {
            return Err(self.err(format!(
                "settings.build_passes = {} is not in 1..=100",
                st.build_passes
            )));
        }
        if self.cases.is_empty() && self.growth.is_none() {
            return Err(self.err("the suite has no [[case]] and no [growth]"));
        }
        for (i, c) in self.cases.iter().enumerate() {
            let what = format!("case '{}'", c.name);
            if c.name.trim().is_empty() {
                return Err(self.err(format!("case {} has an empty name", i + 1)));
            }
            if self.cases[..i].iter().any(|d| d.name == c.name) {
                return Err(self.err(format!(
                    "{what} is named twice (names are the keys of comparisons)"
                )));
            }
            MeshSource::parse(&c.mesh).map_err(|m| self.err(format!("{what}: {m}")))?;
            if !SET_NAMES.contains(&c.set.as_str()) {
                return Err(self.err(format!(
                    "{what}: unknown set '{}' (known: {})",
                    c.set,
                    SET_NAMES.join(", ")
                )));
            }
            if c.threads.is_some_and(|t| t > 4096) {
                return Err(self.err(format!("{what}: threads is more than 4096")));
            }
        }
        if let Some(g) = &self.growth {
            if g.meshes.is_empty() {
                return Err(self.err("growth.meshes is empty"));
            }
            for m in &g.meshes {
                MeshSource::parse(m).map_err(|e| self.err(format!("growth.meshes: {e}")))?;
            }
            if g.sets.is_empty() {
                return Err(self.err("growth.sets is empty"));
            }
            for s in &g.sets {
                if !SET_NAMES.contains(&s.as_str()) {
                    return Err(self.err(format!(
                        "growth.sets: unknown set '{s}' (known: {})",
                        SET_NAMES.join(", ")
                    )));
                }
            }
            if g.passes.is_some_and(|p| !(1..=1000).contains(&p)) {
                return Err(self.err("growth.passes is not in 1..=1000"));
            }
            if g.res.is_some_and(|r| !(1..=16384).contains(&r)) {
                return Err(self.err("growth.res is not in 1..=16384"));
            }
            if g.threads.is_some_and(|t| t > 4096) {
                return Err(self.err("growth.threads is more than 4096"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_parsed_once_at_load() {
        let p = Path::new("perf/typed.toml");
        let text = "[[case]]\nname = \"a\"\nmesh = \"builtin:terrain:8\"\nset = \"primary\"\n\
                    accel = \"bvh2\"\ntriangle = \"fast\"\nmode = \"packet\"\n\
                    [[case]]\nname = \"b\"\nmesh = \"builtin:box\"\nset = \"shadow\"\n";
        let s = Suite::parse(text, p).unwrap();
        let (a, b) = (&s.cases[0], &s.cases[1]);
        assert_eq!(
            (a.accel, a.triangle, a.mode),
            (AccelKind::Bvh2, TriKind::Fast, Mode::Packet)
        );
        assert_eq!(
            (b.accel, b.triangle, b.mode),
            (AccelKind::Bvh4, TriKind::Watertight, Mode::Single)
        );
        for bad in ["accel = \"kd\"", "triangle = \"slow\"", "mode = \"warp\""] {
            let e = Suite::parse(&format!("{text}{bad}\n"), p)
                .unwrap_err()
                .to_string();
            let name = bad.split('"').nth(1).unwrap();
            assert!(e.contains("perf/typed.toml") && e.contains(name), "{e}");
        }
        let e = Suite::parse(
            "[growth]\nmeshes = [\"builtin:box\"]\ntriangle = \"x\"\n",
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("perf/typed.toml") && e.contains("triangle test"),
            "{e}"
        );
    }
}
