//! The machine a measurement ran on: the SIMD instruction sets of the
//! build, the CPU model, the worker threads, the commit and the time.

use crate::trace::driver::default_threads;

/// The SIMD instruction sets this build was compiled for (and so which
/// `wide` uses: `f32x8` is one AVX register when `avx` is on, two SSE halves
/// otherwise; `f32x4` is SSE).
pub fn isa() -> String {
    let mut v = Vec::new();
    if cfg!(target_feature = "avx512f") {
        v.push("avx512f");
    }
    if cfg!(target_feature = "avx2") {
        v.push("avx2");
    }
    if cfg!(target_feature = "fma") {
        v.push("fma");
    }
    if cfg!(target_feature = "avx") {
        v.push("avx");
    }
    if cfg!(target_feature = "sse4.1") {
        v.push("sse4.1");
    }
    if v.is_empty() {
        v.push("sse2");
    }
    v.join("+")
}

/// The CPU model, from /proc/cpuinfo where there is one.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The one-minute load average, from /proc/loadavg where there is one.
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Wait until the one-minute load average is below `below`, polling every
/// 2 s, for at most `max_secs` seconds (as a user checks that a machine is
/// quiet before measuring). Returns the load seen last and the seconds
/// waited; the load is `None` where the system does not report one.
pub fn wait_idle(below: f64, max_secs: f64) -> (Option<f64>, f64) {
    let start = std::time::Instant::now();
    loop {
        let load = load_average();
        let waited = start.elapsed().as_secs_f64();
        match load {
            Some(l) if l >= below && waited + 2.0 <= max_secs => {
                std::thread::sleep(std::time::Duration::from_secs(2))
            }
            _ => return (load, waited),
        }
    }
}

/// A thread count as the command line gives it: `n`, or one per core for 0.
pub fn threads_or_all(n: usize) -> usize {
    if n == 0 { default_threads() } else { n }
}

/// The commit this binary was built from (`STRAHL_COMMIT`, set by build.rs:
/// `git rev-parse --short HEAD`, with `+dirty` when tracked files differed
/// from it), else [`cwd_commit`].
pub fn commit() -> String {
    match option_env!("STRAHL_COMMIT") {
        Some(c) if !c.is_empty() => c.to_string(),
        _ => cwd_commit(),
    }
}

/// What the build was compiled with, in words: `embree` where Embree is
/// linked (the reference), else `no-embree`; `debug` is added to a build
/// with debug assertions.
pub fn features() -> String {
    let mut v = vec![if cfg!(embree) { "embree" } else { "no-embree" }];
    if cfg!(debug_assertions) {
        v.push("debug");
    }
    v.join("+")
}

/// Seconds on a CPU of all threads of this process so far, where the system
/// says (Linux: the first field of `/proc/self/task/*/schedstat`, in ns);
/// `None` elsewhere. Unlike wall time, it does not count the time the
/// process waited while other processes ran.
pub fn process_cpu_secs() -> Option<f64> {
    let mut ns: u64 = 0;
    for e in std::fs::read_dir("/proc/self/task").ok()? {
        let p = e.ok()?.path().join("schedstat");
        let s = std::fs::read_to_string(p).ok()?;
        ns += s.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(ns as f64 * 1e-9)
}

/// `git rev-parse --short HEAD` in the current directory, or "unknown".
pub fn cwd_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// The current time, UTC, as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, sod) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant, "chrono-compatible
    // low-level date algorithms").
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        sod % 3600 / 60,
        sod % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn date_is_iso() {
        let d = utc_now();
        assert_eq!(d.len(), 20, "{d}");
        assert!(d.starts_with("20") && d.ends_with('Z'), "{d}");
    }

    #[test]
    fn zero_threads_is_one_per_core() {
        assert_eq!(threads_or_all(3), 3);
        assert_eq!(threads_or_all(0), default_threads());
    }
}
