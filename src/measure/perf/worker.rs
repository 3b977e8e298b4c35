//! The worker side of the A/B protocol (`strahl perf-worker`, hidden): a
//! process that loads one case once and then runs one timed pass per request,
//! so that a parent ([`super::ab`]) can interleave the passes of two builds,
//! each in its own warm process.
//!
//! The protocol is JSON lines on the worker's stdin and stdout, one message
//! a line, tagged by `kind`:
//!
//! ```text
//! worker: {"kind":"hello","protocol":1,"commit":..,"features":..,"isa":..,"cpu":..}
//! parent: {"kind":"case","mesh":..,"set":..,"accel":..,"triangle":..,"mode":..,"threads":..,"res":..,"min_secs":..}
//! worker: {"kind":"ready","triangles":..,"rays":..,"rays_digest":..,"answers_digest":..,"repeats":..}
//!         (after building the structure, making the sets and one untimed warm-up pass,
//!          whose time sets how often a timed pass traces the set to last `min_secs`;
//!          or {"kind":"skip","reason":..} for a mesh file that is not there)
//! parent: {"kind":"pass"}        worker: {"kind":"pass","secs":..,"mrays_per_s":..,"cpu_secs":..}
//!         (cpu_secs: the worker's threads' time on a CPU during the pass, where the
//!          system reports it; optional)
//! parent: {"kind":"quit"} or end of input: the worker exits with status 0
//! ```
//!
//! Any failure is answered `{"kind":"error","message":..}` and ends the
//! worker (exit status 2). The `hello` comes first, before anything else is
//! read, so a parent sees the protocol version of any build that has the
//! worker; a binary built before the worker existed does not know the
//! subcommand (clap's "unrecognized subcommand", exit status 2, nothing on
//! stdout), which the parent reports as such.

use crate::accel::BuildOptions;
use crate::accel::registry::{AccelKind, Engine, Mode, TriKind};
use crate::io::rays::{Answer, RaySet};
use crate::measure::bench::{self, Contender};
use crate::measure::machine::{commit, cpu_model, features, isa, process_cpu_secs};
use crate::measure::mesh::{Loaded, load_if_present};
use crate::measure::time;
use crate::names::Named;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};

/// The A/B protocol's version: a parent refuses a worker of another version.
/// 1: the first (hello, case, ready/skip, pass, quit, error).
pub const PROTOCOL: u32 = 1;

/// A build, as its worker introduces itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Build {
    /// The A/B protocol version it speaks.
    pub protocol: u32,
    /// The commit it was built from (`+dirty`: with uncommitted changes).
    pub commit: String,
    /// Its features ([`features`]: `embree` or `no-embree`).
    pub features: String,
    /// The SIMD instruction sets it was compiled for.
    pub isa: String,
    /// The CPU it runs on.
    pub cpu: String,
}

impl Build {
    /// This build.
    pub fn here() -> Build {
        Build {
            protocol: PROTOCOL,
            commit: commit(),
            features: features(),
            isa: isa(),
            cpu: cpu_model(),
        }
    }

    /// `commit (features, isa)`.
    pub fn label(&self) -> String {
        format!("{} ({}, {})", self.commit, self.features, self.isa)
    }
}

/// One case as the parent hands it to a worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseSpec {
    /// The mesh (`builtin:NAME...` or an OBJ path relative to the worker's directory).
    pub mesh: String,
    /// The standard set.
    pub set: String,
    /// The structure's name.
    pub accel: String,
    /// The triangle test's name.
    pub triangle: String,
    /// The query mode's name.
    pub mode: String,
    /// Worker threads.
    pub threads: usize,
    /// The primary set's resolution.
    pub res: usize,
    /// The shortest timed pass, in seconds: a pass traces the set as many
    /// times as the warm-up pass says it takes to last that long (at least once).
    #[serde(default)]
    pub min_secs: f64,
}

/// What the worker has ready after loading a case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ready {
    /// Triangles in the mesh.
    pub triangles: usize,
    /// Rays in the set.
    pub rays: usize,
    /// FNV-1a digest of the rays (the two builds must trace the same rays).
    pub rays_digest: String,
    /// FNV-1a digest of the warm-up pass's answers.
    pub answers_digest: String,
    /// How many times each timed pass traces the set.
    pub repeats: usize,
}

/// A parent's message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Request {
    /// Load this case (once, the first message after the hello).
    Case(CaseSpec),
    /// Run one timed pass.
    Pass,
    /// Exit.
    Quit,
}

/// A worker's message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Reply {
    /// The first line: the build and its protocol.
    Hello(Build),
    /// The case is loaded and warm.
    Ready(Ready),
    /// The case's mesh is not there.
    Skip {
        /// Why.
        reason: String,
    },
    /// One timed pass.
    Pass {
        /// Its seconds (wall clock).
        secs: f64,
        /// Its Mrays/s (wall clock).
        mrays_per_s: f64,
        /// Seconds on a CPU of all the worker's threads during the pass
        /// ([`process_cpu_secs`]), where the system says.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cpu_secs: Option<f64>,
    },
    /// The worker failed and exits.
    Error {
        /// What went wrong.
        message: String,
    },
}

/// 64-bit FNV-1a over a stream of words.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn word(&mut self, w: u32) {
        for b in w.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// The digest of a ray set (kind, then every ray's origin, direction and interval).
pub fn rays_digest(set: &RaySet) -> String {
    let mut h = Fnv::new();
    h.word(set.kind as u32);
    for r in &set.rays {
        for x in [
            r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax,
        ] {
            h.word(x.to_bits());
        }
    }
    h.hex()
}

/// The digest of an answer buffer.
pub fn answers_digest(a: &Answer) -> String {
    let mut h = Fnv::new();
    match a {
        Answer::Hits(hits) => {
            for x in hits {
                h.word(x.t.to_bits());
                h.word(x.prim);
                h.word(x.u.to_bits());
                h.word(x.v.to_bits());
            }
        }
        Answer::Occl(o) => o.iter().for_each(|&b| h.word(u32::from(b))),
    }
    h.hex()
}

fn send(out: &mut impl Write, r: &Reply) -> Result<()> {
    let line = serde_json::to_string(r).expect("replies serialise");
    let fail = |e: std::io::Error| Error::invalid(format!("perf-worker: cannot write: {e}"));
    writeln!(out, "{line}").map_err(fail)?;
    out.flush().map_err(fail)
}

/// Read one request (blank lines are skipped); `None` at the end of input.
fn receive(input: &mut impl BufRead) -> Result<Option<Request>> {
    let mut line = String::new();
    while line.trim().is_empty() {
        line.clear();
        let n = input
            .read_line(&mut line)
            .map_err(|e| Error::invalid(format!("perf-worker: cannot read: {e}")))?;
        if n == 0 {
            return Ok(None);
        }
    }
    serde_json::from_str(line.trim())
        .map(Some)
        .map_err(|e| Error::invalid(format!("perf-worker: bad request '{}': {e}", line.trim())))
}

fn named<T: Named>(what: &str, s: &str) -> Result<T> {
    T::parse(s).ok_or_else(|| Error::invalid(format!("perf-worker: unknown {what} '{s}'")))
}

/// Serve the protocol on `input` and `output` (the worker's stdin and
/// stdout): a hello, one case, then passes until `quit` or the end of input.
/// A failure is also answered as an `error` line.
pub fn serve(input: &mut impl BufRead, output: &mut impl Write) -> Result<()> {
    send(output, &Reply::Hello(Build::here()))?;
    let r = serve_case(input, output);
    if let Err(e) = &r {
        // Best effort: the parent reads the reason from this line.
        let _ = send(
            output,
            &Reply::Error {
                message: e.to_string(),
            },
        );
    }
    r
}

fn serve_case(input: &mut impl BufRead, output: &mut impl Write) -> Result<()> {
    let spec = match receive(input)? {
        Some(Request::Case(c)) => c,
        None | Some(Request::Quit) => return Ok(()),
        Some(other) => {
            return Err(Error::invalid(format!(
                "perf-worker: expected a case first, got {other:?}"
            )));
        }
    };
    let accel: AccelKind = named("accel", &spec.accel)?;
    let tri: TriKind = named("triangle test", &spec.triangle)?;
    let mode: Mode = named("mode", &spec.mode)?;
    let mesh = match load_if_present(&spec.mesh)? {
        Loaded::Mesh(m) => m,
        Loaded::Missing(reason) => return send(output, &Reply::Skip { reason }),
    };
    // One pool for the whole life of the worker: the structures are built
    // and every pass runs on it (the protocol's streams stay on this thread).
    let threads = spec.threads.max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::invalid(format!("cannot start {threads} threads: {e}")))?;
    let opts = BuildOptions::default();
    // The sets are made with bvh4 + watertight, as `strahl perf` and
    // `strahl rays` make them.
    let maker =
        pool.install(|| Engine::build(&mesh.mesh, AccelKind::Bvh4, TriKind::Watertight, &opts))?;
    let sets = pool.install(|| bench::make_sets(&maker, &mesh.view, spec.res));
    let set = sets
        .get(&spec.set)
        .ok_or_else(|| Error::invalid(format!("perf-worker: unknown set '{}'", spec.set)))?;
    let engine = if (accel, tri) == (AccelKind::Bvh4, TriKind::Watertight) {
        None
    } else {
        Some(pool.install(|| Engine::build(&mesh.mesh, accel, tri, &opts))?)
    };
    let e = engine.as_ref().unwrap_or(&maker);
    let c = Contender::strahl(e, mode.name())?;
    let mut prepared = c.prepare(&spec.set, set);
    let warm = pool.install(|| time(|| prepared.trace()).1);
    let ans = prepared.answer();
    let repeats = if spec.min_secs > 0.0 {
        ((spec.min_secs / warm.max(1e-9)).ceil() as usize).clamp(1, 100_000)
    } else {
        1
    };
    send(
        output,
        &Reply::Ready(Ready {
            triangles: mesh.mesh.len(),
            rays: set.len(),
            rays_digest: rays_digest(set),
            answers_digest: answers_digest(&ans),
            repeats,
        }),
    )?;
    loop {
        match receive(input)? {
            Some(Request::Pass) => {
                let cpu0 = process_cpu_secs();
                let secs = pool.install(|| {
                    time(|| {
                        for _ in 0..repeats {
                            prepared.trace();
                        }
                    })
                    .1
                });
                let cpu_secs = process_cpu_secs()
                    .zip(cpu0)
                    .map(|(b, a)| b - a)
                    .filter(|&d| d > 0.0);
                send(
                    output,
                    &Reply::Pass {
                        secs,
                        mrays_per_s: (set.len() * repeats) as f64 / secs.max(1e-12) / 1e6,
                        cpu_secs,
                    },
                )?;
            }
            None | Some(Request::Quit) => return Ok(()),
            Some(other) => {
                return Err(Error::invalid(format!(
                    "perf-worker: unexpected request {other:?}"
                )));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn replies(input: &str) -> (Result<()>, Vec<Reply>) {
        let mut out = Vec::new();
        let r = serve(&mut input.as_bytes(), &mut out);
        let v = String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        (r, v)
    }

    #[test]
    fn serves_hello_case_and_passes() {
        let case = r#"{"kind":"case","mesh":"builtin:icosphere:1","set":"shadow","accel":"bvh2","triangle":"fast","mode":"packet","threads":1,"res":8}"#;
        let (r, v) = replies(&format!(
            "{case}\n\n{{\"kind\":\"pass\"}}\n{{\"kind\":\"pass\"}}\n"
        ));
        assert!(r.is_ok(), "{r:?}");
        assert!(matches!(&v[0], Reply::Hello(b) if b.protocol == PROTOCOL));
        let Reply::Ready(ready) = &v[1] else {
            panic!("{v:?}")
        };
        assert_eq!(ready.repeats, 1);
        assert_eq!(v.len(), 4);
        assert!(
            v[2..]
                .iter()
                .all(|p| matches!(p, Reply::Pass { secs, .. } if *secs > 0.0))
        );
        // The same rays whatever the structure and test: the digest is the set's.
        let other = case.replace("bvh2", "bvh4").replace("fast", "watertight");
        let (_, w) = replies(&format!("{other}\n"));
        let Reply::Ready(r2) = &w[1] else {
            panic!("{w:?}")
        };
        assert_eq!(r2.rays_digest, ready.rays_digest);
        // Errors are answered, then returned.
        let (r, v) = replies("{\"kind\":\"pass\"}\n");
        assert!(r.is_err());
        assert!(
            matches!(v.last(), Some(Reply::Error { message }) if message.contains("case first"))
        );
        let (r, v) = replies(&format!("{}\n", case.replace("bvh2", "bvh9")));
        assert!(
            r.is_err()
                && matches!(v.last(), Some(Reply::Error { message }) if message.contains("bvh9"))
        );
        let (r, v) = replies(&format!(
            "{}\n",
            case.replace("builtin:icosphere:1", "no/such.obj")
        ));
        assert!(r.is_ok() && matches!(&v[1], Reply::Skip { .. }), "{v:?}");
    }
}
