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
//!   mapping) or kept as linear PFM (the files: [`crate::io::image`]); the
//!   tiles' unnormalised sums it is assembled from.
//! - [`shard`]: a share of the tiles (`--shard K/N`) written as a part
//!   file, and the merge of the parts into the image a render in one
//!   process makes, bit for bit.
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
pub mod shard;
pub mod surface;
pub mod tracer;

use crate::error::{Error, Result};
pub use crate::io::part::Shard;
use crate::scene::settings::Allocation;
use crate::scene::settings::TILE;
use crate::scene::{self, Scene};
use crate::trace::driver::time;
use crate::trace::stream::StreamPolicy;
pub use film::Film;
use film::{Sums, TileSums};
use filter::Filter;
use integrator::whitted::Whitted;
pub use integrator::whitted::{OffsetMode, RayCounts};
use sampling::{AdaptiveOptions, SamplerKind};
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
    /// How the samples are shared among the pixels: `spp` each, or `spp`
    /// on average by the noise a pilot pass measures.
    pub allocation: Allocation,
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
            allocation: s.allocation,
        }
    }
}

/// The tiles of a `width x height` image ([`TILE`] x [`TILE`] pixels each).
pub fn tile_count(width: u32, height: u32) -> u64 {
    width.div_ceil(TILE) as u64 * height.div_ceil(TILE) as u64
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
    /// Variance allocation: how the samples were shared.
    pub allocation: Option<integrator::allocate::Spread>,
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
    opts.allocation.check(opts.sampler, opts.spp)?;
    Ok(())
}

/// [`render`] with accelerators built before (by [`SceneAccel::build`] of
/// this scene), for rendering a scene several times; `build_secs` is 0.
/// The image is [`render_shard_with`] of every tile, assembled in tile
/// order and resolved: the same calls as `strahl merge` makes of the
/// shards' parts ([`shard::merge`]).
pub fn render_with(
    scene: &Scene,
    accel: &SceneAccel,
    opts: &RenderOptions,
    tiles: &dyn Fn(u64),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RenderOutput> {
    let part = render_shard_with(scene, accel, opts, Shard::ALL, tiles, progress)?;
    Ok(RenderOutput {
        film: Sums::assemble(opts.width, opts.height, &part.tiles).resolve(),
        stats: part.stats,
    })
}

/// A shard's share of a render: its tiles' sums, in tile order.
#[derive(Clone, Debug)]
pub struct PartialOutput {
    /// The sums of the shard's tiles (those whose index is `k` mod `n`).
    pub tiles: Vec<TileSums>,
    /// The image's tile count.
    pub tile_count: u64,
    /// What the render measured.
    pub stats: RenderStats,
}

/// [`render_shard_with`], building the accelerators first.
pub fn render_shard(
    scene: &Scene,
    opts: &RenderOptions,
    shard: Shard,
    tiles: &dyn Fn(u64),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<PartialOutput> {
    check(scene, opts)?;
    let (accel, build_secs) = time(|| SceneAccel::build(scene));
    let mut out = render_shard_with(scene, &accel?, opts, shard, tiles, progress)?;
    out.stats.build_secs = build_secs;
    Ok(out)
}

/// The tiles of `shard` (those whose index is `k` mod `n`, `n` at most the
/// tile count), rendered; `tiles` is told their number first.
pub fn render_shard_with(
    scene: &Scene,
    accel: &SceneAccel,
    opts: &RenderOptions,
    shard: Shard,
    tiles: &dyn Fn(u64),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<PartialOutput> {
    check(scene, opts)?;
    let tile_count = tile_count(opts.width, opts.height);
    if shard.n as u64 > tile_count {
        return Err(Error::invalid(format!(
            "--shard {shard}: {} shards of a {} x {} image of {tile_count} tiles ({TILE} x {TILE}) leave some empty: at most {tile_count}",
            shard.n, opts.width, opts.height
        )));
    }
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
    let variance = matches!(opts.allocation, Allocation::Variance { .. });
    if variance && shard != Shard::ALL {
        return Err(Error::invalid(format!(
            "--shard {shard}: variance allocation shares the samples over the whole image \
             (from a pilot pass over every pixel), so it cannot be split into shards"
        )));
    }
    // Variance allocation: the pattern is made for the most samples a
    // pixel can get (the Sobol index shuffle spans that block).
    let cap = opts.allocation.cap_for(opts.spp, scene::limits::MAX_SPP);
    let sampler = sampling::Sampler::new(opts.sampler, cap, opts.seed)?;
    let adaptive = (opts.sampler == SamplerKind::Adaptive).then_some(opts.adaptive);
    let threads = rayon::current_num_threads();
    let mut spread = None;
    let ((parts, rays), render_secs) = time(|| {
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
            tiles((0..tile_count).filter(|&i| shard.owns(i)).count() as u64);
            // Variance allocation: the pilot's samples per pixel and the cap.
            let alloc = variance.then(|| (opts.allocation.pilot_for(opts.spp), cap));
            let (p, sp) = (progress, &mut spread);
            match (transparent, textures, dist) {
                (false, false, false) => w.render_part::<false, false, false>(shard, alloc, p, sp),
                (false, true, false) => w.render_part::<false, true, false>(shard, alloc, p, sp),
                (true, false, false) => w.render_part::<true, false, false>(shard, alloc, p, sp),
                (true, true, false) => w.render_part::<true, true, false>(shard, alloc, p, sp),
                (false, false, true) => w.render_part::<false, false, true>(shard, alloc, p, sp),
                (false, true, true) => w.render_part::<false, true, true>(shard, alloc, p, sp),
                (true, false, true) => w.render_part::<true, false, true>(shard, alloc, p, sp),
                (true, true, true) => w.render_part::<true, true, true>(shard, alloc, p, sp),
            }
        })
    });
    Ok(PartialOutput {
        tiles: parts,
        tile_count,
        stats: RenderStats {
            rays,
            build_secs: 0.0,
            render_secs,
            threads,
            allocation: spread,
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
