//! The tables a run prints and `REPORT.md` with the growth plot.

use super::growth::plot_growth;
use super::results::{Figure, Output, Results};
use super::verdict::{Judged, Status, Verdict};
use crate::io::atomic::write_file_atomic;
use crate::measure::Table;
use crate::{Error, Result};
use std::path::PathBuf;

fn pct(x: f64) -> String {
    format!("{:+.1}%", x * 100.0)
}

/// The cases.
pub fn cases_table(r: &Results) -> Table {
    let mut t = Table::new(&[
        "case",
        "mesh",
        "tris",
        "set",
        "rays",
        "accel",
        "triangle",
        "mode",
        "thr",
        "Mrays/s",
        "min",
        "max",
        "reference",
        "ref Mrays/s",
        "ratio",
        "spread",
    ]);
    for m in &r.cases {
        t.row(vec![
            m.case.clone(),
            m.mesh.clone(),
            m.triangles.to_string(),
            m.set.clone(),
            m.rays.to_string(),
            m.accel.clone(),
            m.triangle.clone(),
            m.mode.clone(),
            m.threads.to_string(),
            format!("{:.2}", m.mrays_per_s.median),
            format!("{:.2}", m.mrays_per_s.min),
            format!("{:.2}", m.mrays_per_s.max),
            format!(
                "{} {} {}",
                m.reference.engine, m.reference.accel, m.reference.mode
            ),
            format!("{:.2}", m.reference.mrays_per_s.median),
            format!("{:.3}", m.ratio.median),
            format!("{:.1}%", m.ratio.spread() * 100.0),
        ]);
    }
    t
}

/// The growth builds: one row per mesh and structure.
pub fn growth_build_table(r: &Results) -> Table {
    let mut t = Table::new(&[
        "family", "mesh", "tris", "engine", "accel", "build ms", "Mtris/s", "B/tri",
    ]);
    let mut seen: Vec<(&str, &str, &str)> = Vec::new();
    for g in &r.growth {
        let k = (g.mesh.as_str(), g.engine.as_str(), g.accel.as_str());
        if seen.contains(&k) {
            continue;
        }
        seen.push(k);
        let ms = g.build_ms.unwrap_or(f64::NAN);
        t.row(vec![
            g.family.clone().unwrap_or_default(),
            g.mesh.clone(),
            g.triangles.to_string(),
            g.engine.clone(),
            g.accel.clone(),
            format!("{ms:.2}"),
            format!("{:.2}", g.triangles as f64 / ms / 1e3),
            format!("{:.1}", g.bytes_per_tri.unwrap_or(f64::NAN)),
        ]);
    }
    t
}

/// The structures of the growth ladder, as `engine accel` labels, in order.
fn growth_labels(r: &Results) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for g in &r.growth {
        let l = format!("{} {}", g.engine, g.accel);
        if !v.contains(&l) {
            v.push(l);
        }
    }
    v
}

/// The growth throughput: one row per mesh and set, a column per structure
/// (best mode's median Mrays/s, the mode in brackets).
pub fn growth_trace_table(r: &Results) -> Table {
    let labels = growth_labels(r);
    let mut header = vec![
        "mesh".to_string(),
        "tris".into(),
        "set".into(),
        "rays".into(),
    ];
    header.extend(labels.iter().map(|l| format!("{l} Mrays/s")));
    let mut t = Table::new(&header);
    let mut seen: Vec<(&str, &str)> = Vec::new();
    for g in &r.growth {
        let k = (g.mesh.as_str(), g.set.as_str());
        if seen.contains(&k) {
            continue;
        }
        seen.push(k);
        let mut row = vec![
            g.mesh.clone(),
            g.triangles.to_string(),
            g.set.clone(),
            g.rays.to_string(),
        ];
        for l in &labels {
            let cell = r
                .growth
                .iter()
                .find(|x| {
                    x.mesh == g.mesh && x.set == g.set && format!("{} {}", x.engine, x.accel) == *l
                })
                .map(|x| format!("{:.2} ({})", x.mrays_per_s.median, x.mode))
                .unwrap_or_else(|| "-".into());
            row.push(cell);
        }
        t.row(row);
    }
    t
}

/// The growth fits.
pub fn fits_table(r: &Results) -> Table {
    let mut sets: Vec<String> = Vec::new();
    for f in &r.fits {
        for s in &f.slopes {
            if !sets.contains(&s.set) {
                sets.push(s.set.clone());
            }
        }
    }
    let mut header = vec![
        "family".to_string(),
        "engine".into(),
        "accel".into(),
        "meshes".into(),
        "tris".into(),
        "build exponent".into(),
    ];
    header.extend(sets.iter().map(|s| format!("{s} dMrays/s/dlnN")));
    let mut t = Table::new(&header);
    let opt =
        |x: Option<f64>, p: usize| x.map(|v| format!("{v:.p$}")).unwrap_or_else(|| "-".into());
    for f in &r.fits {
        let mut row = vec![
            f.family.clone(),
            f.engine.clone(),
            f.accel.clone(),
            f.points.to_string(),
            format!("{}..{}", f.min_triangles, f.max_triangles),
            opt(f.build_exponent, 3),
        ];
        for s in &sets {
            row.push(opt(
                f.slopes
                    .iter()
                    .find(|x| &x.set == s)
                    .and_then(|x| x.mrays_per_s_per_ln_n),
                3,
            ));
        }
        t.row(row);
    }
    t
}

/// The skipped cases and meshes.
pub fn skipped_table(r: &Results) -> Table {
    let mut t = Table::new(&["case", "mesh", "reason"]);
    for s in &r.skipped {
        t.row(vec![s.case.clone(), s.mesh.clone(), s.reason.clone()]);
    }
    t
}

/// The verdicts of a comparison: what was judged (the ratio to Embree, or
/// absolute Mrays/s where strahl's own code was the reference), both
/// figures, the change and its band, and the reference's own change.
pub fn verdict_table(vs: &[Verdict]) -> Table {
    let mut t = Table::new(&[
        "case",
        "judged",
        "baseline",
        "current",
        "change",
        "band",
        "reference change",
        "verdict",
        "note",
    ]);
    let f = |x: &Option<Figure>, p: usize| {
        x.map(|f| format!("{:.p$}", f.median))
            .unwrap_or_else(|| "-".into())
    };
    for v in vs {
        let p = if v.judged == Judged::Ratio { 3 } else { 2 };
        t.row(vec![
            v.case.clone(),
            v.judged.as_str().into(),
            f(&v.baseline, p),
            f(&v.current, p),
            v.change.map(pct).unwrap_or_else(|| "-".into()),
            v.band
                .map(|b| format!("±{:.1}%", b * 100.0))
                .unwrap_or_else(|| "-".into()),
            v.reference_change.map(pct).unwrap_or_else(|| "-".into()),
            v.status.as_str().into(),
            v.note.clone(),
        ]);
    }
    t
}

/// The tables a run prints.
pub fn text_report(r: &Results) -> String {
    let mut s = String::new();
    if !r.cases.is_empty() {
        s.push_str(&format!(
            "\ncases (ratio = Mrays/s over the reference's, per interleaved pass):\n{}",
            cases_table(r).markdown()
        ));
    }
    if !r.growth.is_empty() {
        s.push_str(&format!(
            "\ngrowth: builds\n{}",
            growth_build_table(r).markdown()
        ));
        s.push_str(&format!(
            "\ngrowth: Mrays/s (best mode)\n{}",
            growth_trace_table(r).markdown()
        ));
        s.push_str(&format!(
            "\ngrowth: fits (build ms ~ N^k; Mrays/s = b + s ln N)\n{}",
            fits_table(r).markdown()
        ));
    }
    if !r.skipped.is_empty() {
        s.push_str(&format!("\nskipped:\n{}", skipped_table(r).markdown()));
    }
    s
}

/// A comparison for the report.
pub struct Against<'a> {
    /// The baseline's name.
    pub name: &'a str,
    /// The verdicts.
    pub verdicts: &'a [Verdict],
    /// A note when the baseline comes from another machine or build.
    pub note: Option<&'a str>,
}

/// What [`write_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReportFiles {
    /// `REPORT.md`.
    pub report: PathBuf,
    /// The plot, when there was growth to plot.
    pub plot: Option<PathBuf>,
    /// Whether the plot has text (a font was found).
    pub labelled: bool,
}

/// Write `REPORT.md` (and `growth.png` when there is growth) into `out`.
pub fn write_report(out: &Output, r: &Results, against: Option<&Against>) -> Result<ReportFiles> {
    std::fs::create_dir_all(&out.dir).map_err(|e| Error::io(&out.dir, e))?;
    let (plot, labelled) = if r.growth.is_empty() {
        (None, false)
    } else {
        let p = out.plot();
        let labelled = plot_growth(&p, &r.growth)?;
        (Some(p), labelled)
    };
    let m = &r.machine;
    let mut s = String::new();
    s.push_str("# strahl performance report\n\n");
    s.push_str("Regenerated by `strahl perf` on every run; do not edit by hand. ");
    s.push_str("How the figures are made and judged: `perf/README.md`.\n\n");
    s.push_str(&format!("- suite: `{}`\n", m.suite));
    s.push_str(&format!(
        "- machine: {} ({} cores), SIMD {}\n",
        m.cpu, m.cores, m.isa
    ));
    s.push_str(&format!("- commit: {}, run at {}\n", m.commit, m.date));
    s.push_str(&format!(
        "- settings: {} threads, {} interleaved passes after a warm-up, primary set {}x{}, smallest noise band {:.1}%\n",
        m.threads,
        m.passes,
        m.res,
        m.res,
        m.min_band * 100.0
    ));
    s.push_str(&format!(
        "- reference: {}; strahl modes: {}\n",
        m.reference,
        m.strahl_modes.join(", ")
    ));
    s.push_str(&format!(
        "- rerun: `cargo build --release{}` then `./target/release/strahl perf --suite {}`\n",
        if m.embree { " --features embree" } else { "" },
        m.suite
    ));
    if !r.cases.is_empty() {
        s.push_str("\n## Cases\n\nratio = the case's Mrays/s over the reference's, per interleaved pass (median); ");
        s.push_str("spread = 2 (q3 - q1) / median of the per-pass ratios ((max - min) / median below 4 passes).\n\n");
        s.push_str(&cases_table(r).markdown());
    }
    if let Some(a) = against {
        s.push_str(&format!("\n## Against `{}`\n\n", a.name));
        if let Some(n) = a.note {
            s.push_str(&format!("{n}\n\n"));
        }
        let bad = a
            .verdicts
            .iter()
            .filter(|v| v.status == Status::Regression)
            .count();
        if bad == 0 {
            s.push_str("No regression beyond the noise band.\n\n");
        } else {
            s.push_str(&format!(
                "**{bad} regression(s) beyond the noise band.**\n\n"
            ));
        }
        s.push_str(&verdict_table(a.verdicts).markdown());
    }
    if !r.growth.is_empty() {
        s.push_str("\n## Growth\n\n### Builds\n\n");
        s.push_str(&growth_build_table(r).markdown());
        s.push_str("\n### Mrays/s (best mode of each structure)\n\n");
        s.push_str(&growth_trace_table(r).markdown());
        s.push_str("\n### Fits\n\nbuild exponent k: least squares of ln(build ms) on ln N; ");
        s.push_str("dMrays/s/dlnN: least squares slope of Mrays/s on ln N, per set.\n\n");
        s.push_str(&fits_table(r).markdown());
        if let Some(p) = &plot {
            let name = p
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default();
            s.push_str(&format!("\n![Mrays/s against triangle count]({name})\n"));
            if !labelled {
                s.push_str("\n(No TrueType font was found, so the plot has no text; set STRAHL_FONT to a .ttf file.)\n");
            }
        }
    }
    if !r.skipped.is_empty() {
        s.push_str("\n## Skipped\n\n");
        s.push_str(&skipped_table(r).markdown());
    }
    let path = out.report();
    write_file_atomic(&path, |w| w.write_all(s.as_bytes()))?;
    Ok(ReportFiles {
        report: path,
        plot,
        labelled,
    })
}
