//! A/B runs: two builds of strahl on the same cases, pass by pass.
//!
//! For each case of a suite, the old and the new binary each start a worker
//! ([`super::worker`], `strahl perf-worker`), which loads the case once,
//! makes the rays and runs one untimed warm-up pass. The parent checks that
//! both traced the same rays (the digests of the ray sets), then asks for
//! `passes` rounds of one timed pass each, interleaved: old then new in even
//! rounds, new then old in odd ones, so that neither side always runs second.
//! Round `i` gives the ratio `r_i = new Mrays/s / old Mrays/s`; a busy
//! stretch of a shared machine slows both passes of a round, and no code
//! shared by the two builds is the yardstick.
//!
//! The Mrays/s are by [`Clock::Cpu`] unless asked otherwise: the workers'
//! CPU time during the pass, which leaves out the time other processes ran
//! in their place (on the shared 2-core machine, the wall-clock ratio of a
//! binary against itself ranged from 0.4 to 2.4 per round); where a worker
//! reports none, wall time, noted.
//!
//! The verdict ([`judge_ab`]) reads the median and the interquartile band of
//! the ratios: `change = median(r) - 1`, `band = [q1(r) - 1, q3(r) - 1]`
//! (with fewer than 4 rounds, `[min(r) - 1, max(r) - 1]`); *regression* when
//! the whole band lies below `-min_band` (three rounds in four, at least,
//! slower by more than `min_band`), *faster* when it lies above `min_band`,
//! *same* otherwise. A case whose two builds made different rays is
//! *changed* and not judged.
//!
//! (Measured on the shared 2-core machine, with a slowdown planted in
//! `TravRay::new`: the band rule of saved runs, `|change| > 2 IQR / median`,
//! called a single-ray case slowed by 26% (its band -31% .. -19%) "same" under
//! that machine's load; the whole band below zero is the evidence.)

use super::results::Figure;
use super::suite::Suite;
use super::verdict::Status;
use super::worker::{Build, CaseSpec, PROTOCOL, Ready, Reply, Request};
use crate::io::atomic::write_file_atomic;
use crate::measure::Table;
use crate::measure::machine::{threads_or_all, utc_now};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

/// The subcommand that starts a worker.
pub const WORKER_SUBCOMMAND: &str = "perf-worker";
/// The shortest timed pass of an A/B run: a worker traces a small case's set
/// several times per pass to last this long, so that a pass is not lost in
/// the scheduler's noise.
pub const MIN_PASS_SECS: f64 = 0.02;

/// The clock an A/B run judges by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// Mrays per second on a CPU: the worker's threads' CPU time during the
    /// pass, which leaves out the time other processes ran instead of it (a
    /// busy shared machine); where the system reports it, else wall.
    Cpu,
    /// Mrays per second of wall-clock time.
    Wall,
}

impl Clock {
    /// Its name (`cpu`, `wall`).
    pub fn as_str(self) -> &'static str {
        match self {
            Clock::Cpu => "cpu",
            Clock::Wall => "wall",
        }
    }
    /// The clock of a name.
    pub fn parse(s: &str) -> Option<Clock> {
        match s {
            "cpu" => Some(Clock::Cpu),
            "wall" => Some(Clock::Wall),
            _ => None,
        }
    }
}

/// One case of an A/B run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AbCase {
    /// The case's name.
    pub case: String,
    /// The mesh, as the suite names it.
    pub mesh: String,
    /// The standard set.
    pub set: String,
    /// The structure.
    pub accel: String,
    /// The triangle test.
    pub triangle: String,
    /// The query mode.
    pub mode: String,
    /// Worker threads.
    pub threads: usize,
    /// Triangles (0 when skipped).
    pub triangles: usize,
    /// Rays (0 when skipped).
    pub rays: usize,
    /// The clock the case was judged by.
    pub clock: Clock,
    /// The old build's Mrays/s over the rounds (by `clock`).
    pub old: Option<Figure>,
    /// The new build's Mrays/s over the rounds (by `clock`).
    pub new: Option<Figure>,
    /// The old build's wall-clock Mrays/s.
    pub old_wall: Option<Figure>,
    /// The new build's wall-clock Mrays/s.
    pub new_wall: Option<Figure>,
    /// `new / old` Mrays/s (by `clock`) per round.
    pub pass_ratios: Vec<f64>,
    /// The figure of `pass_ratios`.
    pub ratio: Option<Figure>,
    /// `median(pass_ratios) - 1`.
    pub change: Option<f64>,
    /// The band of the change: `(q1 - 1, q3 - 1)` of the ratios (below 4
    /// rounds, `(min - 1, max - 1)`); judged against `±min_band`.
    pub band: Option<(f64, f64)>,
    /// The verdict (same, faster, regression; changed or skipped).
    pub status: Status,
    /// Why a case was not judged, or that the answers differ.
    pub note: String,
}

/// A whole A/B run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AbRun {
    /// The old (baseline) build.
    pub old: Build,
    /// The new build.
    pub new: Build,
    /// The old binary's path.
    pub old_bin: String,
    /// The new binary's path.
    pub new_bin: String,
    /// The suite file.
    pub suite: String,
    /// When it ran (UTC).
    pub date: String,
    /// Rounds per case.
    pub passes: usize,
    /// The clock asked for.
    pub clock: Clock,
    /// The smallest noise band.
    pub min_band: f64,
    /// The cases, in suite order.
    pub cases: Vec<AbCase>,
}

impl AbRun {
    /// The cases that regressed.
    pub fn regressions(&self) -> Vec<&str> {
        self.cases
            .iter()
            .filter(|c| c.status == Status::Regression)
            .map(|c| c.case.as_str())
            .collect()
    }
}

/// The first and third quartile of a non-empty series (linear interpolation).
pub fn quartiles(xs: &[f64]) -> (f64, f64) {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (v.len() - 1) as f64;
        let (i, f) = (x.floor() as usize, x.fract());
        v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * f
    };
    (q(0.25), q(0.75))
}

/// Judge the per-round ratios `new / old` of an A/B run: `(status, change,
/// band)`, the band being `(low, high)` of the change, by the rule of the
/// [module docs](self).
pub fn judge_ab(pass_ratios: &[f64], min_band: f64) -> (Status, f64, (f64, f64)) {
    let f = Figure::of(pass_ratios);
    let change = f.median - 1.0;
    let (lo, hi) = if pass_ratios.len() >= 4 {
        quartiles(pass_ratios)
    } else {
        (f.min, f.max)
    };
    let band = (lo - 1.0, hi - 1.0);
    let status = if band.1 < -min_band {
        Status::Regression
    } else if band.0 > min_band {
        Status::Faster
    } else {
        Status::Same
    };
    (status, change, band)
}

/// One warm worker process.
struct Worker {
    bin: PathBuf,
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: BufReader<ChildStdout>,
    stderr: Option<std::thread::JoinHandle<String>>,
}

impl Worker {
    /// Start `bin perf-worker` and read its hello.
    fn start(bin: &Path) -> Result<(Worker, Build)> {
        let mut child = Command::new(bin)
            .arg(WORKER_SUBCOMMAND)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| Error::io(bin, e))?;
        let stdin = child.stdin.take();
        let stdout = BufReader::new(child.stdout.take().expect("piped"));
        let mut err = child.stderr.take().expect("piped");
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = err.read_to_string(&mut s);
            s
        });
        let mut w = Worker {
            bin: bin.to_path_buf(),
            child,
            stdin,
            stdout,
            stderr: Some(stderr),
        };
        let line = w.line()?;
        let hello: Option<Reply> = serde_json::from_str(line.trim()).ok();
        match hello {
            Some(Reply::Hello(b)) if b.protocol == PROTOCOL => Ok((w, b)),
            Some(Reply::Hello(b)) => Err(Error::invalid(format!(
                "{} speaks A/B protocol version {}, this strahl version {PROTOCOL}: build both from revisions with the same protocol (src/measure/perf/worker.rs)",
                bin.display(),
                b.protocol
            ))),
            _ => {
                let why = w.finish();
                Err(Error::invalid(format!(
                    "{} does not speak the A/B protocol (no `strahl {WORKER_SUBCOMMAND}`: \
                     a strahl built before A/B runs were added, or not strahl); \
                     compare saved runs with --save/--against instead{}",
                    bin.display(),
                    if why.is_empty() {
                        String::new()
                    } else {
                        format!(" (it said: {why})")
                    }
                )))
            }
        }
    }

    /// The next line of the worker's stdout (empty at its end).
    fn line(&mut self) -> Result<String> {
        let mut s = String::new();
        self.stdout
            .read_line(&mut s)
            .map_err(|e| Error::io(&self.bin, e))?;
        Ok(s)
    }

    fn send(&mut self, r: &Request) -> Result<()> {
        let line = serde_json::to_string(r).expect("requests serialise");
        let bin = self.bin.clone();
        let stdin = self
            .stdin
            .as_mut()
            .ok_or_else(|| Error::invalid("worker closed"))?;
        writeln!(stdin, "{line}")
            .and_then(|_| stdin.flush())
            .map_err(|e| Error::io(&bin, e))
    }

    fn recv(&mut self) -> Result<Reply> {
        let line = self.line()?;
        if line.trim().is_empty() {
            let why = self.finish();
            return Err(Error::invalid(format!(
                "the worker {} ended without answering{}",
                self.bin.display(),
                if why.is_empty() {
                    String::new()
                } else {
                    format!(": {why}")
                }
            )));
        }
        match serde_json::from_str(line.trim()) {
            Ok(Reply::Error { message }) => {
                self.finish();
                Err(Error::invalid(format!(
                    "the worker {} failed: {message}",
                    self.bin.display()
                )))
            }
            Ok(r) => Ok(r),
            Err(e) => Err(Error::invalid(format!(
                "the worker {} sent '{}': {e}",
                self.bin.display(),
                line.trim()
            ))),
        }
    }

    /// One timed pass: its wall-clock and (where reported) CPU Mrays/s.
    fn pass(&mut self) -> Result<(f64, Option<f64>)> {
        self.send(&Request::Pass)?;
        match self.recv()? {
            Reply::Pass {
                mrays_per_s,
                secs,
                cpu_secs,
            } => Ok((
                mrays_per_s,
                cpu_secs
                    .filter(|&c| c > 0.0)
                    .map(|c| mrays_per_s * secs / c),
            )),
            other => Err(Error::invalid(format!(
                "the worker {} answered a pass with {other:?}",
                self.bin.display()
            ))),
        }
    }

    /// Close its input, wait for it; what it wrote on stderr (trimmed).
    fn finish(&mut self) -> String {
        if let Some(mut i) = self.stdin.take() {
            let _ = writeln!(i, "{}", serde_json::to_string(&Request::Quit).unwrap());
        }
        let _ = self.child.wait();
        self.stderr
            .take()
            .and_then(|h| h.join().ok())
            .map(|s| s.trim().to_string())
            .unwrap_or_default()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        if self.stdin.is_some() {
            self.finish();
        }
    }
}

/// Run every case of `suite` with the binaries `old` and `new` (their
/// working directory is this process's: relative mesh paths resolve alike),
/// judged by `clock`.
pub fn run_ab(
    suite: &Suite,
    old: &Path,
    new: &Path,
    clock: Clock,
    progress: bool,
) -> Result<AbRun> {
    let st = &suite.settings;
    let mut builds: Option<(Build, Build)> = None;
    let mut cases = Vec::new();
    for c in &suite.cases {
        let spec = CaseSpec {
            mesh: c.mesh.clone(),
            set: c.set.clone(),
            accel: c.accel.name().into(),
            triangle: c.triangle.name().into(),
            mode: c.mode.name().into(),
            threads: threads_or_all(c.threads.unwrap_or(st.threads)),
            res: st.res,
            min_secs: MIN_PASS_SECS,
        };
        let (mut wo, bo) = Worker::start(old)?;
        let (mut wn, bn) = Worker::start(new)?;
        builds.get_or_insert((bo, bn));
        let mut out = AbCase {
            case: c.name.clone(),
            mesh: c.mesh.clone(),
            set: c.set.clone(),
            accel: spec.accel.clone(),
            triangle: spec.triangle.clone(),
            mode: spec.mode.clone(),
            threads: spec.threads,
            triangles: 0,
            rays: 0,
            clock,
            old: None,
            new: None,
            old_wall: None,
            new_wall: None,
            pass_ratios: Vec::new(),
            ratio: None,
            change: None,
            band: None,
            status: Status::Skipped,
            note: String::new(),
        };
        wo.send(&Request::Case(spec.clone()))?;
        wn.send(&Request::Case(spec))?;
        let (ro, rn) = (wo.recv()?, wn.recv()?);
        let (ro, rn): (Ready, Ready) = match (ro, rn) {
            (Reply::Ready(a), Reply::Ready(b)) => (a, b),
            (Reply::Skip { reason }, _) | (_, Reply::Skip { reason }) => {
                if progress {
                    eprintln!("perf: skipping case '{}': {reason}", c.name);
                }
                out.note = reason;
                cases.push(out);
                continue;
            }
            (a, b) => {
                return Err(Error::invalid(format!(
                    "case '{}': the workers answered {a:?} and {b:?} to the case",
                    c.name
                )));
            }
        };
        out.triangles = rn.triangles;
        out.rays = rn.rays;
        if ro.rays_digest != rn.rays_digest || ro.rays != rn.rays {
            out.status = Status::Changed;
            out.note = format!(
                "the two builds made different rays ({} rays, digest {} vs {} rays, digest {}): not judged",
                ro.rays, ro.rays_digest, rn.rays, rn.rays_digest
            );
            cases.push(out);
            continue;
        }
        if ro.answers_digest != rn.answers_digest {
            out.note = "the two builds' answers differ".into();
        }
        let (mut po, mut pn) = (Vec::new(), Vec::new());
        for i in 0..st.passes.max(1) {
            if i % 2 == 0 {
                po.push(wo.pass()?);
                pn.push(wn.pass()?);
            } else {
                pn.push(wn.pass()?);
                po.push(wo.pass()?);
            }
        }
        drop((wo, wn));
        let wall = |p: &[(f64, Option<f64>)]| p.iter().map(|x| x.0).collect::<Vec<f64>>();
        let cpu = |p: &[(f64, Option<f64>)]| p.iter().map(|x| x.1).collect::<Option<Vec<f64>>>();
        let (mo, mn) = match (clock, cpu(&po), cpu(&pn)) {
            (Clock::Cpu, Some(a), Some(b)) => (a, b),
            (Clock::Cpu, _, _) => {
                out.clock = Clock::Wall;
                if !out.note.is_empty() {
                    out.note.push_str("; ");
                }
                out.note
                    .push_str("no CPU time reported: judged on wall time");
                (wall(&po), wall(&pn))
            }
            (Clock::Wall, _, _) => (wall(&po), wall(&pn)),
        };
        out.old_wall = Some(Figure::of(&wall(&po)));
        out.new_wall = Some(Figure::of(&wall(&pn)));
        let ratios: Vec<f64> = mn.iter().zip(&mo).map(|(n, o)| n / o.max(1e-12)).collect();
        let (status, change, band) = judge_ab(&ratios, st.min_band);
        out.old = Some(Figure::of(&mo));
        out.new = Some(Figure::of(&mn));
        out.ratio = Some(Figure::of(&ratios));
        out.change = Some(change);
        out.band = Some(band);
        out.status = status;
        out.pass_ratios = ratios;
        if progress {
            eprintln!(
                "perf: A/B case {}: old {:.2}, new {:.2} Mrays/s, change {:+.1}% (band {:+.1}% .. {:+.1}%): {}",
                c.name,
                out.old.unwrap().median,
                out.new.unwrap().median,
                change * 100.0,
                band.0 * 100.0,
                band.1 * 100.0,
                status.as_str()
            );
        }
        cases.push(out);
    }
    let (old_b, new_b) = match builds {
        Some(b) => b,
        None => (Worker::start(old)?.1, Worker::start(new)?.1),
    };
    Ok(AbRun {
        old: old_b,
        new: new_b,
        old_bin: old.display().to_string(),
        new_bin: new.display().to_string(),
        suite: suite.path.display().to_string(),
        date: utc_now(),
        passes: st.passes.max(1),
        clock,
        min_band: st.min_band,
        cases,
    })
}

fn pct(x: f64) -> String {
    format!("{:+.1}%", x * 100.0)
}

/// The verdict table of an A/B run.
pub fn ab_table(r: &AbRun) -> Table {
    let mut t = Table::new(&[
        "case",
        "set",
        "accel",
        "mode",
        "thr",
        "clock",
        "old Mrays/s",
        "new Mrays/s",
        "change (median new/old)",
        "band (IQR of change)",
        "verdict",
        "note",
    ]);
    let mr = |f: &Option<Figure>| {
        f.map(|f| format!("{:.2}", f.median))
            .unwrap_or_else(|| "-".into())
    };
    for c in &r.cases {
        t.row(vec![
            c.case.clone(),
            c.set.clone(),
            c.accel.clone(),
            c.mode.clone(),
            c.threads.to_string(),
            c.clock.as_str().into(),
            mr(&c.old),
            mr(&c.new),
            c.change.map(pct).unwrap_or_else(|| "-".into()),
            c.band
                .map(|(a, b)| format!("{} .. {}", pct(a), pct(b)))
                .unwrap_or_else(|| "-".into()),
            c.status.as_str().into(),
            c.note.clone(),
        ]);
    }
    t
}

/// The header lines that name the two builds and the method.
pub fn ab_header(r: &AbRun) -> String {
    let mut s = format!(
        "A/B: old {} = {}\n     new {} = {}\n",
        r.old.label(),
        r.old_bin,
        r.new.label(),
        r.new_bin
    );
    s.push_str(&format!(
        "suite {}, on {}, {} interleaved rounds per case (each build in its own warm process), clock {}; \
         verdict: the band (IQR of new/old - 1) wholly below -{:.1}% is a regression, above +{4:.1}% faster\n",
        r.suite,
        r.new.cpu,
        r.passes,
        clock_words(r.clock),
        r.min_band * 100.0
    ));
    if r.old.cpu != r.new.cpu {
        s.push_str(&format!(
            "note: the workers report different CPUs: '{}' vs '{}'\n",
            r.old.cpu, r.new.cpu
        ));
    }
    s
}

fn clock_words(c: Clock) -> &'static str {
    match c {
        Clock::Cpu => {
            "cpu (Mrays per second on a CPU: the workers' CPU time, not the time other processes ran)"
        }
        Clock::Wall => "wall (Mrays per second of wall-clock time)",
    }
}

/// The A/B report as Markdown (`AB.md`).
pub fn ab_markdown(r: &AbRun) -> String {
    let mut s = String::from("# strahl A/B run\n\n");
    s.push_str("Written by `strahl perf --baseline-bin OLD` (or `--baseline-rev REV`); how it is measured and judged: `perf/README.md`.\n\n");
    s.push_str(&format!(
        "- old: {} (`{}`)\n- new: {} (`{}`)\n",
        r.old.label(),
        r.old_bin,
        r.new.label(),
        r.new_bin
    ));
    s.push_str(&format!(
        "- suite: `{}`, run at {} on {}\n- clock: {}\n- {} interleaved rounds per case; change = median of new/old Mrays/s per round - 1; band = the interquartile range of new/old - 1 (the range below 4 rounds); regression when the band lies wholly below -{:.1}%, faster when wholly above\n\n",
        r.suite,
        r.date,
        r.new.cpu,
        clock_words(r.clock),
        r.passes,
        r.min_band * 100.0
    ));
    let bad = r.regressions();
    if bad.is_empty() {
        s.push_str("No regression beyond the noise band.\n\n");
    } else {
        s.push_str(&format!(
            "**{} regression(s) beyond the noise band: {}.**\n\n",
            bad.len(),
            bad.join(", ")
        ));
    }
    s.push_str(&ab_table(r).markdown());
    s
}

/// Write an A/B run as JSON lines: the run (without its cases, `kind: ab`),
/// then one line per case (`kind: abcase`), atomically.
pub fn save_ab(path: &Path, r: &AbRun) -> Result<()> {
    let mut head = serde_json::to_value(r).expect("serialises");
    let obj = head.as_object_mut().expect("an object");
    obj.remove("cases");
    obj.insert("kind".into(), "ab".into());
    let mut text = serde_json::to_string(&head).expect("serialises");
    text.push('\n');
    for c in &r.cases {
        let mut v = serde_json::to_value(c).expect("serialises");
        v.as_object_mut()
            .expect("an object")
            .insert("kind".into(), "abcase".into());
        text.push_str(&serde_json::to_string(&v).expect("serialises"));
        text.push('\n');
    }
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    write_file_atomic(path, |w| w.write_all(text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ab_judge_reads_the_pass_ratios() {
        let (s, c, b) = judge_ab(&[0.70, 0.71, 0.69, 0.70, 0.72], 0.02);
        assert_eq!(s, Status::Regression);
        assert!((c + 0.30).abs() < 1e-12 && b.0 <= c && c <= b.1);
        // One slow round in five does not hide a 25% drop.
        assert_eq!(
            judge_ab(&[0.75, 0.74, 1.2, 0.76, 0.75], 0.02).0,
            Status::Regression
        );
        assert_eq!(judge_ab(&[1.0, 1.01, 0.99], 0.02).0, Status::Same);
        assert_eq!(judge_ab(&[1.3, 1.31, 1.29], 0.02).0, Status::Faster);
        assert_eq!(quartiles(&[1.0, 2.0, 3.0, 4.0, 5.0]), (2.0, 4.0));
    }
}
