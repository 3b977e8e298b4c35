//! Error against run time: `strahl converge` and `strahl imgdiff`.
//!
//! `converge` renders a high-sample reference (or reads one), then, for each
//! sampler, a series of renders of increasing cost (samples per pixel, on
//! average for `NAME+variance`, variance allocation; for the adaptive
//! sampler a decreasing series of refinement thresholds), and measures each
//! against the reference:
//!
//! - RMSE over pixels and channels of the linear radiance;
//! - relative MSE, the mean of `(x - ref)^2 / (ref^2 + 0.01)`;
//! - the render's wall time (tracing and shading, the accelerators built
//!   once before) and the rays it traced.
//!
//! It fits the slope of `log RMSE` against `log time` (and against `log
//! rays`) per sampler by least squares (`-0.5` is plain Monte Carlo; a
//! stratified sampler on edges falls faster), finds for each adaptive render
//! the rays jitter needs for the same RMSE (its rays-against-RMSE curve
//! interpolated in log-log), and picks per sampler the render whose time is
//! closest to a common budget for an equal-time image grid.
//!
//! Everything is rendered and encoded in memory first; the files are
//! written at the end, each atomically (see [`crate::measure::plot::write_files`]),
//! so that a failed run writes nothing.
//!
//! `imgdiff` compares two images of one size: RMSE, the largest difference
//! and the share of pixels that differ, in 8-bit units for 8-bit images
//! (PNG, PPM/PGM) and in linear units for float ones (PFM, EXR).

use crate::error::{Error, Result};
use crate::io::image::{self, Image, read_image, write_pfm_bytes};
use crate::io::part::{Part, Shard, check_set, read_part, write_part};
use crate::measure::Table;
use crate::measure::machine::threads_or_all;
use crate::measure::plot::{self, Panel, Series, csv_field, short};
use crate::render::film::Film;
use crate::render::sampling::SamplerKind;
use crate::render::{RayCounts, RenderOptions, render_with, tracer::SceneAccel};
use crate::scene::{self, Encoding, FilmSettings, Scene};
use crate::trace::driver::with_threads;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The samplers `converge` runs by default.
pub const DEFAULT_SAMPLERS: &str = "grid,random,poisson,jitter,adaptive";
/// The sample counts of the uniform samplers, by default.
pub const DEFAULT_SPP: &str = "1,2,4,8,16,32,64,128,256";
/// Samples per pixel of the rendered reference, by default.
pub const DEFAULT_REFERENCE_SPP: u32 = 4096;
/// The adaptive sampler's thresholds, by default (largest first: cheapest).
pub const DEFAULT_THRESHOLDS: &str = "0.2,0.1,0.05,0.02,0.01,0.005";
/// The image width when neither `--width` nor `--reference` sets it.
pub const DEFAULT_WIDTH: u32 = 128;

/// What `strahl converge` runs (the command line builds it; lists are
/// comma-separated, as `--samplers` and `--spp-series` take them).
#[derive(Debug, Clone)]
pub struct ConvergeOptions {
    /// Scene file (TOML), or builtin:card / builtin:whitted.
    pub scene: PathBuf,
    /// Output directory (made if missing).
    pub out: PathBuf,
    /// Samplers to compare, comma-separated.
    pub samplers: String,
    /// Read the reference image (.pfm, or .exr) instead of rendering one.
    pub reference: Option<PathBuf>,
    /// Samples per pixel of the rendered reference.
    pub reference_spp: u32,
    /// Sampler of the rendered reference (a uniform one).
    pub reference_sampler: SamplerKind,
    /// Samples per pixel of the uniform samplers' renders, comma-separated.
    pub spp_series: String,
    /// Refinement thresholds of the adaptive sampler's renders, comma-separated.
    pub thresholds: String,
    /// Image width (the height follows the scene's aspect); `None`: 128, or
    /// the reference's size.
    pub width: Option<u32>,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Seed of the series' renders.
    pub seed: u64,
    /// Time each render this many times and keep the fastest.
    pub repeats: u32,
    /// Time budget of the equal-time grid in seconds (`None`: the longest
    /// time that every sampler reaches).
    pub budget: Option<f64>,
}

impl ConvergeOptions {
    /// The options with their defaults, for `scene` and `out`.
    pub fn new(scene: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        ConvergeOptions {
            scene: scene.into(),
            out: out.into(),
            samplers: DEFAULT_SAMPLERS.into(),
            reference: None,
            reference_spp: DEFAULT_REFERENCE_SPP,
            reference_sampler: SamplerKind::Jitter,
            spp_series: DEFAULT_SPP.into(),
            thresholds: DEFAULT_THRESHOLDS.into(),
            width: None,
            threads: 0,
            seed: 1,
            repeats: 1,
            budget: None,
        }
    }
}

/// One render of the series.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// The sampler's name.
    pub sampler: String,
    /// Samples per pixel asked for (1 for the adaptive sampler, whose cost is
    /// set by the threshold).
    pub spp: u32,
    /// The adaptive sampler's refinement threshold.
    pub threshold: Option<f32>,
    /// The render's wall time (the fastest of the repeats).
    pub render_secs: f64,
    /// Rays traced, of every kind.
    pub rays: u64,
    /// Of which primary rays.
    pub primary_rays: u64,
    /// Rays per pixel.
    pub rays_per_pixel: f64,
    /// Primary rays per pixel: the samples actually taken.
    pub primary_per_pixel: f64,
    /// RMSE against the reference, over pixels and channels.
    pub rmse: f64,
    /// Relative MSE, the mean of `(x - ref)^2 / (ref^2 + 0.01)`.
    pub rel_mse: f64,
}

/// A sampler's fitted convergence.
#[derive(Clone, Debug, Serialize)]
pub struct Fit {
    /// The sampler's name.
    pub sampler: String,
    /// Slope of ln RMSE against ln seconds.
    pub slope_time: Option<f64>,
    /// Slope of ln RMSE against ln rays.
    pub slope_rays: Option<f64>,
    /// Renders in the fit.
    pub points: usize,
}

/// An adaptive render against jitter at the same RMSE.
#[derive(Clone, Debug, Serialize)]
pub struct Saving {
    /// The adaptive render's threshold.
    pub threshold: f32,
    /// Its RMSE.
    pub rmse: f64,
    /// Its rays.
    pub adaptive_rays: u64,
    /// The rays jitter needs for the same RMSE (interpolated in log-log).
    pub jitter_rays: f64,
    /// `1 - adaptive / jitter`: the share of rays saved (negative: spent).
    pub saved: f64,
    /// The RMSE is outside jitter's measured range: the end segment of
    /// jitter's curve was extended.
    pub extrapolated: bool,
}

/// The render of each sampler closest to the time budget.
#[derive(Clone, Debug, Serialize)]
pub struct EqualTime {
    /// The time budget in seconds.
    pub budget_secs: f64,
    /// Indices into the rows, one per sampler.
    pub picks: Vec<usize>,
}

/// Where the reference came from.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceInfo {
    /// The file read, or `None` when rendered here.
    pub file: Option<PathBuf>,
    /// The sampler it was rendered with.
    pub sampler: Option<String>,
    /// Its samples per pixel.
    pub spp: Option<u32>,
    /// Its seed.
    pub seed: Option<u64>,
    /// Its render time.
    pub render_secs: Option<f64>,
}

/// What `converge` measured and wrote.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// The scene file.
    pub scene: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Worker threads.
    pub threads: usize,
    /// Seed of the series.
    pub seed: u64,
    /// Where the reference came from.
    pub reference: ReferenceInfo,
    /// The renders.
    pub rows: Vec<Row>,
    /// Per sampler, the fitted slopes.
    pub fits: Vec<Fit>,
    /// The adaptive renders against jitter at equal RMSE.
    pub adaptive_vs_jitter: Vec<Saving>,
    /// The equal-time picks.
    pub equal_time: Option<EqualTime>,
    /// Warnings: the scene's notes, a reference with too few samples.
    pub notes: Vec<String>,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// Parse a comma-separated list.
fn parse_list<T: std::str::FromStr>(s: &str, what: &str) -> Result<Vec<T>> {
    let v: Vec<T> = s
        .split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(|x| {
            x.parse()
                .map_err(|_| Error::invalid(format!("{what}: cannot read '{x}'")))
        })
        .collect::<Result<_>>()?;
    if v.is_empty() {
        return Err(Error::invalid(format!("{what}: the list is empty")));
    }
    Ok(v)
}

/// A sampler of the study: a sample pattern, under variance allocation
/// (`NAME+variance`, [`crate::render::integrator::allocate`]) or with
/// `spp` samples in every pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Method {
    /// The sample pattern.
    pub sampler: SamplerKind,
    /// `spp` on average, shared by the noise a pilot pass measures.
    pub variance: bool,
}

impl Method {
    /// The pattern with `spp` samples in every pixel.
    pub fn uniform(sampler: SamplerKind) -> Self {
        Method {
            sampler,
            variance: false,
        }
    }

    /// Its name in `--samplers` and the report: the pattern's, with
    /// `+variance` under variance allocation.
    pub fn name(&self) -> String {
        if self.variance {
            format!("{}+variance", self.sampler.name())
        } else {
            self.sampler.name().to_string()
        }
    }
}

/// Parse `--samplers`: names of sample patterns, each also as
/// `NAME+variance` (Sobol and random: the progressive ones).
pub fn parse_samplers(s: &str) -> Result<Vec<Method>> {
    let names: Vec<String> = parse_list(s, "--samplers")?;
    let mut out = Vec::new();
    for n in names {
        let lower = n.to_ascii_lowercase();
        let (base, variance) = match lower.strip_suffix("+variance") {
            Some(b) => (b, true),
            None => (lower.as_str(), false),
        };
        let k = SamplerKind::parse(base).ok_or_else(|| {
            Error::invalid(format!(
                "--samplers: unknown sampler '{n}' (grid, random, poisson, jitter, adaptive, hammersley, sobol; sobol+variance, random+variance)"
            ))
        })?;
        if variance && !matches!(k, SamplerKind::Sobol | SamplerKind::Random) {
            return Err(Error::invalid(format!(
                "--samplers: '{n}': variance allocation needs a progressive sampler, sobol or random"
            )));
        }
        let m = Method {
            sampler: k,
            variance,
        };
        if !out.contains(&m) {
            out.push(m);
        }
    }
    Ok(out)
}

/// RMSE and relative MSE of `img` against `reference` (same size), over
/// pixels and channels.
pub fn errors(img: &Film, reference: &Film) -> Result<(f64, f64)> {
    if img.width != reference.width || img.height != reference.height {
        return Err(Error::invalid(format!(
            "image {} x {} against reference {} x {}",
            img.width, img.height, reference.width, reference.height
        )));
    }
    let (mut se, mut rel) = (0.0f64, 0.0f64);
    for (x, r) in img.pixels.iter().zip(&reference.pixels) {
        for c in 0..3 {
            let (x, r) = (x[c] as f64, r[c] as f64);
            let d = (x - r) * (x - r);
            se += d;
            rel += d / (r * r + 1e-2);
        }
    }
    let n = (img.pixels.len() * 3).max(1) as f64;
    Ok(((se / n).sqrt(), rel / n))
}

/// Read a float image: PFM, or EXR (its RGB channels) ([`image::read_float_image`]).
pub fn read_float_image(path: &Path) -> Result<Film> {
    image::read_float_image(path).map(Film::from)
}

/// The reference's seed, for a series seed.
fn reference_seed(seed: u64) -> u64 {
    (seed ^ 0x5eed_5eed_0f0f_7e7e).wrapping_mul(0x9e37_79b9_7f4a_7c15)
}

/// One render: the film, the fastest of `repeats` times, the rays.
fn render_one(
    scene: &Scene,
    accel: &SceneAccel,
    o: &RenderOptions,
    repeats: u32,
) -> Result<(Film, f64, RayCounts)> {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let out = render_with(scene, accel, o, &|_| {}, &|_| {})?;
        best = best.min(out.stats.render_secs);
        last = Some(out);
    }
    let out = last.expect("at least one render");
    Ok((out.film, best, out.stats.rays))
}

/// The render size: from `--width` and the scene's aspect, or the reference's.
fn size(scene: &Scene, width: Option<u32>, reference: Option<&Film>) -> Result<(u32, u32)> {
    let (sw, sh) = (scene.settings.width as u64, scene.settings.height as u64);
    let from_width = |w: u32| (w, ((w as u64 * sh + sw / 2) / sw).max(1) as u32);
    let (w, h) = match (width, reference) {
        (Some(w), Some(r)) => {
            let (w, h) = from_width(w);
            if (w, h) != (r.width, r.height) {
                return Err(Error::invalid(format!(
                    "--width {w} makes {w} x {h} images, but the reference is {} x {}",
                    r.width, r.height
                )));
            }
            (w, h)
        }
        (Some(w), None) => from_width(w),
        (None, Some(r)) => (r.width, r.height),
        (None, None) => from_width(DEFAULT_WIDTH),
    };
    scene::check_limits(w as u64, h as u64, 1, 0)?;
    Ok((w, h))
}

/// Interpolate `ln y` at `ln x` on a curve of `(x, y)` (x strictly ordered
/// by the caller's sort); `(y, extrapolated)`.
fn loglog_interp(curve: &[(f64, f64)], x: f64) -> Option<(f64, bool)> {
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .filter(|(a, b)| *a > 0.0 && *b > 0.0)
        .map(|(a, b)| (a.ln(), b.ln()))
        .collect();
    if pts.len() < 2 || x <= 0.0 {
        return None;
    }
    let lx = x.ln();
    let seg = |a: (f64, f64), b: (f64, f64)| {
        if (b.0 - a.0).abs() < 1e-300 {
            a.1
        } else {
            a.1 + (lx - a.0) * (b.1 - a.1) / (b.0 - a.0)
        }
    };
    for w in pts.windows(2) {
        let (lo, hi) = (w[0].0.min(w[1].0), w[0].0.max(w[1].0));
        if (lo..=hi).contains(&lx) {
            return Some((seg(w[0], w[1]).exp(), false));
        }
    }
    // Outside: extend the end segment nearer to x.
    let (first, last) = (pts[0].0, pts[pts.len() - 1].0);
    let n = pts.len();
    let near_first = (lx - first).abs() < (lx - last).abs();
    let y = if near_first {
        seg(pts[0], pts[1])
    } else {
        seg(pts[n - 2], pts[n - 1])
    };
    Some((y.exp(), true))
}

/// Rays jitter needs at each adaptive render's RMSE.
fn savings(rows: &[Row]) -> Vec<Saving> {
    let mut jitter: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.sampler == "jitter")
        .map(|r| (r.rmse, r.rays as f64))
        .collect();
    // Along the curve in order of cost.
    jitter.sort_by(|a, b| a.1.total_cmp(&b.1));
    rows.iter()
        .filter(|r| r.sampler == "adaptive")
        .filter_map(|r| {
            let (j, extrapolated) = loglog_interp(&jitter, r.rmse)?;
            Some(Saving {
                threshold: r.threshold.unwrap_or(f32::NAN),
                rmse: r.rmse,
                adaptive_rays: r.rays,
                jitter_rays: j,
                saved: 1.0 - r.rays as f64 / j,
                extrapolated,
            })
        })
        .collect()
}

fn fits(rows: &[Row], samplers: &[Method]) -> Vec<Fit> {
    samplers
        .iter()
        .map(|k| {
            let rs: Vec<&Row> = rows.iter().filter(|r| r.sampler == k.name()).collect();
            let ok = |r: &&&Row| r.rmse > 0.0 && r.render_secs > 0.0 && r.rays > 0;
            let pt = rs.iter().filter(ok).count();
            let by = |f: &dyn Fn(&Row) -> f64| {
                let pts: Vec<(f64, f64)> = rs
                    .iter()
                    .filter(ok)
                    .map(|r| (f(r).ln(), r.rmse.ln()))
                    .collect();
                plot::fit_line(&pts).map(|(b, _)| b)
            };
            Fit {
                sampler: k.name(),
                slope_time: by(&|r| r.render_secs),
                slope_rays: by(&|r| r.rays as f64),
                points: pt,
            }
        })
        .collect()
}

fn equal_time(rows: &[Row], samplers: &[Method], budget: Option<f64>) -> Option<EqualTime> {
    let per: Vec<Vec<usize>> = samplers
        .iter()
        .map(|k| {
            (0..rows.len())
                .filter(|&i| rows[i].sampler == k.name())
                .collect()
        })
        .filter(|v: &Vec<usize>| !v.is_empty())
        .collect();
    if per.is_empty() {
        return None;
    }
    let budget = budget.unwrap_or_else(|| {
        per.iter()
            .map(|v| {
                v.iter()
                    .map(|&i| rows[i].render_secs)
                    .fold(0.0f64, f64::max)
            })
            .fold(f64::INFINITY, f64::min)
    });
    let dist = |t: f64| (t.max(1e-9).ln() - budget.max(1e-9).ln()).abs();
    let picks = per
        .iter()
        .map(|v| {
            let d = |i: usize| dist(rows[i].render_secs);
            *v.iter()
                .min_by(|&&a, &&b| d(a).total_cmp(&d(b)))
                .expect("non-empty")
        })
        .collect();
    Some(EqualTime {
        budget_secs: budget,
        picks,
    })
}

fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "sampler,spp,threshold,render_secs,rays,primary_rays,rays_per_pixel,primary_per_pixel,rmse,rel_mse\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{:.6},{},{},{:.4},{:.4},{:.6e},{:.6e}\n",
            csv_field(&r.sampler),
            r.spp,
            r.threshold.map(|t| t.to_string()).unwrap_or_default(),
            r.render_secs,
            r.rays,
            r.primary_rays,
            r.rays_per_pixel,
            r.primary_per_pixel,
            r.rmse,
            r.rel_mse
        ));
    }
    s
}

fn row_label(r: &Row) -> String {
    match r.threshold {
        Some(t) => format!("{} t={t}", r.sampler),
        None => format!("{} {} spp", r.sampler, r.spp),
    }
}

/// The error plot: RMSE against seconds and against rays, log-log.
fn error_plot(rep: &Report, samplers: &[Method]) -> Result<Vec<u8>> {
    let series = |f: &dyn Fn(&Row) -> f64| -> Vec<Series> {
        samplers
            .iter()
            .map(|k| {
                let fit = rep.fits.iter().find(|x| x.sampler == k.name());
                let slope = fit.and_then(|x| x.slope_time);
                Series {
                    label: match slope {
                        Some(s) => format!("{} (slope {:.2})", k.name(), s),
                        None => k.name().to_string(),
                    },
                    points: rep
                        .rows
                        .iter()
                        .filter(|r| r.sampler == k.name())
                        .map(|r| (f(r), r.rmse))
                        .collect(),
                    line: true,
                    ..Default::default()
                }
            })
            .collect()
    };
    let title = format!(
        "{}, {} x {}, {} threads",
        rep.scene, rep.width, rep.height, rep.threads
    );
    let panels = [
        Panel {
            title: format!("RMSE against time: {title}"),
            x_desc: "render time (s)".into(),
            y_desc: "RMSE (linear radiance)".into(),
            log_x: true,
            log_y: true,
            series: series(&|r| r.render_secs),
            legend: Some(plotters::prelude::SeriesLabelPosition::UpperRight),
        },
        Panel {
            title: "RMSE against rays traced".into(),
            x_desc: "rays".into(),
            y_desc: "RMSE".into(),
            log_x: true,
            log_y: true,
            series: series(&|r| r.rays as f64),
            legend: Some(plotters::prelude::SeriesLabelPosition::UpperRight),
        },
    ];
    plot::chart_png(&panels, 2, 1600, 700)
}

/// The equal-time grid: per sampler the render closest to the budget, then
/// the reference, side by side, scaled up to at least 192 pixels wide, each
/// with its label above it.
fn grid_png(
    rep: &Report,
    films: &[Film],
    reference: &Film,
    film_settings: &crate::scene::FilmSettings,
) -> Result<Vec<u8>> {
    let Some(et) = &rep.equal_time else {
        return Err(Error::invalid("no renders for the equal-time grid"));
    };
    let (w, h) = (reference.width, reference.height);
    let scale = 192u32.div_ceil(w).clamp(1, 8);
    let (tw, th) = (w * scale, h * scale);
    let label_h = if plot::labelled() { 40 } else { 0 };
    let pad = 8u32;
    let mut tiles: Vec<(&Film, Vec<String>)> = et
        .picks
        .iter()
        .map(|&i| {
            let r = &rep.rows[i];
            (
                &films[i],
                vec![
                    row_label(r),
                    format!("{} s, RMSE {}", short(r.render_secs), short(r.rmse)),
                ],
            )
        })
        .collect();
    tiles.push((
        reference,
        vec![
            "reference".into(),
            match (&rep.reference.sampler, rep.reference.spp) {
                (Some(s), Some(n)) => format!("{s} {n} spp"),
                _ => "read from file".into(),
            },
        ],
    ));
    let cw = pad + tiles.len() as u32 * (tw + pad);
    let ch = pad + label_h + th + pad + 24.min(label_h);
    let mut buf = vec![255u8; cw as usize * ch as usize * 3];
    let mut text = Vec::new();
    for (k, (film, label)) in tiles.iter().enumerate() {
        let x0 = pad + k as u32 * (tw + pad);
        let y0 = pad + label_h;
        let rgb = film.to_rgb8(film_settings);
        for y in 0..th {
            for x in 0..tw {
                let s = ((y / scale) * w + x / scale) as usize * 3;
                let d = (((y0 + y) * cw + x0 + x) as usize) * 3;
                buf[d..d + 3].copy_from_slice(&rgb[s..s + 3]);
            }
        }
        for (j, l) in label.iter().enumerate() {
            text.push((l.clone(), x0 as i32, (pad + j as u32 * 18) as i32));
        }
    }
    if label_h > 0 {
        text.push((
            format!(
                "equal time: budget {} s; {} x {}",
                short(et.budget_secs),
                w,
                h
            ),
            pad as i32,
            (pad + label_h + th + 6) as i32,
        ));
    }
    plot::draw_text(&mut buf, cw, ch, &text, 15)?;
    plot::rgb_png(cw, ch, buf)
}

/// One render of the study: the reference (job 0, rendered or read) or a
/// render of the series.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Job {
    Reference,
    Series {
        sampler: Method,
        spp: u32,
        threshold: Option<f32>,
    },
}

/// A job's result: the film, the fastest of the repeats, the rays.
struct Done {
    film: Film,
    secs: f64,
    rays: RayCounts,
}

/// What the options say, checked before the first render: the samplers,
/// the series and the jobs in their fixed order.
struct Study {
    samplers: Vec<Method>,
    jobs: Vec<Job>,
}

fn study(a: &ConvergeOptions) -> Result<Study> {
    let samplers = parse_samplers(&a.samplers)?;
    let mut spps: Vec<u32> = parse_list(&a.spp_series, "--spp-series")?;
    spps.sort_unstable();
    spps.dedup();
    if spps[0] == 0 {
        return Err(Error::invalid("--spp-series: sample counts start at 1"));
    }
    let mut thresholds: Vec<f32> = Vec::new();
    if samplers.iter().any(|m| m.sampler == SamplerKind::Adaptive) {
        thresholds = parse_list(&a.thresholds, "--thresholds")?;
        if let Some(t) = thresholds.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
            return Err(Error::invalid(format!(
                "--thresholds: {t} is not a threshold >= 0"
            )));
        }
        thresholds.sort_by(|x, y| y.total_cmp(x));
        thresholds.dedup();
    }
    if a.reference_spp == 0 {
        return Err(Error::invalid("--reference-spp must be at least 1"));
    }
    if a.reference_sampler == SamplerKind::Adaptive {
        return Err(Error::invalid(
            "--reference-sampler: the reference is rendered with a uniform sampler",
        ));
    }
    if a.repeats == 0 || a.repeats > 100 {
        return Err(Error::invalid("--repeats must be in 1..=100"));
    }
    if let Some(b) = a.budget
        && !(b.is_finite() && b > 0.0)
    {
        return Err(Error::invalid(format!("--budget {b}: seconds > 0")));
    }
    let mut jobs = vec![Job::Reference];
    for &k in &samplers {
        if k.sampler == SamplerKind::Adaptive {
            jobs.extend(thresholds.iter().map(|&t| Job::Series {
                sampler: k,
                spp: 1,
                threshold: Some(t),
            }));
        } else {
            jobs.extend(spps.iter().map(|&n| Job::Series {
                sampler: k,
                spp: n,
                threshold: None,
            }));
        }
    }
    Ok(Study { samplers, jobs })
}

/// What the report needs besides the renders (a shard's part carries it to
/// the merge).
struct Meta {
    scene: String,
    scene_hash: u64,
    width: u32,
    height: u32,
    threads: usize,
    notes: Vec<String>,
    film: FilmSettings,
}

/// Load the scene, read the reference if given, and run the jobs that
/// `shard` owns (the whole study: [`Shard::ALL`]).
fn run_jobs(a: &ConvergeOptions, st: &Study, shard: Shard) -> Result<(Meta, Vec<(usize, Done)>)> {
    let (scene, scene_hash) = scene::load_hashed(&a.scene)?;
    let given = match &a.reference {
        Some(p) => Some(read_float_image(p)?),
        None => None,
    };
    let (width, height) = size(&scene, a.width, given.as_ref())?;
    let threads = threads_or_all(a.threads);
    let mut notes = scene.notes.clone();
    let most = st
        .jobs
        .iter()
        .filter_map(|j| match j {
            Job::Series { spp, .. } => Some(*spp),
            Job::Reference => None,
        })
        .max()
        .unwrap_or(1);
    if a.reference.is_none() && (a.reference_spp as u64) < 4 * most as u64 {
        notes.push(format!(
            "the reference has {} spp, under 4 times the series' {most}: its noise inflates their RMSE and flattens the slopes",
            a.reference_spp
        ));
    }
    let mut base = RenderOptions::of(&scene);
    base.width = width;
    base.height = height;
    let mut given = given;
    let done = with_threads(threads, || -> Result<_> {
        let accel = SceneAccel::build(&scene)?;
        let mut done = Vec::new();
        for (i, job) in st.jobs.iter().enumerate() {
            if !shard.owns(i as u64) {
                continue;
            }
            let d = match *job {
                Job::Reference => match given.take() {
                    Some(f) => Done {
                        film: f,
                        secs: 0.0,
                        rays: RayCounts::default(),
                    },
                    None => {
                        let mut o = base;
                        o.sampler = a.reference_sampler;
                        o.spp = a.reference_spp;
                        o.seed = reference_seed(a.seed);
                        let (film, secs, rays) = render_one(&scene, &accel, &o, 1)?;
                        Done { film, secs, rays }
                    }
                },
                Job::Series {
                    sampler,
                    spp,
                    threshold,
                } => {
                    let mut o = base;
                    o.sampler = sampler.sampler;
                    o.allocation = if sampler.variance {
                        crate::scene::settings::Allocation::Variance { pilot: 0 }
                    } else {
                        crate::scene::settings::Allocation::Uniform
                    };
                    o.spp = spp;
                    o.seed = a.seed;
                    if let Some(t) = threshold {
                        o.adaptive.threshold = t;
                    }
                    let (film, secs, rays) = render_one(&scene, &accel, &o, a.repeats)?;
                    Done { film, secs, rays }
                }
            };
            done.push((i, d));
        }
        Ok(done)
    })??;
    let meta = Meta {
        scene: a.scene.display().to_string(),
        scene_hash,
        width,
        height,
        threads,
        notes,
        film: scene.film,
    };
    Ok((meta, done))
}

/// The report and its files from every job's result (in job order),
/// written into `a.out`, each atomically.
fn finish(a: &ConvergeOptions, st: &Study, meta: Meta, done: Vec<Done>) -> Result<Report> {
    let pixels = (meta.width as u64 * meta.height as u64) as f64;
    let mut done = done.into_iter();
    let reference = done.next().expect("the reference is job 0");
    let refinfo = match &a.reference {
        Some(f) => ReferenceInfo {
            file: Some(f.clone()),
            sampler: None,
            spp: None,
            seed: None,
            render_secs: None,
        },
        None => ReferenceInfo {
            file: None,
            sampler: Some(a.reference_sampler.name().into()),
            spp: Some(a.reference_spp),
            seed: Some(reference_seed(a.seed)),
            render_secs: Some(reference.secs),
        },
    };
    let reference = reference.film;
    let mut rows = Vec::new();
    let mut films = Vec::new();
    for (job, d) in st.jobs[1..].iter().zip(done) {
        let Job::Series {
            sampler,
            spp,
            threshold,
        } = *job
        else {
            unreachable!("only job 0 is the reference")
        };
        let (rmse, rel_mse) = errors(&d.film, &reference)?;
        rows.push(Row {
            sampler: sampler.name(),
            spp,
            threshold,
            render_secs: d.secs,
            rays: d.rays.total(),
            primary_rays: d.rays.primary,
            rays_per_pixel: d.rays.total() as f64 / pixels,
            primary_per_pixel: d.rays.primary as f64 / pixels,
            rmse,
            rel_mse,
        });
        films.push(d.film);
    }
    let samplers = &st.samplers;
    let mut rep = Report {
        scene: meta.scene,
        width: meta.width,
        height: meta.height,
        threads: meta.threads,
        seed: a.seed,
        reference: refinfo,
        fits: fits(&rows, samplers),
        adaptive_vs_jitter: savings(&rows),
        equal_time: equal_time(&rows, samplers, a.budget),
        rows,
        notes: meta.notes,
        files: Vec::new(),
    };
    let mut files: Vec<(String, Vec<u8>)> = vec![
        ("converge.csv".into(), csv(&rep.rows).into_bytes()),
        ("converge.png".into(), error_plot(&rep, samplers)?),
        (
            "equal_time.png".into(),
            grid_png(&rep, &films, &reference, &meta.film)?,
        ),
    ];
    if rep.reference.file.is_none() {
        let mut pfm = Vec::new();
        write_pfm_bytes(
            reference.width,
            reference.height,
            &reference.pixels,
            &mut pfm,
        );
        files.push(("reference.pfm".into(), pfm));
    }
    let names: Vec<PathBuf> = files
        .iter()
        .map(|f| a.out.join(&f.0))
        .chain([a.out.join("converge.json")])
        .collect();
    rep.files = names;
    let json = serde_json::to_string_pretty(&rep)
        .map_err(|e| Error::invalid(format!("converge.json: {e}")))?;
    files.push(("converge.json".into(), json.into_bytes()));
    plot::write_files(&a.out, &files)?;
    Ok(rep)
}

/// Run the convergence study and write its files; see the module docs.
pub fn converge(a: &ConvergeOptions) -> Result<Report> {
    // Everything that can be checked is checked before the first render.
    let st = study(a)?;
    plot::check_dir(&a.out)?;
    let (meta, done) = run_jobs(a, &st, Shard::ALL)?;
    finish(a, &st, meta, done.into_iter().map(|d| d.1).collect())
}

// ------------------------------------------------------------- shards

/// The part kind of a convergence study's shard.
pub const PART_KIND: &str = "converge";

/// The file a shard writes into the output directory.
pub fn part_name(shard: Shard) -> String {
    format!("converge-part-{}-of-{}.strahl", shard.k, shard.n)
}

fn part_header(
    a: &ConvergeOptions,
    meta: &Meta,
    jobs: usize,
    shard: Shard,
) -> Vec<(String, String)> {
    let line = |k: &str, v: String| (k.to_string(), v.replace('\n', " "));
    let mut h = vec![
        line("kind", PART_KIND.into()),
        line("strahl", env!("CARGO_PKG_VERSION").into()),
        line("scene", meta.scene.clone()),
        line("scene-hash", format!("{:016x}", meta.scene_hash)),
        line("samplers", a.samplers.clone()),
        line("spp-series", a.spp_series.clone()),
        line("thresholds", a.thresholds.clone()),
        line(
            "reference",
            a.reference
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
        ),
        line("reference-spp", a.reference_spp.to_string()),
        line("reference-sampler", a.reference_sampler.name().into()),
        line("width", meta.width.to_string()),
        line("height", meta.height.to_string()),
        line("threads", meta.threads.to_string()),
        line("seed", a.seed.to_string()),
        line("repeats", a.repeats.to_string()),
        line(
            "budget",
            a.budget.map(|b| b.to_string()).unwrap_or_default(),
        ),
        line(
            "encoding",
            match meta.film.encoding {
                Encoding::Srgb => "srgb".into(),
                Encoding::Linear => "linear".into(),
            },
        ),
        line("exposure", meta.film.exposure.to_string()),
        line("film-offset", meta.film.offset.to_string()),
        line("wrap", meta.film.wrap.to_string()),
        line("jobs", jobs.to_string()),
        line("notes", meta.notes.len().to_string()),
    ];
    for (i, n) in meta.notes.iter().enumerate() {
        h.push(line(&format!("note-{i}"), n.clone()));
    }
    h.push(line("shard", shard.to_string()));
    h
}

fn part_body(done: &[(usize, Done)]) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, d) in done {
        out.extend_from_slice(&(*i as u32).to_le_bytes());
        out.extend_from_slice(&d.secs.to_bits().to_le_bytes());
        let r = &d.rays;
        for v in [r.primary, r.shadow, r.reflection, r.refraction, r.dropped] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&d.film.width.to_le_bytes());
        out.extend_from_slice(&d.film.height.to_le_bytes());
        for p in &d.film.pixels {
            for v in [p.x, p.y, p.z] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    out
}

/// `strahl converge --shard K/N`: the study's renders whose index is `K`
/// mod `N` (job 0 is the reference, then the series in the order of the
/// CSV), written as `converge-part-K-of-N.strahl` in the output directory
/// for [`converge_merge`]. Returns the part's path.
pub fn converge_shard(a: &ConvergeOptions, shard: Shard) -> Result<PathBuf> {
    let st = study(a)?;
    if shard.n as usize > st.jobs.len() {
        return Err(Error::invalid(format!(
            "--shard {shard}: the study has {} renders (the reference and the series): at most {} shards",
            st.jobs.len(),
            st.jobs.len()
        )));
    }
    plot::check_dir(&a.out)?;
    let (meta, done) = run_jobs(a, &st, shard)?;
    let header = part_header(a, &meta, st.jobs.len(), shard);
    std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
    let path = a.out.join(part_name(shard));
    write_part(&path, &header, &part_body(&done))?;
    Ok(path)
}

/// The options a part's header records.
fn options_of(p: &Part, dir: &Path) -> Result<ConvergeOptions> {
    let opt = |k: &str| -> Result<Option<String>> {
        let v = p.get(k)?;
        Ok((!v.is_empty()).then(|| v.to_string()))
    };
    Ok(ConvergeOptions {
        scene: PathBuf::from(p.get("scene")?),
        out: dir.to_path_buf(),
        samplers: p.get("samplers")?.into(),
        reference: opt("reference")?.map(PathBuf::from),
        reference_spp: p.parse("reference-spp")?,
        reference_sampler: p.parse("reference-sampler")?,
        spp_series: p.get("spp-series")?.into(),
        thresholds: p.get("thresholds")?.into(),
        width: Some(p.parse("width")?),
        threads: p.parse("threads")?,
        seed: p.parse("seed")?,
        repeats: p.parse("repeats")?,
        budget: match opt("budget")? {
            Some(b) => Some(b.parse().map_err(|_| {
                Error::format(&p.path, format!("the header's budget '{b}' is no number"))
            })?),
            None => None,
        },
    })
}

/// `strahl converge --merge DIR`: the parts of a sharded study in `DIR`
/// (`converge-part-*.strahl`), checked to be one study's, every shard once,
/// into the CSV, JSON, plot and grid one run writes (each render's time is
/// its own, measured where it ran).
pub fn converge_merge(dir: &Path) -> Result<Report> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut paths: Vec<PathBuf> = Vec::new();
    for e in rd {
        let e = e.map_err(|e| Error::io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("converge-part-") && name.ends_with(".strahl") {
            paths.push(e.path());
        }
    }
    paths.sort();
    if paths.is_empty() {
        return Err(Error::invalid(format!(
            "{}: no converge-part-*.strahl files (strahl converge --shard K/N -o {} writes them)",
            dir.display(),
            dir.display()
        )));
    }
    let parts: Vec<Part> = paths.iter().map(|p| read_part(p)).collect::<Result<_>>()?;
    let ordered = check_set(&parts, PART_KIND, &["scene"])?;
    let first = ordered[0];
    let a = options_of(first, dir)?;
    let st =
        study(&a).map_err(|e| Error::format(&first.path, format!("the header's options: {e}")))?;
    let jobs: usize = first.parse("jobs")?;
    if jobs != st.jobs.len() {
        return Err(Error::format(
            &first.path,
            format!(
                "{jobs} jobs in the header, its options make {}",
                st.jobs.len()
            ),
        ));
    }
    let (width, height): (u32, u32) = (first.parse("width")?, first.parse("height")?);
    scene::check_limits(width as u64, height as u64, 1, 0)
        .map_err(|e| Error::format(&first.path, format!("the header's size: {e}")))?;
    let film = FilmSettings {
        encoding: match first.get("encoding")? {
            "srgb" => Encoding::Srgb,
            "linear" => Encoding::Linear,
            e => {
                return Err(Error::format(
                    &first.path,
                    format!("the header's encoding '{e}' is neither srgb nor linear"),
                ));
            }
        },
        exposure: first.parse("exposure")?,
        offset: first.parse("film-offset")?,
        wrap: first.parse("wrap")?,
    };
    let nnotes: usize = first.parse("notes")?;
    let notes = (0..nnotes.min(first.header.len()))
        .map(|i| first.get(&format!("note-{i}")).map(str::to_string))
        .collect::<Result<Vec<_>>>()?;
    let scene_hash = u64::from_str_radix(first.get("scene-hash")?, 16)
        .map_err(|_| Error::format(&first.path, "the header's scene-hash is no hex number"))?;
    let mut done: Vec<Option<Done>> = (0..jobs).map(|_| None).collect();
    for p in &ordered {
        let shard = p.shard()?;
        let mut b = p.body();
        for i in (0..jobs).filter(|&i| shard.owns(i as u64)) {
            let at = b.offset();
            let got = b.u32("a job index")? as usize;
            if got != i {
                return Err(Error::format(
                    &p.path,
                    format!("job {got} at byte {at}, where shard {shard}'s next job is {i}"),
                ));
            }
            let secs = b.f64("the job's seconds")?;
            let mut c = [0u64; 5];
            for v in &mut c {
                *v = b.u64("the job's ray counts")?;
            }
            let at = b.offset();
            let (w, h) = (b.u32("the film's width")?, b.u32("the film's height")?);
            if (w, h) != (width, height) {
                return Err(Error::format(
                    &p.path,
                    format!(
                        "job {i}'s film at byte {at} is {w} x {h}, the study's {width} x {height}"
                    ),
                ));
            }
            let v = b.f32s(w as usize * h as usize * 3, "the job's film")?;
            done[i] = Some(Done {
                film: Film {
                    width: w,
                    height: h,
                    pixels: v
                        .chunks_exact(3)
                        .map(|c| glam::Vec3::new(c[0], c[1], c[2]))
                        .collect(),
                },
                secs,
                rays: RayCounts {
                    primary: c[0],
                    shadow: c[1],
                    reflection: c[2],
                    refraction: c[3],
                    dropped: c[4],
                },
            });
        }
        if !b.done() {
            return Err(b.error("bytes after the shard's last job"));
        }
    }
    let meta = Meta {
        scene: a.scene.display().to_string(),
        scene_hash,
        width,
        height,
        threads: a.threads,
        notes,
        film,
    };
    let done = done
        .into_iter()
        .map(|d| d.expect("every shard checked"))
        .collect();
    finish(&a, &st, meta, done)
}

/// `strahl converge`: run, print the series, the slopes and the savings.
pub fn run(a: ConvergeOptions) -> Result<i32> {
    print_report(&converge(&a)?)
}

/// `strahl converge --merge DIR`: merge, then print as [`run`] does.
pub fn run_merge(dir: &Path) -> Result<i32> {
    print_report(&converge_merge(dir)?)
}

fn print_report(rep: &Report) -> Result<i32> {
    for n in &rep.notes {
        eprintln!("note: {n}");
    }
    println!(
        "{}: {} x {}, {} threads, seed {}",
        rep.scene, rep.width, rep.height, rep.threads, rep.seed
    );
    match &rep.reference.file {
        Some(f) => println!("reference: {}", f.display()),
        None => println!(
            "reference: {} {} spp, {:.3} s",
            rep.reference.sampler.as_deref().unwrap_or("?"),
            rep.reference.spp.unwrap_or(0),
            rep.reference.render_secs.unwrap_or(0.0)
        ),
    }
    let mut t = Table::new(&[
        "sampler",
        "spp",
        "threshold",
        "seconds",
        "rays/px",
        "samples/px",
        "RMSE",
        "rel MSE",
    ]);
    for r in &rep.rows {
        t.row(vec![
            r.sampler.clone(),
            r.spp.to_string(),
            r.threshold.map(|x| x.to_string()).unwrap_or("-".into()),
            format!("{:.4}", r.render_secs),
            format!("{:.2}", r.rays_per_pixel),
            format!("{:.2}", r.primary_per_pixel),
            format!("{:.5}", r.rmse),
            format!("{:.5}", r.rel_mse),
        ]);
    }
    println!("\n{}", t.markdown());
    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    println!("slopes of log RMSE (least squares):");
    for fit in &rep.fits {
        println!(
            "  {:<10} against log time {:>7}, against log rays {:>7} ({} points)",
            fit.sampler,
            f(fit.slope_time),
            f(fit.slope_rays),
            fit.points
        );
    }
    if !rep.adaptive_vs_jitter.is_empty() {
        println!("adaptive against jitter at equal RMSE:");
        for s in &rep.adaptive_vs_jitter {
            println!(
                "  threshold {:<6} RMSE {:.5}: {} rays, jitter needs {:.0}: {:.1}% saved{}",
                s.threshold,
                s.rmse,
                s.adaptive_rays,
                s.jitter_rays,
                100.0 * s.saved,
                if s.extrapolated {
                    " (outside jitter's range: extrapolated)"
                } else {
                    ""
                }
            );
        }
    }
    if let Some(et) = &rep.equal_time {
        let picks: Vec<String> = et
            .picks
            .iter()
            .map(|&i| {
                let r = &rep.rows[i];
                format!(
                    "{} ({:.3} s, RMSE {:.5})",
                    row_label(r),
                    r.render_secs,
                    r.rmse
                )
            })
            .collect();
        println!("equal time ({:.3} s): {}", et.budget_secs, picks.join("; "));
    }
    if !plot::labelled() {
        println!(
            "(no TrueType font found: the plots have no text; set STRAHL_FONT to a .ttf file)"
        );
    }
    for p in &rep.files {
        println!("wrote {}", p.display());
    }
    Ok(0)
}

// ---------------------------------------------------------------- imgdiff

/// What `strahl imgdiff` compares and how it prints.
#[derive(Debug, Clone)]
pub struct ImgdiffOptions {
    /// First image: .png, .ppm/.pgm/.pnm (8-bit), .pfm or .exr (float).
    pub a: PathBuf,
    /// Second image, of the same size and kind (8-bit or float).
    pub b: PathBuf,
    /// Leave out this many pixels at each edge.
    pub ignore_border: u32,
    /// Print one JSON object.
    pub json: bool,
}

/// What `imgdiff` found.
#[derive(Clone, Debug, Serialize)]
pub struct Diff {
    /// The first image.
    pub a: PathBuf,
    /// The second image.
    pub b: PathBuf,
    /// Their width.
    pub width: u32,
    /// Their height.
    pub height: u32,
    /// "8-bit" (differences in 8-bit units) or "float" (linear units).
    pub kind: String,
    /// Pixels left out at each edge.
    pub ignore_border: u32,
    /// Pixels compared (inside the border).
    pub pixels: u64,
    /// RMSE over pixels and channels.
    pub rmse: f64,
    /// The largest difference of a channel.
    pub max_diff: f64,
    /// Where the largest difference is (x, y from the top left).
    pub max_at: (u32, u32),
    /// Pixels with any channel different.
    pub differing_pixels: u64,
    /// `differing_pixels / pixels`.
    pub differing_share: f64,
}

/// Compare two images (see [`ImgdiffOptions`]).
pub fn imgdiff(a: &Path, b: &Path, border: u32) -> Result<Diff> {
    let x = read_image(a)?;
    let y = read_image(b)?;
    diff_images(&x, &y, border).map(|mut d| {
        d.a = a.to_path_buf();
        d.b = b.to_path_buf();
        d
    })
}

/// Compare two images in memory.
pub fn diff_images(x: &Image, y: &Image, border: u32) -> Result<Diff> {
    let (w, h) = x.size();
    if x.size() != y.size() {
        let (w2, h2) = y.size();
        return Err(Error::invalid(format!(
            "the images differ in size: {w} x {h} and {w2} x {h2}"
        )));
    }
    if x.kind() != y.kind() {
        return Err(Error::invalid(format!(
            "cannot compare a {} image with a {} one",
            x.kind(),
            y.kind()
        )));
    }
    if 2 * border as u64 >= w as u64 || 2 * border as u64 >= h as u64 {
        return Err(Error::invalid(format!(
            "--ignore-border {border} leaves nothing of a {w} x {h} image"
        )));
    }
    let get = |img: &Image, i: usize| -> [f64; 3] {
        match img {
            Image::U8 { px, .. } => px[i].map(|c| c as f64),
            Image::F32 { px, .. } => px[i].map(|c| c as f64),
        }
    };
    let (mut se, mut max, mut at, mut differ, mut n) = (0.0f64, 0.0f64, (0, 0), 0u64, 0u64);
    for yy in border..h - border {
        for xx in border..w - border {
            let i = (yy * w + xx) as usize;
            let (p, q) = (get(x, i), get(y, i));
            let mut any = false;
            for c in 0..3 {
                let d = p[c] - q[c];
                let d = if d.is_nan() {
                    if p[c].is_nan() && q[c].is_nan() {
                        0.0
                    } else {
                        f64::INFINITY
                    }
                } else {
                    d.abs()
                };
                if d != 0.0 {
                    any = true;
                }
                se += d * d;
                if d > max {
                    max = d;
                    at = (xx, yy);
                }
            }
            differ += any as u64;
            n += 1;
        }
    }
    Ok(Diff {
        a: PathBuf::new(),
        b: PathBuf::new(),
        width: w,
        height: h,
        kind: x.kind().into(),
        ignore_border: border,
        pixels: n,
        rmse: (se / (3 * n.max(1)) as f64).sqrt(),
        max_diff: max,
        max_at: at,
        differing_pixels: differ,
        differing_share: differ as f64 / n.max(1) as f64,
    })
}

/// `strahl imgdiff`.
pub fn run_imgdiff(a: ImgdiffOptions) -> Result<i32> {
    let d = imgdiff(&a.a, &a.b, a.ignore_border)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&d).map_err(|e| Error::invalid(e.to_string()))?
        );
        return Ok(0);
    }
    let units = if d.kind == "8-bit" {
        " (8-bit units)"
    } else {
        " (linear)"
    };
    println!(
        "{} vs {}: {} x {}, {}{}",
        d.a.display(),
        d.b.display(),
        d.width,
        d.height,
        d.kind,
        if d.ignore_border > 0 {
            format!(", {} pixels at each edge left out", d.ignore_border)
        } else {
            String::new()
        }
    );
    println!(
        "RMSE {:.6}{units}, max difference {} at ({}, {}), {} of {} pixels differ ({:.4}%)",
        d.rmse,
        short(d.max_diff),
        d.max_at.0,
        d.max_at.1,
        d.differing_pixels,
        d.pixels,
        100.0 * d.differing_share
    );
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn interpolation_in_log_log() {
        // y = 100 / x^2 through (1, 100), (10, 1).
        let c = [(1.0, 100.0), (10.0, 1.0)];
        let (y, e) = loglog_interp(&c, 10f64.sqrt()).unwrap();
        assert!((y - 10.0).abs() < 1e-9 && !e);
        let (y, e) = loglog_interp(&c, 100.0).unwrap();
        assert!((y - 0.01).abs() < 1e-12 && e);
    }

    #[test]
    fn errors_of_equal_and_shifted_films() {
        let mut a = Film::new(4, 2);
        let b = a.clone();
        assert_eq!(errors(&a, &b).unwrap(), (0.0, 0.0));
        for p in &mut a.pixels {
            *p += Vec3::splat(0.1);
        }
        let (rmse, rel) = errors(&a, &b).unwrap();
        assert!((rmse - 0.1).abs() < 1e-6);
        assert!((rel - 1.0).abs() < 1e-4);
        assert!(errors(&Film::new(2, 2), &b).is_err());
    }

    #[test]
    fn sampler_lists() {
        assert_eq!(
            parse_samplers("jitter, random,jitter").unwrap(),
            vec![
                Method::uniform(SamplerKind::Jitter),
                Method::uniform(SamplerKind::Random)
            ]
        );
        assert_eq!(
            parse_samplers("sobol,Sobol+variance").unwrap(),
            vec![
                Method::uniform(SamplerKind::Sobol),
                Method {
                    sampler: SamplerKind::Sobol,
                    variance: true
                }
            ]
        );
        assert!(parse_samplers("jitter+variance").is_err());
        assert!(parse_samplers("jitter,bogus").is_err());
        assert!(parse_samplers(",").is_err());
    }
}
