//! Verdicts: a run against a baseline, case by case, by the noise band
//! rule of the [module docs](super).
//!
//! What is judged depends on the reference ([`judged_on`]): where both runs
//! were timed against Embree (not code under test), the ratio to it; where
//! either was timed against strahl's own bvh2 kernel, that reference is part
//! of the code a change may touch, so the case's **absolute** Mrays/s are
//! judged, with the spread of both runs, and only on the same machine
//! (another CPU or core count: *not comparable*). Either way the
//! reference's own change is kept beside the verdict, so a moved yardstick
//! shows.

use super::results::{Figure, Measure, Results};
use serde::{Deserialize, Serialize};

/// What a comparison judges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Judged {
    /// The per-pass ratio to an Embree reference timed in the same run.
    Ratio,
    /// The case's absolute Mrays/s (strahl's own code was the reference).
    Absolute,
}

impl Judged {
    /// Its words in tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Judged::Ratio => "ratio to embree",
            Judged::Absolute => "Mrays/s",
        }
    }
}

/// What a case of `current` is judged on against `baseline`: the ratio only
/// where both were timed against Embree.
pub fn judged_on(baseline: &Measure, current: &Measure) -> Judged {
    if baseline.reference.engine == "embree" && current.reference.engine == "embree" {
        Judged::Ratio
    } else {
        Judged::Absolute
    }
}

/// The verdict on one case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Within the noise band.
    Same,
    /// The ratio rose beyond the noise band.
    Faster,
    /// The ratio dropped beyond the noise band.
    Regression,
    /// Only in the current run.
    New,
    /// Only in the baseline (and not skipped in the current run).
    Missing,
    /// In the baseline, skipped in the current run.
    Skipped,
    /// Measured differently (mesh, set, structure, mode, threads, rays or
    /// reference differ): not judged.
    Changed,
    /// Absolute Mrays/s of two machines (another CPU or core count): not judged.
    #[serde(rename = "not comparable")]
    NotComparable,
}

impl Status {
    /// The verdict's word in tables (`REGRESSION` in capitals).
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Same => "same",
            Status::Faster => "faster",
            Status::Regression => "REGRESSION",
            Status::New => "new",
            Status::Missing => "missing",
            Status::Skipped => "skipped",
            Status::Changed => "changed",
            Status::NotComparable => "not comparable",
        }
    }
}

/// The verdict on one case of a comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Verdict {
    /// The case's name.
    pub case: String,
    /// The verdict.
    pub status: Status,
    /// What was judged: the ratio to Embree, or absolute Mrays/s.
    pub judged: Judged,
    /// The baseline's figure (ratio or Mrays/s, as `judged` says).
    pub baseline: Option<Figure>,
    /// The current figure (ratio or Mrays/s, as `judged` says).
    pub current: Option<Figure>,
    /// The reference's own change of Mrays/s, `current / baseline - 1`.
    pub reference_change: Option<f64>,
    /// `current.median / baseline.median - 1`.
    pub change: Option<f64>,
    /// The noise band the change was judged against.
    pub band: Option<f64>,
    /// What differs, or why it is missing.
    pub note: String,
}

/// The noise band of a comparison: the larger relative spread of the two
/// ratio figures, and at least `min_band`.
pub fn noise_band(baseline: &Figure, current: &Figure, min_band: f64) -> f64 {
    baseline.spread().max(current.spread()).max(min_band)
}

/// Judge a current ratio against a baseline ratio: `(status, change, band)`
/// with `status` one of same, faster, regression.
pub fn judge(baseline: &Figure, current: &Figure, min_band: f64) -> (Status, f64, f64) {
    let band = noise_band(baseline, current, min_band);
    let change = if baseline.median > 0.0 {
        current.median / baseline.median - 1.0
    } else {
        f64::NAN
    };
    let status = if change < -band {
        Status::Regression
    } else if change > band {
        Status::Faster
    } else {
        Status::Same
    };
    (status, change, band)
}

/// Whether two runs ran on the same kind of machine (CPU model and cores).
pub fn same_machine(a: &Results, b: &Results) -> bool {
    a.machine.cpu == b.machine.cpu && a.machine.cores == b.machine.cores
}

/// Compare the cases of `current` with those of `baseline`, by case name,
/// with the current run's smallest band.
pub fn compare(current: &Results, baseline: &Results) -> Vec<Verdict> {
    let min_band = current.machine.min_band;
    let same = same_machine(current, baseline);
    let mut v = Vec::new();
    let judged0 = if current.machine.embree && baseline.machine.embree {
        Judged::Ratio
    } else {
        Judged::Absolute
    };
    let fig = |m: &Measure, j: Judged| match j {
        Judged::Ratio => m.ratio,
        Judged::Absolute => m.mrays_per_s,
    };
    for c in &current.cases {
        let Some(b) = baseline.cases.iter().find(|b| b.case == c.case) else {
            v.push(Verdict {
                case: c.case.clone(),
                status: Status::New,
                judged: judged0,
                baseline: None,
                current: Some(fig(c, judged0)),
                reference_change: None,
                change: None,
                band: None,
                note: "not in the baseline".into(),
            });
            continue;
        };
        let judged = judged_on(b, c);
        let reference_change = (b.reference.mrays_per_s.median > 0.0)
            .then(|| c.reference.mrays_per_s.median / b.reference.mrays_per_s.median - 1.0);
        let diffs: Vec<String> = [
            ("mesh", &b.mesh, &c.mesh),
            ("set", &b.set, &c.set),
            ("accel", &b.accel, &c.accel),
            ("triangle", &b.triangle, &c.triangle),
            ("mode", &b.mode, &c.mode),
            ("reference", &b.reference.engine, &c.reference.engine),
        ]
        .iter()
        .filter(|(_, x, y)| x != y)
        .map(|(k, x, y)| format!("{k} {x} -> {y}"))
        .chain(
            [
                ("threads", b.threads, c.threads),
                ("triangles", b.triangles, c.triangles),
                ("rays", b.rays, c.rays),
            ]
            .iter()
            .filter(|(_, x, y)| x != y)
            .map(|(k, x, y)| format!("{k} {x} -> {y}")),
        )
        .collect();
        let mut verdict = Verdict {
            case: c.case.clone(),
            status: Status::Changed,
            judged,
            baseline: Some(fig(b, judged)),
            current: Some(fig(c, judged)),
            reference_change,
            change: None,
            band: None,
            note: String::new(),
        };
        if !diffs.is_empty() {
            verdict.note = diffs.join(", ");
        } else if judged == Judged::Absolute && !same {
            verdict.status = Status::NotComparable;
            verdict.note = format!(
                "absolute Mrays/s of two machines ('{}', {} cores vs '{}', {} cores)",
                baseline.machine.cpu,
                baseline.machine.cores,
                current.machine.cpu,
                current.machine.cores
            );
        } else {
            let (status, change, band) = judge(&fig(b, judged), &fig(c, judged), min_band);
            verdict.status = status;
            verdict.change = Some(change);
            verdict.band = Some(band);
        }
        v.push(verdict);
    }
    for b in &baseline.cases {
        if current.cases.iter().any(|c| c.case == b.case) {
            continue;
        }
        let skipped = current.skipped.iter().find(|s| s.case == b.case);
        v.push(Verdict {
            case: b.case.clone(),
            status: if skipped.is_some() {
                Status::Skipped
            } else {
                Status::Missing
            },
            judged: judged0,
            baseline: Some(fig(b, judged0)),
            current: None,
            reference_change: None,
            change: None,
            band: None,
            note: skipped
                .map(|s| s.reason.clone())
                .unwrap_or_else(|| "not in this run".into()),
        });
    }
    v
}

/// The header note of a comparison whose reference is strahl's own code.
pub fn reference_note(baseline: &Results, current: &Results) -> Option<String> {
    if baseline.machine.embree && current.machine.embree {
        return None;
    }
    let mut s = String::from(
        "note: the reference is strahl's own code (bvh2 single-ray kernel), part of the code under test: \
         cases are judged on absolute Mrays/s with the spread of both runs (same machine only), \
         and the reference's own change is shown beside each case. For verdicts no shared code can move, \
         run an A/B comparison: --baseline-bin OLD or --baseline-rev REV.",
    );
    if !same_machine(baseline, current) {
        s.push_str(" The two runs come from different machines: not comparable.");
    }
    Some(s)
}

/// A note when two runs come from different machines or builds.
pub fn machine_note(baseline: &Results, current: &Results) -> Option<String> {
    let (b, c) = (&baseline.machine, &current.machine);
    let mut d = Vec::new();
    if b.cpu != c.cpu {
        d.push(format!("CPU '{}' vs '{}'", b.cpu, c.cpu));
    }
    if b.isa != c.isa {
        d.push(format!("ISA {} vs {}", b.isa, c.isa));
    }
    if b.cores != c.cores {
        d.push(format!("{} vs {} cores", b.cores, c.cores));
    }
    if b.embree != c.embree {
        d.push("one run has Embree as the reference, the other not".into());
    }
    (!d.is_empty()).then(|| {
        format!(
            "note: the baseline was measured elsewhere: {}",
            d.join("; ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig(median: f64, min: f64, max: f64) -> Figure {
        Figure {
            median,
            min,
            max,
            iqr: None,
        }
    }

    #[test]
    fn judge_uses_the_wider_spread() {
        let b = fig(1.0, 0.95, 1.05);
        assert_eq!(judge(&b, &fig(0.7, 0.69, 0.71), 0.02).0, Status::Regression);
        assert_eq!(judge(&b, &fig(0.93, 0.92, 0.94), 0.02).0, Status::Same);
        assert_eq!(judge(&b, &fig(1.3, 1.29, 1.31), 0.02).0, Status::Faster);
        let (_, _, band) = judge(&fig(1.0, 1.0, 1.0), &fig(1.0, 1.0, 1.0), 0.02);
        assert_eq!(band, 0.02);
    }
}
