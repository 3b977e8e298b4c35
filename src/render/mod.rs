//! Rendering: a [`Scene`] to a [`Film`] of linear radiance, and the
//! `strahl render` command.
//!
//! ```text
//!  scene ──> SceneFeatures ──> accelerators (only those the scene needs)
//!                 │
//!                 └──> one monomorphised path: SceneGeom<M, S, B, P> (layers)
//!                      × Whitted::render::<TRANSPARENT, TEXTURES, DIST>
//!  tiles ──> primary wavefront ──> closest hits ──> shading ──> shadow wavefront
//!                  ^                                   │
//!                  └──── reflection / refraction ──────┘   (until max depth or empty)
//! ```
//!
//! - [`camera`]: the pinhole and the thin lens; [`sampling`]: pixel sample
//!   positions and the random numbers of distribution effects; [`filter`]:
//!   the reconstruction filters' weights.
//! - [`tracer`]: the accelerators per primitive kind and the combined
//!   intersector, one const flag per kind; [`motion`]: moving objects.
//! - [`integrator`]: the integrator ([`integrator::whitted`]), its shared
//!   wavefront loop ([`integrator::wavefront`]), the distribution effects
//!   ([`integrator::distribution`]) and adaptive sampling
//!   ([`integrator::adaptive`]).
//! - [`shading`], [`lights`]: the lecture's local illumination, mirror and
//!   refraction directions, light samples.
//! - [`offset`]: where secondary rays start (Wächter and Binder 2019).
//! - [`film`]: the image, mapped to 8-bit PNG (sRGB or the card's linear
//!   mapping) or kept as linear PFM (the files: [`crate::io::image`]).
//!
//! The settings a render reads (sampler, filter, adaptive sampling) are
//! the scene's ([`crate::scene::settings`]); [`sampling`] and [`filter`]
//! re-export them.

pub mod camera;
pub mod film;
pub mod filter;
pub mod integrator;
pub mod lights;
pub mod motion;
pub mod offset;
pub mod sampling;
pub mod shading;
pub mod surface;
pub mod tracer;

use crate::error::{Error, Result};
use crate::scene::{self, Scene};
use crate::trace::driver::time;
use crate::trace::driver::{default_threads, with_threads};
use crate::trace::stream::StreamPolicy;
use clap::Args;
pub use film::Film;
use film::ImageFormat;
use filter::{Filter, FilterKind};
use integrator::whitted::Whitted;
pub use integrator::whitted::{OffsetMode, RayCounts};
use sampling::{AdaptiveOptions, Interpolation, SamplerKind};
use std::path::PathBuf;
use tracer::{SceneAccel, with_tracer};

/// What to render: the scene's `[render]` settings, possibly overridden.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Image width, in pixels.
    pub width: u32,
    /// Image height, in pixels.
    pub height: u32,
    /// Samples per pixel (not used by adaptive sampling).
    pub spp: u32,
    /// Reflection and refraction bounces.
    pub max_depth: u32,
    /// Test every primitive layer (triangles, spheres, boxes, planes)
    /// whatever the scene has: for measuring what specialising saves.
    pub general_layers: bool,
    /// Run the general shading path (transparent shadows, refraction,
    /// textures) whatever the scene uses. The image is the same either way.
    pub general_shading: bool,
    /// Where secondary rays start.
    pub offset: OffsetMode,
    /// How wavefronts are traced: packets of 8 in tile order (`Packets`,
    /// the default: a tile's rays of one bounce and one light are neighbours,
    /// and this was the fastest on every scene in scenes/), packets when
    /// measured coherent and single rays otherwise (`Auto`), sorted into
    /// octant and Morton order first (`Sorted`), or single rays.
    pub policy: StreamPolicy,
    /// The per-pixel sample pattern (or adaptive sampling) and its seed.
    pub sampler: SamplerKind,
    /// The seed of the random samplers and distribution effects.
    pub seed: u64,
    /// The reconstruction filter.
    pub filter: Filter,
    /// Adaptive sampling's parameters (used with [`SamplerKind::Adaptive`]).
    pub adaptive: AdaptiveOptions,
    /// Run the distribution path (a lens sample, a time and an area sample
    /// per light for every sample) whatever the scene uses: for testing
    /// that a scene without those effects renders the same either way.
    pub general_distribution: bool,
}

impl RenderOptions {
    /// The scene's own settings.
    pub fn of(scene: &Scene) -> Self {
        let s = &scene.settings;
        RenderOptions {
            width: s.width,
            height: s.height,
            spp: s.spp,
            max_depth: s.max_depth,
            general_layers: false,
            general_shading: false,
            offset: OffsetMode::Robust,
            policy: StreamPolicy::Packets,
            sampler: s.sampler,
            seed: s.seed,
            filter: s.filter,
            adaptive: s.adaptive,
            general_distribution: false,
        }
    }
}

/// What a render measured.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RenderStats {
    /// Rays traced, by kind.
    pub rays: RayCounts,
    /// Seconds to build the accelerators.
    pub build_secs: f64,
    /// Seconds to trace and shade.
    pub render_secs: f64,
    /// Worker threads.
    pub threads: usize,
    /// The code path: the layers tested and the shading variant.
    pub path: String,
}

impl RenderStats {
    /// Rays traced per second, in millions.
    pub fn mrays_per_s(&self) -> f64 {
        self.rays.total() as f64 / self.render_secs.max(1e-12) / 1e6
    }
}

/// A rendered image and its statistics.
#[derive(Clone, Debug)]
pub struct RenderOutput {
    /// The linear radiance.
    pub film: Film,
    /// What the render measured.
    pub stats: RenderStats,
}

/// Render `scene` on the current rayon pool; `progress(k)` is called as
/// tiles finish (with the number finished since the last call), `tiles` is
/// told the total first.
pub fn render(
    scene: &Scene,
    opts: &RenderOptions,
    tiles: &dyn Fn(u64),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RenderOutput> {
    check(scene, opts)?;
    let (accel, build_secs) = time(|| SceneAccel::build(scene));
    let mut out = render_with(scene, &accel?, opts, tiles, progress)?;
    out.stats.build_secs = build_secs;
    Ok(out)
}

fn check(_scene: &Scene, opts: &RenderOptions) -> Result<()> {
    scene::check_limits(
        opts.width as u64,
        opts.height as u64,
        opts.spp as u64,
        opts.max_depth as u64,
    )?;
    if opts.sampler == SamplerKind::Adaptive && !opts.filter.is_pixel_box() {
        return Err(Error::invalid(
            "adaptive sampling reconstructs each pixel from its own interpolation: \
             a filter other than the 0.5-pixel box does not apply to it",
        ));
    }
    opts.adaptive.check(integrator::whitted::TILE)?;
    Ok(())
}

/// [`render`] with accelerators built before (by [`SceneAccel::build`] of
/// this scene), for rendering a scene several times; `build_secs` is 0.
pub fn render_with(
    scene: &Scene,
    accel: &SceneAccel,
    opts: &RenderOptions,
    tiles: &dyn Fn(u64),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RenderOutput> {
    check(scene, opts)?;
    let f = &scene.features;
    let layers = if opts.general_layers {
        [true; 4]
    } else {
        [f.triangles, f.spheres, f.boxes, f.planes]
    };
    let transparent = opts.general_shading || f.transparency;
    let textures = opts.general_shading || f.textures;
    let mut path: Vec<&str> = ["triangles", "spheres", "boxes", "planes"]
        .iter()
        .zip(layers)
        .filter(|x| x.1)
        .map(|x| *x.0)
        .collect();
    path.push(if transparent {
        "transparent shadows"
    } else {
        "any-hit shadows"
    });
    if textures {
        path.push("textures");
    }
    let dist = opts.general_distribution || f.distribution();
    if dist {
        path.push("distribution");
    }
    if accel.motion.is_some() {
        path.push("motion");
    }
    let sampler = sampling::Sampler::new(opts.sampler, opts.spp, opts.seed)?;
    let adaptive = (opts.sampler == SamplerKind::Adaptive).then_some(opts.adaptive);
    let threads = rayon::current_num_threads();
    let ((film, rays), render_secs) = time(|| {
        with_tracer(layers, accel, scene, |tracer| {
            let w = Whitted {
                scene,
                tracer,
                camera: camera::Camera::new(&scene.camera, opts.width, opts.height),
                width: opts.width,
                height: opts.height,
                spp: opts.spp,
                max_depth: opts.max_depth,
                offset: opts.offset,
                policy: opts.policy,
                sampler: &sampler,
                filter: opts.filter,
                adaptive,
                motion: accel.motion.as_ref(),
                shutter: scene.camera.shutter,
            };
            tiles(w.tile_count());
            match (transparent, textures, dist) {
                (false, false, false) => w.render::<false, false, false>(progress),
                (false, true, false) => w.render::<false, true, false>(progress),
                (true, false, false) => w.render::<true, false, false>(progress),
                (true, true, false) => w.render::<true, true, false>(progress),
                (false, false, true) => w.render::<false, false, true>(progress),
                (false, true, true) => w.render::<false, true, true>(progress),
                (true, false, true) => w.render::<true, false, true>(progress),
                (true, true, true) => w.render::<true, true, true>(progress),
            }
        })
    });
    Ok(RenderOutput {
        film,
        stats: RenderStats {
            rays,
            build_secs: 0.0,
            render_secs,
            threads,
            path: format!(
                "{} ({})",
                match (opts.general_layers, opts.general_shading) {
                    (false, false) => "specialised",
                    (true, true) => "general",
                    (true, false) => "general layers",
                    (false, true) => "general shading",
                },
                path.join(", ")
            ),
        },
    })
}

/// `strahl render`.
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// Scene file (TOML; see scenes/*.toml), or builtin:card / builtin:whitted (compiled in).
    #[arg(default_value = "builtin:card")]
    pub scene: PathBuf,
    /// Output image: .png (8-bit, as the scene's [film] says) or .pfm (linear radiance, HDR).
    #[arg(short, long, default_value = "strahl.png")]
    pub out: PathBuf,
    /// Also write the linear radiance to this HDR file (.pfm).
    #[arg(long)]
    pub hdr: Option<PathBuf>,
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
    /// How wavefronts are traced: packets (of 8 neighbouring rays, in tile
    /// order), auto (packets where a batch measures coherent, else ray by
    /// ray), sorted (octant and Morton order, then packets), single.
    #[arg(long, value_enum, default_value = "packets")]
    pub policy: StreamPolicy,
    /// Run the general code path (all primitive kinds, transparent shadows,
    /// textures, distribution sampling) instead of the one specialised to
    /// the scene: to measure what specialising saves.
    #[arg(long)]
    pub general: bool,
    /// Per-pixel sample pattern (default: the scene's, else hammersley):
    /// grid, random, poisson (disk), jitter, or adaptive refinement.
    #[arg(long, value_enum)]
    pub sampler: Option<SamplerKind>,
    /// Seed of the random samplers and distribution effects (default: the scene's, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Reconstruction filter (default: the scene's, else box).
    #[arg(long, value_enum)]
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
    /// Adaptive sampling: bilinear (centre ray against the interpolation) or constant (corners).
    #[arg(long, value_enum)]
    pub adaptive_interpolation: Option<Interpolation>,
}

impl Default for RenderArgs {
    /// What `strahl render` with no arguments does.
    fn default() -> Self {
        RenderArgs {
            scene: PathBuf::from("builtin:card"),
            out: PathBuf::from("strahl.png"),
            hdr: None,
            width: None,
            height: None,
            spp: None,
            threads: 0,
            max_depth: None,
            policy: StreamPolicy::Packets,
            general: false,
            sampler: None,
            seed: None,
            filter: None,
            filter_radius: None,
            adaptive_threshold: None,
            adaptive_start: None,
            adaptive_finer: None,
            adaptive_interpolation: None,
        }
    }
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
    ad.check(integrator::whitted::TILE)?;
    Ok(o)
}

/// Run `strahl render`: load, build, render with a progress bar on stderr
/// (hidden when stderr is not a terminal), write the image(s), print a
/// summary. Nothing is written when anything fails.
pub fn run(a: RenderArgs) -> Result<i32> {
    // Check the outputs before the work: a bad extension or a missing
    // directory should not cost a render.
    let mut outputs = vec![(a.out.clone(), ImageFormat::of(&a.out)?)];
    if let Some(h) = &a.hdr {
        if ImageFormat::of(h)? != ImageFormat::Pfm {
            return Err(Error::invalid(format!(
                "--hdr {}: the HDR output is a .pfm file",
                h.display()
            )));
        }
        outputs.push((h.clone(), ImageFormat::Pfm));
    }
    for (p, _) in &outputs {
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
    }
    let (scene, load_secs) = time(|| scene::load(&a.scene));
    let scene = scene?;
    let opts = options(&scene, &a)?;
    for n in &scene.notes {
        eprintln!("note: {n}");
    }
    let threads = if a.threads == 0 {
        default_threads()
    } else {
        a.threads
    };
    let bar =
        indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} tiles, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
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
    let s = &out.stats;
    let r = &s.rays;
    let names: Vec<String> = outputs.iter().map(|o| o.0.display().to_string()).collect();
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
        names.join(", "),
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
    Ok(0)
}
