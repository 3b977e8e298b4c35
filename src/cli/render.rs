//! `strahl render`: the command line's overrides of a scene's settings,
//! and the command itself (load, build, render with a progress bar, write
//! the images atomically, print the summary).

use crate::error::{Error, Result};
use crate::io::part::Shard;
use crate::render::film::ImageFormat;
use crate::render::filter::{Filter, FilterKind};
use crate::render::sampling::{Interpolation, SamplerKind};
use crate::render::{RenderOptions, render, render_shard, shard};
use crate::scene::settings::Allocation;
use crate::scene::settings::TILE;
use crate::scene::{self, Scene};
use crate::trace::driver::{default_threads, time, with_threads};
use crate::trace::stream::StreamPolicy;
use clap::Args;
use std::path::PathBuf;

/// `strahl render`.
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// Scene file (TOML; see scenes/*.toml), or builtin:card / builtin:whitted (compiled in).
    #[arg(default_value = "builtin:card")]
    pub scene: PathBuf,
    /// Output image: .png (8-bit, as the scene's [film] says) or .pfm (linear radiance, HDR);
    /// with --shard a part file, .strahl.
    #[arg(short, long, default_value = "strahl.png")]
    pub out: PathBuf,
    /// Render only the tiles whose index is K mod N and write their sums as a part file
    /// (-o part-K.strahl) for `strahl merge`.
    #[arg(long, value_name = "K/N", value_parser = super::parse_shard)]
    pub shard: Option<Shard>,
    /// Also write the linear radiance to this HDR file (.pfm).
    #[arg(long)]
    pub hdr: Option<PathBuf>,
    /// Variance allocation: also write each pixel's sample count as a grey
    /// PNG (white: the most any pixel got).
    #[arg(long, value_name = "OUT.png")]
    pub spp_map: Option<PathBuf>,
    /// Image width (default: the scene's; the height follows the scene's aspect unless given).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height (default: the scene's; the width follows the scene's aspect unless given).
    #[arg(long)]
    pub height: Option<u32>,
    /// Samples per pixel (default: the scene's).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Reflection and refraction bounces (default: the scene's).
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// The mesh BVH's spatial splits (SBVH): up to this share of the triangle count again
    /// as extra references (default: the scene's `spatial_splits`, else 0). The image is the
    /// same; only the time changes.
    #[arg(long, value_name = "SHARE")]
    pub spatial_splits: Option<f32>,
    /// How wavefronts are traced: packets (of 8 neighbouring rays, in tile
    /// order), auto (packets where a batch measures coherent, else ray by
    /// ray), sorted (octant and Morton order, then packets), single.
    #[arg(long, default_value = "packets", value_parser = super::named::<StreamPolicy>())]
    pub policy: StreamPolicy,
    /// Run the general code path (all primitive kinds, transparent shadows,
    /// textures, distribution sampling) instead of the one specialised to
    /// the scene: to measure what specialising saves.
    #[arg(long)]
    pub general: bool,
    /// Per-pixel sample pattern (default: the scene's, else hammersley):
    /// grid, random, poisson (disk), jitter, hammersley, sobol
    /// (Owen-scrambled), or adaptive refinement.
    #[arg(long, value_parser = super::named::<SamplerKind>())]
    pub sampler: Option<SamplerKind>,
    /// Seed of the random samplers and distribution effects (default: the scene's, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// How the samples are shared among the pixels (default: the scene's, else uniform):
    /// uniform (--spp in every pixel) or variance (--spp on average, more where a pilot
    /// pass measures more noise; needs --sampler sobol or random).
    #[arg(long, value_parser = ["uniform", "variance"])]
    pub allocation: Option<String>,
    /// Variance allocation: the pilot pass's samples per pixel, 2..=spp (default: the
    /// scene's `pilot_spp`, else the largest power of two up to spp / 3, within 2..=16).
    #[arg(long)]
    pub pilot_spp: Option<u32>,
    /// Reconstruction filter (default: the scene's, else box).
    #[arg(long, value_parser = super::named::<FilterKind>())]
    pub filter: Option<FilterKind>,
    /// Filter radius in pixels (default: 0.5 box, 1 tent, 1.5 gaussian).
    #[arg(long)]
    pub filter_radius: Option<f32>,
    /// Adaptive sampling: the largest colour difference left unrefined.
    #[arg(long)]
    pub adaptive_threshold: Option<f32>,
    /// Adaptive sampling: the starting grid's cell side in pixels (power of two, <= 16).
    #[arg(long)]
    pub adaptive_start: Option<u32>,
    /// Adaptive sampling: refinement levels below the pixel (0..=4).
    #[arg(long)]
    pub adaptive_finer: Option<u32>,
    /// Adaptive sampling: bilinear (centre ray against the interpolation), constant (corners) or povray (corners, POV-Ray's +AM2 test).
    #[arg(long, value_parser = super::named::<Interpolation>())]
    pub adaptive_interpolation: Option<Interpolation>,
}

impl Default for RenderArgs {
    /// What `strahl render` with no arguments does.
    fn default() -> Self {
        RenderArgs {
            scene: PathBuf::from("builtin:card"),
            out: PathBuf::from("strahl.png"),
            shard: None,
            hdr: None,
            spp_map: None,
            width: None,
            height: None,
            spp: None,
            threads: 0,
            max_depth: None,
            spatial_splits: None,
            policy: StreamPolicy::Packets,
            general: false,
            sampler: None,
            seed: None,
            allocation: None,
            pilot_spp: None,
            filter: None,
            filter_radius: None,
            adaptive_threshold: None,
            adaptive_start: None,
            adaptive_finer: None,
            adaptive_interpolation: None,
        }
    }
}

/// The command line's overrides of how the scene's structures are built.
fn build_overrides(scene: &mut Scene, a: &RenderArgs) -> Result<()> {
    if let Some(f) = a.spatial_splits {
        if !(0.0..=crate::accel::build::SPATIAL_MAX).contains(&f) {
            return Err(Error::invalid(format!(
                "--spatial-splits {f} is not a share 0..={}",
                crate::accel::build::SPATIAL_MAX
            )));
        }
        scene.settings.spatial_splits = f;
    }
    Ok(())
}

/// Options from the scene and the command line's overrides.
pub fn options(scene: &Scene, a: &RenderArgs) -> Result<RenderOptions> {
    let mut o = RenderOptions::of(scene);
    let (sw, sh) = (o.width as u64, o.height as u64);
    let (w, h) = match (a.width, a.height) {
        (Some(w), Some(h)) => (w as u64, h as u64),
        (Some(w), None) => (w as u64, ((w as u64 * sh + sw / 2) / sw).max(1)),
        (None, Some(h)) => (((h as u64 * sw + sh / 2) / sh).max(1), h as u64),
        (None, None) => (sw, sh),
    };
    let spp = a.spp.map_or(o.spp as u64, |s| s as u64);
    let depth = a.max_depth.map_or(o.max_depth as u64, |d| d as u64);
    scene::check_limits(w, h, spp, depth)?;
    (o.width, o.height, o.spp, o.max_depth) = (w as u32, h as u32, spp as u32, depth as u32);
    o.policy = a.policy;
    o.general_layers = a.general;
    o.general_shading = a.general;
    o.general_distribution = a.general;
    if let Some(k) = a.sampler {
        o.sampler = k;
    }
    if let Some(seed) = a.seed {
        o.seed = seed;
    }
    let scene_pilot = match o.allocation {
        Allocation::Variance { pilot } => pilot,
        Allocation::Uniform => 0,
    };
    match a.allocation.as_deref() {
        Some("uniform") => o.allocation = Allocation::Uniform,
        Some(_) => {
            o.allocation = Allocation::Variance {
                pilot: a.pilot_spp.unwrap_or(scene_pilot),
            }
        }
        None => {
            if let (Some(p), Allocation::Variance { .. }) = (a.pilot_spp, o.allocation) {
                o.allocation = Allocation::Variance { pilot: p };
            }
        }
    }
    if a.pilot_spp.is_some() && o.allocation == Allocation::Uniform {
        return Err(Error::invalid(
            "--pilot-spp is the pilot pass of variance allocation: add --allocation variance",
        ));
    }
    // A scene's pilot may exceed a smaller --spp: it is checked with the
    // options' spp.
    o.allocation.check(o.sampler, o.spp)?;
    if a.filter.is_some() || a.filter_radius.is_some() {
        let kind = a.filter.unwrap_or(o.filter.kind);
        let radius = if a.filter.is_some() && a.filter_radius.is_none() {
            None
        } else {
            a.filter_radius.or(Some(o.filter.radius))
        };
        o.filter = Filter::new(kind, radius)?;
    }
    let ad = &mut o.adaptive;
    ad.threshold = a.adaptive_threshold.unwrap_or(ad.threshold);
    ad.start = a.adaptive_start.unwrap_or(ad.start);
    ad.finer = a.adaptive_finer.unwrap_or(ad.finer);
    ad.interpolation = a.adaptive_interpolation.unwrap_or(ad.interpolation);
    ad.check(TILE)?;
    Ok(o)
}

/// Run `strahl render`: load, build, render with a progress bar on stderr
/// (hidden when stderr is not a terminal), write the image(s), print a
/// summary. Nothing is written when anything fails.
pub fn run(a: RenderArgs) -> Result<i32> {
    let is_part = a.out.extension().is_some_and(|e| e == "strahl");
    if a.shard.is_some() || is_part {
        return run_shard(a);
    }
    // Check the outputs before the work: a bad extension or a missing
    // directory should not cost a render.
    let outputs = image_outputs(&a.out, a.hdr.as_ref())?;
    if let Some(m) = &a.spp_map {
        if ImageFormat::of(m)? != ImageFormat::Png {
            return Err(Error::invalid(format!(
                "--spp-map {}: the sample map is a .png file",
                m.display()
            )));
        }
        check_dir(m)?;
    }
    let (scene, load_secs) = time(|| scene::load(&a.scene));
    let mut scene = scene?;
    build_overrides(&mut scene, &a)?;
    let opts = options(&scene, &a)?;
    if a.spp_map.is_some() && opts.allocation == Allocation::Uniform {
        return Err(Error::invalid(
            "--spp-map shows how variance allocation shared the samples: add --allocation variance",
        ));
    }
    for n in &scene.notes {
        eprintln!("note: {n}");
    }
    let threads = threads(a.threads);
    let bar = progress_bar();
    let out = with_threads(threads, || {
        render(&scene, &opts, &|n| bar.set_length(n), &|k| bar.inc(k))
    })??;
    bar.finish_and_clear();
    for (p, fmt) in &outputs {
        match fmt {
            ImageFormat::Png => out.film.write_png(p, &scene.film)?,
            ImageFormat::Pfm => out.film.write_pfm(p)?,
        }
    }
    let mut names: Vec<String> = outputs.iter().map(|o| o.0.display().to_string()).collect();
    if let (Some(m), Some(sp)) = (&a.spp_map, &out.stats.allocation) {
        crate::io::image::write_png_rgb8(m, opts.width, opts.height, &sp.map_rgb8())?;
        names.push(m.display().to_string());
    }
    summary(&names.join(", "), &scene, &opts, &out.stats, load_secs);
    Ok(0)
}

/// The output's directory must exist.
/// The image outputs of `-o OUT [--hdr HDR]`, checked before any work: a
/// known image format for `out`, a `.pfm` for the HDR output, and existing
/// directories for both.
pub(super) fn image_outputs(
    out: &std::path::Path,
    hdr: Option<&PathBuf>,
) -> Result<Vec<(PathBuf, ImageFormat)>> {
    let mut outputs = vec![(out.to_path_buf(), ImageFormat::of(out)?)];
    if let Some(h) = hdr {
        if ImageFormat::of(h)? != ImageFormat::Pfm {
            return Err(Error::invalid(format!(
                "--hdr {}: the HDR output is a .pfm file",
                h.display()
            )));
        }
        outputs.push((h.clone(), ImageFormat::Pfm));
    }
    for (p, _) in &outputs {
        check_dir(p)?;
    }
    Ok(outputs)
}

pub(super) fn check_dir(p: &std::path::Path) -> Result<()> {
    if let Some(dir) = p.parent()
        && !dir.as_os_str().is_empty()
        && !dir.is_dir()
    {
        return Err(Error::invalid(format!(
            "{}: the directory {} does not exist",
            p.display(),
            dir.display()
        )));
    }
    Ok(())
}

fn threads(n: usize) -> usize {
    if n == 0 { default_threads() } else { n }
}

fn progress_bar() -> indicatif::ProgressBar {
    let bar =
        indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} tiles, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// `strahl render --shard K/N -o PART.strahl`: the shard's tiles, written
/// as a part file for `strahl merge` (a `.strahl` output without --shard is
/// shard 0/1, the whole image's sums).
fn run_shard(a: RenderArgs) -> Result<i32> {
    let shard = a.shard.unwrap_or(Shard::ALL);
    if a.out.extension().is_none_or(|e| e != "strahl") {
        return Err(Error::invalid(format!(
            "-o {}: a shard's output is a part file, .strahl (the image comes from `strahl merge`)",
            a.out.display()
        )));
    }
    if let Some(h) = &a.hdr {
        return Err(Error::invalid(format!(
            "--hdr {}: a shard writes a part file only; give --hdr to `strahl merge`",
            h.display()
        )));
    }
    if a.spp_map.is_some() {
        return Err(Error::invalid(
            "--spp-map: variance allocation is not split into shards",
        ));
    }
    check_dir(&a.out)?;
    let (loaded, load_secs) = time(|| scene::load_hashed(&a.scene));
    let (mut scene, hash) = loaded?;
    build_overrides(&mut scene, &a)?;
    let opts = options(&scene, &a)?;
    for n in &scene.notes {
        eprintln!("note: {n}");
    }
    let bar = progress_bar();
    let out = with_threads(threads(a.threads), || {
        render_shard(&scene, &opts, shard, &|n| bar.set_length(n), &|k| {
            bar.inc(k)
        })
    })??;
    bar.finish_and_clear();
    let header = shard::header(&a.scene, hash, &scene.film, &opts, shard);
    let (written, write_secs) = time(|| shard::write(&a.out, &header, &out.tiles));
    written?;
    summary(
        &format!(
            "{} (shard {shard}: {} of {} tiles)",
            a.out.display(),
            out.tiles.len(),
            out.tile_count
        ),
        &scene,
        &opts,
        &out.stats,
        load_secs,
    );
    println!("part: written in {write_secs:.3} s");
    Ok(0)
}

/// Print what a render did.
fn summary(
    names: &str,
    scene: &Scene,
    opts: &RenderOptions,
    s: &crate::render::RenderStats,
    load_secs: f64,
) {
    let r = &s.rays;
    let sampling = if opts.sampler == SamplerKind::Adaptive {
        let a = &opts.adaptive;
        format!(
            "adaptive ({:?}, start {} px, down to 1/{} px, threshold {}: {:.2} primary rays per pixel)",
            a.interpolation,
            a.start,
            1u32 << a.finer,
            a.threshold,
            r.primary as f64 / (opts.width as f64 * opts.height as f64)
        )
        .to_lowercase()
    } else if let Some(sp) = &s.allocation {
        format!(
            "{} spp on average ({}, variance allocation: pilot {}, {}..={} per pixel of at most {}), {} filter {} px",
            opts.spp,
            opts.sampler.name(),
            sp.pilot,
            sp.min,
            sp.max,
            sp.cap,
            opts.filter.kind.name(),
            opts.filter.radius
        )
    } else {
        format!(
            "{} spp ({}), {} filter {} px",
            opts.spp,
            opts.sampler.name(),
            opts.filter.kind.name(),
            opts.filter.radius
        )
    };
    println!(
        "{}: {} x {}, {}, depth {}, {} primitives, {} threads",
        names,
        opts.width,
        opts.height,
        sampling,
        opts.max_depth,
        scene.primitive_count(),
        s.threads
    );
    println!("features: {}", scene.features);
    println!("path: {}", s.path);
    println!(
        "time: load {:.3} s, build {:.3} s, render {:.3} s",
        load_secs, s.build_secs, s.render_secs
    );
    println!(
        "rays: {} primary, {} shadow, {} reflection, {} refraction, {} in all{}; {:.2} Mrays/s",
        r.primary,
        r.shadow,
        r.reflection,
        r.refraction,
        r.total(),
        if r.dropped > 0 {
            format!(" ({} dropped at the wavefront limit)", r.dropped)
        } else {
            String::new()
        },
        s.mrays_per_s()
    );
}
