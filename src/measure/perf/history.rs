//! `strahl perf --history DIR`: every saved run in a folder, in commit
//! order, as a plot (Mrays/s against commit, one panel per case, the noise
//! band shaded) and a table of the last commits with each one's verdict
//! against its predecessor (the verdict rule of `--against`, [`compare`]).
//!
//! The runs are the `.jsonl` files of `DIR` (or of `DIR/results/` where `DIR`
//! holds none), as `--save` writes them; files that are not perf results
//! (no machine line, such as A/B runs) are left out. They are ordered by
//! their commit's place in `git rev-list --topo-order HEAD` of the current
//! directory (a `+dirty` suffix ignored), runs of unknown commits after them,
//! and by date among equals.

use super::results::{Figure, Results};
use super::verdict::{Status, compare};
use crate::io::atomic::write_file_atomic;
use crate::measure::Table;
use crate::measure::plot::{self, Panel, Series};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// One saved run of a history.
#[derive(Clone, Debug)]
pub struct Point {
    /// The file it came from.
    pub path: PathBuf,
    /// The run.
    pub results: Results,
}

impl Point {
    /// The run's commit.
    pub fn commit(&self) -> &str {
        &self.results.machine.commit
    }
}

/// The `.jsonl` files of a history folder.
fn files(dir: &Path) -> Result<Vec<PathBuf>> {
    let list = |d: &Path| -> Result<Vec<PathBuf>> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(|e| Error::io(d, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "jsonl") && p.is_file())
            .collect();
        v.sort();
        Ok(v)
    };
    let v = list(dir)?;
    let sub = dir.join("results");
    if v.is_empty() && sub.is_dir() {
        return list(&sub);
    }
    Ok(v)
}

/// The commits of HEAD in topological order, oldest first (empty without git).
fn commit_order() -> Vec<String> {
    std::process::Command::new("git")
        .args(["rev-list", "--topo-order", "--reverse", "HEAD"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

/// Read the saved runs of `dir`, in commit order.
pub fn load_history(dir: &Path) -> Result<Vec<Point>> {
    let mut pts = Vec::new();
    for p in files(dir)? {
        let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        let first = text.lines().next().unwrap_or_default();
        if !first.contains("\"kind\":\"machine\"") {
            continue;
        }
        pts.push(Point {
            results: Results::from_jsonl(&text, &p)?,
            path: p,
        });
    }
    if pts.is_empty() {
        return Err(Error::invalid(format!(
            "{}: no saved runs (.jsonl files written by `strahl perf --save NAME`)",
            dir.display()
        )));
    }
    order(&mut pts, &commit_order());
    Ok(pts)
}

/// Sort runs by their commit's index in `order` (full ids, oldest first;
/// unknown commits last), then by date.
pub fn order(pts: &mut [Point], order: &[String]) {
    let key = |p: &Point| {
        let c = p.commit().trim_end_matches("+dirty");
        let i = if c.is_empty() || c == "unknown" {
            None
        } else {
            order.iter().position(|o| o.starts_with(c))
        };
        (i.unwrap_or(usize::MAX), p.results.machine.date.clone())
    };
    pts.sort_by_key(key);
}

/// The case names of a history, in first-seen order.
fn case_names(pts: &[Point]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for p in pts {
        for c in &p.results.cases {
            if !v.contains(&c.case) {
                v.push(c.case.clone());
            }
        }
    }
    v
}

/// The band drawn around a figure: `median ± iqr · median` where it has
/// quartiles (4 passes or more), else its range.
fn band(f: &Figure) -> (f64, f64) {
    match f.iqr {
        Some(q) => (f.median * (1.0 - q), f.median * (1.0 + q)),
        None => (f.min, f.max),
    }
}

/// Draw the history: one panel per case, Mrays/s (median) against the
/// runs in order, each labelled with its commit, the noise band shaded.
/// Whether the plot has text.
pub fn plot_history(path: &Path, pts: &[Point]) -> Result<bool> {
    let names = case_names(pts);
    let panels: Vec<Panel> = names
        .iter()
        .map(|n| {
            let mut s = Series {
                label: n.clone(),
                line: true,
                color: Some(0),
                ..Default::default()
            };
            for (i, p) in pts.iter().enumerate() {
                if let Some(c) = p.results.cases.iter().find(|c| &c.case == n) {
                    s.points.push((i as f64, c.mrays_per_s.median));
                    s.band.push(band(&c.mrays_per_s));
                    s.point_labels.push(p.commit().to_string());
                }
            }
            Panel {
                title: n.clone(),
                x_desc: "commit (run, oldest first)".into(),
                y_desc: "Mrays/s".into(),
                series: vec![s],
                ..Default::default()
            }
        })
        .collect();
    if panels.is_empty() {
        return Err(Error::invalid("the history has no cases to plot"));
    }
    let cols = if panels.len() > 4 {
        3
    } else {
        2.min(panels.len())
    };
    let rows = panels.len().div_ceil(cols) as u32;
    let png = plot::chart_png(&panels, cols, 560 * cols as u32, 380 * rows.max(1))?;
    write_file_atomic(path, |w| w.write_all(&png))?;
    Ok(plot::labelled())
}

/// The table of the last `last` runs: a row per run (oldest first), a
/// column per case with its Mrays/s and its verdict against the run before.
pub fn history_table(pts: &[Point], last: usize) -> Table {
    let names = case_names(pts);
    let mut header = vec!["commit".to_string(), "date".into()];
    header.extend(names.iter().cloned());
    let mut t = Table::new(&header);
    let from = pts.len().saturating_sub(last.max(1));
    for i in from..pts.len() {
        let p = &pts[i];
        let vs = (i > 0).then(|| compare(&p.results, &pts[i - 1].results));
        let mut row = vec![p.commit().to_string(), p.results.machine.date.clone()];
        for n in &names {
            let Some(c) = p.results.cases.iter().find(|c| &c.case == n) else {
                row.push("-".into());
                continue;
            };
            let v = vs.as_ref().and_then(|vs| vs.iter().find(|v| &v.case == n));
            let verdict = match v {
                None => String::new(),
                Some(v) => match (v.status, v.change) {
                    (Status::Same | Status::Faster | Status::Regression, Some(ch)) => {
                        format!(" {} {:+.1}%", v.status.as_str(), ch * 100.0)
                    }
                    (s, _) => format!(" {}", s.as_str()),
                },
            };
            row.push(format!("{:.2}{verdict}", c.mrays_per_s.median));
        }
        t.row(row);
    }
    t
}

/// What [`write_history`] wrote.
#[derive(Clone, Debug)]
pub struct HistoryFiles {
    /// The plot.
    pub plot: PathBuf,
    /// The Markdown page with the table.
    pub table: PathBuf,
    /// Whether the plot has text.
    pub labelled: bool,
}

/// Read the history of `dir`, write `out/history.png` and `out/HISTORY.md`
/// (the table of the last `last` runs), print the table.
pub fn write_history(dir: &Path, out: &Path, last: usize) -> Result<HistoryFiles> {
    let pts = load_history(dir)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let plot_path = out.join("history.png");
    let labelled = plot_history(&plot_path, &pts)?;
    let table = history_table(&pts, last).markdown();
    let first = &pts[0].results.machine;
    let mut s = String::from("# strahl performance history\n\n");
    s.push_str(&format!(
        "Written by `strahl perf --history {}`: {} saved runs in commit order; ",
        dir.display(),
        pts.len()
    ));
    s.push_str("each cell is the case's Mrays/s (median of its passes) and its verdict against the run before, by the rule of `--against` (perf/README.md).\n\n");
    s.push_str(&format!(
        "- machine: {} ({} cores), reference: {}\n- runs: {}\n\n",
        first.cpu,
        first.cores,
        first.reference,
        pts.iter()
            .map(|p| format!(
                "`{}`",
                p.path
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default()
            ))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    s.push_str(&format!(
        "## The last {} runs\n\n",
        last.min(pts.len()).max(1)
    ));
    s.push_str(&table);
    s.push_str("\n![Mrays/s against commit](history.png)\n");
    if !labelled {
        s.push_str("\n(No TrueType font was found, so the plot has no text; set STRAHL_FONT to a .ttf file.)\n");
    }
    let table_path = out.join("HISTORY.md");
    write_file_atomic(&table_path, |w| w.write_all(s.as_bytes()))?;
    println!(
        "history of {} ({} runs):\n{table}",
        dir.display(),
        pts.len()
    );
    Ok(HistoryFiles {
        plot: plot_path,
        table: table_path,
        labelled,
    })
}
