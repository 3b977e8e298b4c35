//! The results of a run as JSON lines (`results/NAME.jsonl`): one line per
//! record, tagged by `kind` (machine, case, skipped, growth, fit); and the
//! files of an output folder.

use crate::io::atomic::write_file_atomic;
use crate::measure::Stats;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Median, minimum and maximum of a figure.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// The median of the series.
    pub median: f64,
    /// Its smallest value.
    pub min: f64,
    /// Its largest value.
    pub max: f64,
    /// The interquartile range `(q3 - q1) / median` of the series, where it
    /// had at least 4 values: the noise band's robust measure (one slow pass
    /// on a shared machine does not widen it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iqr: Option<f64>,
}

impl Figure {
    /// The figure of a non-empty series.
    pub fn of(xs: &[f64]) -> Figure {
        let s = Stats::of(xs);
        let iqr = (xs.len() >= 4 && s.median > 0.0).then(|| {
            (crate::measure::quantile(xs, 0.75) - crate::measure::quantile(xs, 0.25)) / s.median
        });
        Figure {
            median: s.median,
            min: s.min,
            max: s.max,
            iqr,
        }
    }

    /// The relative spread: twice the interquartile range over the median
    /// where there were at least 4 passes, else `(max - min) / median`
    /// (infinite for a median of 0).
    pub fn spread(&self) -> f64 {
        if self.median.is_nan() || self.median <= 0.0 {
            return f64::INFINITY;
        }
        match self.iqr {
            Some(iqr) => 2.0 * iqr,
            None => (self.max - self.min) / self.median,
        }
    }
}

/// What a case was timed against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// `embree` or `strahl`.
    pub engine: String,
    /// Its structure.
    pub accel: String,
    /// Its query mode (for Embree, the best one on the set).
    pub mode: String,
    /// Its Mrays/s over the passes.
    pub mrays_per_s: Figure,
}

/// One timed trace: a case, or one structure on one mesh and set of the
/// growth ladder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measure {
    /// The case's name (growth: the mesh's).
    pub case: String,
    /// The mesh's name, as the suite gives it.
    pub mesh: String,
    /// Growth only: the ladder the mesh belongs to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
    /// Triangles in the mesh.
    pub triangles: usize,
    /// The standard set traced.
    pub set: String,
    /// `strahl` or `embree`.
    pub engine: String,
    /// The structure.
    pub accel: String,
    /// The triangle test.
    pub triangle: String,
    /// The query mode (growth: the structure's best on the set).
    pub mode: String,
    /// Worker threads.
    pub threads: usize,
    /// Rays in the set.
    pub rays: usize,
    /// Timed passes.
    pub passes: usize,
    /// Mrays/s over the passes (reported, never judged).
    pub mrays_per_s: Figure,
    /// What it was timed against.
    pub reference: Reference,
    /// This trace's Mrays/s over the reference's, per interleaved pass.
    pub ratio: Figure,
    /// The per-pass ratios behind `ratio`.
    pub pass_ratios: Vec<f64>,
    /// Growth only: the structure's median build time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build_ms: Option<f64>,
    /// Growth only: the structure's bytes per triangle (mesh buffers excluded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bytes_per_tri: Option<f64>,
}

/// The machine and the run (the first line of a results file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    /// The CPU model.
    pub cpu: String,
    /// The SIMD instruction sets the build was compiled for.
    pub isa: String,
    /// Cores (available parallelism).
    pub cores: usize,
    /// `git rev-parse --short HEAD`, "unknown" without git.
    pub commit: String,
    /// UTC, ISO 8601.
    pub date: String,
    /// The suite file.
    pub suite: String,
    /// Whether Embree was built in (and so the reference).
    pub embree: bool,
    /// How cases are referenced (e.g. "embree best mode").
    pub reference: String,
    /// strahl's query modes.
    pub strahl_modes: Vec<String>,
    /// The settings' worker threads.
    pub threads: usize,
    /// The settings' passes.
    pub passes: usize,
    /// The settings' primary set resolution.
    pub res: usize,
    /// The settings' smallest noise band.
    pub min_band: f64,
}

/// A case or growth mesh that did not run, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skipped {
    /// The case's name (`growth` for a mesh of the ladder).
    pub case: String,
    /// The mesh's name.
    pub mesh: String,
    /// Why it did not run.
    pub reason: String,
}

/// The growth fits of one structure on one family of meshes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// The family of meshes.
    pub family: String,
    /// `strahl` or `embree`.
    pub engine: String,
    /// The structure.
    pub accel: String,
    /// Meshes in the fit.
    pub points: usize,
    /// The smallest mesh's triangles.
    pub min_triangles: usize,
    /// The largest mesh's triangles.
    pub max_triangles: usize,
    /// `k` of `build_ms ~ N^k` (least squares on logs); none under two sizes.
    pub build_exponent: Option<f64>,
    /// Per set: the slope of Mrays/s against ln N.
    pub slopes: Vec<SetSlope>,
}

/// The slope of Mrays/s against ln N on one set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetSlope {
    /// The standard set.
    pub set: String,
    /// Mrays/s gained per factor e of triangles (none under two sizes).
    pub mrays_per_s_per_ln_n: Option<f64>,
}

/// One line of a results file, tagged by `kind`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Record {
    /// The machine and the run (the first line).
    Machine(Machine),
    /// A case.
    Case(Measure),
    /// One structure on one mesh and set of the growth ladder.
    Growth(Measure),
    /// A growth fit.
    Fit(Fit),
    /// A case or mesh that did not run.
    Skipped(Skipped),
}

/// A whole run.
#[derive(Clone, Debug, PartialEq)]
pub struct Results {
    /// The machine and the run.
    pub machine: Machine,
    /// The cases, in suite order.
    pub cases: Vec<Measure>,
    /// The growth ladder's lines.
    pub growth: Vec<Measure>,
    /// The growth fits.
    pub fits: Vec<Fit>,
    /// What did not run.
    pub skipped: Vec<Skipped>,
}

impl Results {
    /// The records in file order: machine, cases, skipped, growth, fits.
    pub fn records(&self) -> Vec<Record> {
        let mut v = vec![Record::Machine(self.machine.clone())];
        v.extend(self.cases.iter().cloned().map(Record::Case));
        v.extend(self.skipped.iter().cloned().map(Record::Skipped));
        v.extend(self.growth.iter().cloned().map(Record::Growth));
        v.extend(self.fits.iter().cloned().map(Record::Fit));
        v
    }

    /// As JSON lines.
    pub fn to_jsonl(&self) -> String {
        let mut s = String::new();
        for r in self.records() {
            s.push_str(&serde_json::to_string(&r).expect("results serialise"));
            s.push('\n');
        }
        s
    }

    /// Parse JSON lines; `path` names the file in errors.
    pub fn from_jsonl(text: &str, path: &Path) -> Result<Results> {
        let mut machine = None;
        let (mut cases, mut growth, mut fits, mut skipped) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let r: Record =
                serde_json::from_str(line).map_err(|e| Error::parse(path, i + 1, e.to_string()))?;
            match r {
                Record::Machine(m) => {
                    if machine.replace(m).is_some() {
                        return Err(Error::parse(path, i + 1, "a second machine line"));
                    }
                }
                Record::Case(m) => cases.push(m),
                Record::Growth(m) => growth.push(m),
                Record::Fit(f) => fits.push(f),
                Record::Skipped(s) => skipped.push(s),
            }
        }
        let machine = machine.ok_or_else(|| {
            Error::format(
                path,
                "no machine line (is this a strahl perf results file?)",
            )
        })?;
        Ok(Results {
            machine,
            cases,
            growth,
            fits,
            skipped,
        })
    }
}

/// Write results atomically (a temporary file, then a rename).
pub fn save_results(path: &Path, results: &Results) -> Result<()> {
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let text = results.to_jsonl();
    write_file_atomic(path, |w| w.write_all(text.as_bytes()))
}

/// Read a results file.
pub fn load_results(path: &Path) -> Result<Results> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Results::from_jsonl(&text, path)
}

/// Check a results name (letters, digits, '-', '_', '.'; not starting
/// with '.').
pub(super) fn check_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(format!(
            "'{name}' is not a results name (letters, digits, '-', '_', '.'; not starting with '.')"
        )))
    }
}

/// The files of one output folder.
#[derive(Clone, Debug)]
pub struct Output {
    /// The folder.
    pub dir: PathBuf,
}

impl Output {
    /// The files of the folder `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Output { dir: dir.into() }
    }
    /// `results/`.
    pub fn results_dir(&self) -> PathBuf {
        self.dir.join("results")
    }
    /// `results/NAME.jsonl`.
    pub fn result(&self, name: &str) -> PathBuf {
        self.results_dir().join(format!("{name}.jsonl"))
    }
    /// `REPORT.md`.
    pub fn report(&self) -> PathBuf {
        self.dir.join("REPORT.md")
    }
    /// `growth.png`.
    pub fn plot(&self) -> PathBuf {
        self.dir.join("growth.png")
    }
    /// A saved run by name, or a path to a `.jsonl` file.
    pub fn resolve(&self, name_or_path: &str) -> Result<PathBuf> {
        if name_or_path.ends_with(".jsonl")
            || name_or_path.contains('/')
            || name_or_path.contains('\\')
        {
            return Ok(name_or_path.into());
        }
        check_name(name_or_path)?;
        Ok(self.result(name_or_path))
    }
}
