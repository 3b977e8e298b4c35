//! Verdicts: a run against a baseline, case by case, by the noise band
//! rule of the [module docs](super).

use super::results::{Figure, Results};
use serde::Serialize;

/// The verdict on one case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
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
    /// The baseline's ratio.
    pub baseline: Option<Figure>,
    /// The current ratio.
    pub current: Option<Figure>,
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

/// Compare the cases of `current` with those of `baseline`, by case name,
/// with the current run's smallest band.
pub fn compare(current: &Results, baseline: &Results) -> Vec<Verdict> {
    let min_band = current.machine.min_band;
    let mut v = Vec::new();
    for c in &current.cases {
        let Some(b) = baseline.cases.iter().find(|b| b.case == c.case) else {
            v.push(Verdict {
                case: c.case.clone(),
                status: Status::New,
                baseline: None,
                current: Some(c.ratio),
                change: None,
                band: None,
                note: "not in the baseline".into(),
            });
            continue;
        };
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
        if !diffs.is_empty() {
            v.push(Verdict {
                case: c.case.clone(),
                status: Status::Changed,
                baseline: Some(b.ratio),
                current: Some(c.ratio),
                change: None,
                band: None,
                note: diffs.join(", "),
            });
            continue;
        }
        let (status, change, band) = judge(&b.ratio, &c.ratio, min_band);
        v.push(Verdict {
            case: c.case.clone(),
            status,
            baseline: Some(b.ratio),
            current: Some(c.ratio),
            change: Some(change),
            band: Some(band),
            note: String::new(),
        });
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
            baseline: Some(b.ratio),
            current: None,
            change: None,
            band: None,
            note: skipped
                .map(|s| s.reason.clone())
                .unwrap_or_else(|| "not in this run".into()),
        });
    }
    v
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
