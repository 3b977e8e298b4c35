//! Sharded renders: `strahl render SCENE --shard K/N -o part-K.strahl`
//! renders the tiles whose index is `K` mod `N` (interleaved, so that the
//! shards cost about the same) and writes their sums as a part file
//! ([`crate::io::part`], kind `render`); `strahl merge` checks that the
//! parts are one render's, all there once, adds them up in tile order and
//! resolves the image: the same calls as a render in one process makes
//! ([`super::render_with`]: [`Sums::assemble`], [`Sums::resolve`]), so the
//! merged image is that render's bit for bit.
//!
//! The header names what makes the image: the scene file's hash (FNV-1a
//! 64 of its bytes), the resolution, spp, depth, sampler, seed, filter,
//! adaptive parameters, the offset mode, the tile count and size, the
//! film's encoding (for the PNG written at the merge, which needs no scene
//! file), the precision of the sums (`f32`), the strahl version and the
//! shard `K/N`. The scene's path is there too, for messages; it is not
//! compared (shards may be run from different directories).
//!
//! The body, per tile of the shard in tile order: the tile's index, its
//! rectangle (`x0 y0 w h`, u32 each: every pixel its samples touch, the
//! tile padded by the filter's reach and clipped to the image), then per
//! pixel of the rectangle the red, green and blue weighted sums and the
//! weight (f32 each, little-endian).

use super::RenderOptions;
use super::film::{Film, Sums, TileSums};
use super::filter::{Filter, FilterKind};
use super::sampling::{Interpolation, SamplerKind};
use crate::error::{Error, Result};
use crate::io::part::{Part, Shard, check_set, read_part, write_part};
use crate::render::OffsetMode;
use crate::scene::settings::TILE;
use crate::scene::{Encoding, FilmSettings};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// The part kind of a sharded render.
pub const KIND: &str = "render";

/// The header of shard `shard` of a render of the scene at `scene_path`
/// (whose file hashes to `scene_hash`) with `opts`, its PNG encoded as
/// `film` says.
pub fn header(
    scene_path: &Path,
    scene_hash: u64,
    film: &FilmSettings,
    opts: &RenderOptions,
    shard: Shard,
) -> Vec<(String, String)> {
    let a = &opts.adaptive;
    let line = |k: &str, v: String| (k.to_string(), v.replace('\n', " "));
    vec![
        line("kind", KIND.into()),
        line("strahl", env!("CARGO_PKG_VERSION").into()),
        line("scene", scene_path.display().to_string()),
        line("scene-hash", format!("{scene_hash:016x}")),
        line("width", opts.width.to_string()),
        line("height", opts.height.to_string()),
        line("tile", TILE.to_string()),
        line(
            "tiles",
            super::tile_count(opts.width, opts.height).to_string(),
        ),
        line("spp", opts.spp.to_string()),
        line("max-depth", opts.max_depth.to_string()),
        line("sampler", opts.sampler.name().into()),
        line("seed", opts.seed.to_string()),
        line("filter", opts.filter.kind.name().into()),
        line("filter-radius", opts.filter.radius.to_string()),
        line("adaptive-start", a.start.to_string()),
        line("adaptive-finer", a.finer.to_string()),
        line("adaptive-threshold", a.threshold.to_string()),
        line("adaptive-interpolation", a.interpolation.name().into()),
        line(
            "offset",
            match opts.offset {
                OffsetMode::Robust => "robust".into(),
                OffsetMode::Epsilon(e) => format!("epsilon {e}"),
            },
        ),
        line(
            "encoding",
            match film.encoding {
                Encoding::Srgb => "srgb".into(),
                Encoding::Linear => "linear".into(),
            },
        ),
        line("exposure", film.exposure.to_string()),
        line("film-offset", film.offset.to_string()),
        line("wrap", film.wrap.to_string()),
        line("precision", "f32".into()),
        line("shard", shard.to_string()),
    ]
}

/// The body of a part: the tiles' rectangles and sums (module docs).
pub fn body(tiles: &[TileSums]) -> Vec<u8> {
    let px: usize = tiles.iter().map(|t| t.sum.len()).sum();
    let mut out = Vec::with_capacity(tiles.len() * 20 + px * 16);
    for t in tiles {
        for v in [t.tile, t.x0, t.y0, t.w, t.h] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for (s, w) in t.sum.iter().zip(&t.wsum) {
            for v in [s.x, s.y, s.z, *w] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    out
}

/// Write a shard's part file atomically (a shard run again replaces its
/// own part, nothing else).
pub fn write(path: &Path, header: &[(String, String)], tiles: &[TileSums]) -> Result<()> {
    write_part(path, header, &body(tiles))
}

/// The merged image and what it was merged from.
#[derive(Clone, Debug)]
pub struct Merged {
    /// The image, as the render in one process makes it.
    pub film: Film,
    /// How its PNG is encoded (from the header).
    pub film_settings: FilmSettings,
    /// The number of shards.
    pub shards: u32,
    /// The image's tile count.
    pub tiles: u64,
    /// The scene's path, as the first part names it.
    pub scene: String,
}

/// What a part's header says about the image's geometry.
struct Geometry {
    width: u32,
    height: u32,
    tiles: u64,
    reach: u32,
    splat: bool,
}

fn geometry(p: &Part) -> Result<Geometry> {
    let width: u32 = p.parse("width")?;
    let height: u32 = p.parse("height")?;
    crate::scene::check_limits(width as u64, height as u64, 1, 0)
        .map_err(|e| Error::format(&p.path, format!("the header's size: {e}")))?;
    let tiles: u64 = p.parse("tiles")?;
    let tile: u32 = p.parse("tile")?;
    if tile != TILE || tiles != super::tile_count(width, height) {
        return Err(Error::format(
            &p.path,
            format!(
                "the header's tiles ({tiles} of {tile} px) do not fit {width} x {height} in tiles of {TILE} px"
            ),
        ));
    }
    let kind: FilterKind = p.parse("filter")?;
    let radius: f32 = p.parse("filter-radius")?;
    let filter = Filter::new(kind, Some(radius))
        .map_err(|e| Error::format(&p.path, format!("the header's filter: {e}")))?;
    let sampler: SamplerKind = p.parse("sampler")?;
    let _: Interpolation = p.parse("adaptive-interpolation")?;
    // What the merge does not use is still checked to be there and valid:
    // a part without it was not written by `strahl render --shard`.
    let _: u32 = p.parse("spp")?;
    let _: u32 = p.parse("max-depth")?;
    let _: u64 = p.parse("seed")?;
    let _: u32 = p.parse("adaptive-start")?;
    let _: u32 = p.parse("adaptive-finer")?;
    let _: f32 = p.parse("adaptive-threshold")?;
    p.get("scene-hash")?;
    p.get("strahl")?;
    p.get("offset")?;
    let precision = p.get("precision")?;
    if precision != "f32" {
        return Err(Error::format(
            &p.path,
            format!("precision '{precision}': this strahl writes and reads f32 sums"),
        ));
    }
    Ok(Geometry {
        width,
        height,
        tiles,
        reach: filter.reach(),
        splat: sampler != SamplerKind::Adaptive && !filter.is_pixel_box(),
    })
}

fn film_settings(p: &Part) -> Result<FilmSettings> {
    let encoding = match p.get("encoding")? {
        "srgb" => Encoding::Srgb,
        "linear" => Encoding::Linear,
        e => {
            return Err(Error::format(
                &p.path,
                format!("the header's encoding '{e}' is neither srgb nor linear"),
            ));
        }
    };
    Ok(FilmSettings {
        encoding,
        exposure: p.parse("exposure")?,
        offset: p.parse("film-offset")?,
        wrap: p.parse("wrap")?,
    })
}

/// The rectangle tile `id` of `g` covers in a part.
fn rect(g: &Geometry, id: u32) -> [u32; 4] {
    let across = g.width.div_ceil(TILE);
    let (x0, y0) = ((id % across) * TILE, (id / across) * TILE);
    let (x1, y1) = ((x0 + TILE).min(g.width), (y0 + TILE).min(g.height));
    if g.splat {
        let (bx, by) = (x0.saturating_sub(g.reach), y0.saturating_sub(g.reach));
        [
            bx,
            by,
            (x1 + g.reach).min(g.width) - bx,
            (y1 + g.reach).min(g.height) - by,
        ]
    } else {
        [x0, y0, x1 - x0, y1 - y0]
    }
}

/// The tiles of one part, checked against its header: exactly the tiles
/// its shard owns, in order, each with the rectangle the header implies.
fn tiles_of(p: &Part, g: &Geometry) -> Result<Vec<TileSums>> {
    let shard = p.shard()?;
    let mut b = p.body();
    let mut out = Vec::new();
    for id in (0..g.tiles).filter(|&i| shard.owns(i)) {
        let id = id as u32;
        if b.done() {
            return Err(b.error(format!(
                "the body ends before tile {id} (shard {shard} of {} tiles)",
                g.tiles
            )));
        }
        let at = b.offset();
        let got = b.u32("a tile index")?;
        if got != id {
            return Err(Error::format(
                &p.path,
                format!("tile {got} at byte {at}, where shard {shard}'s next tile is {id}"),
            ));
        }
        let r = [
            b.u32("a rectangle")?,
            b.u32("a rectangle")?,
            b.u32("a rectangle")?,
            b.u32("a rectangle")?,
        ];
        let want = rect(g, id);
        if r != want {
            return Err(Error::format(
                &p.path,
                format!(
                    "tile {id} at byte {at} covers {r:?}, the header implies {want:?} (x0 y0 w h)"
                ),
            ));
        }
        let n = r[2] as usize * r[3] as usize;
        let v = b.f32s(n * 4, "the tile's sums")?;
        let mut t = TileSums::new(id, r[0], r[1], r[2], r[3]);
        for (k, c) in v.chunks_exact(4).enumerate() {
            t.sum[k] = Vec3::new(c[0], c[1], c[2]);
            t.wsum[k] = c[3];
        }
        out.push(t);
    }
    if !b.done() {
        return Err(b.error("bytes after the shard's last tile"));
    }
    Ok(out)
}

/// Read the parts, check that they are the shards of one render, each
/// once and all there, and merge them: the image the render in one process
/// makes, bit for bit. Nothing is written here; an error names the file
/// and what is wrong, missing, doubled or mismatched.
pub fn merge(paths: &[PathBuf]) -> Result<Merged> {
    if paths.is_empty() {
        return Err(Error::invalid("strahl merge: no part files given"));
    }
    let parts: Vec<Part> = paths.iter().map(|p| read_part(p)).collect::<Result<_>>()?;
    let ordered = check_set(&parts, KIND, &["scene"])?;
    let first = ordered[0];
    let g = geometry(first)?;
    let film_settings = film_settings(first)?;
    let mut tiles: Vec<TileSums> = Vec::with_capacity(g.tiles as usize);
    for p in &ordered {
        tiles.extend(tiles_of(p, &g)?);
    }
    tiles.sort_by_key(|t| t.tile);
    let film = Sums::assemble(g.width, g.height, &tiles).resolve();
    Ok(Merged {
        film,
        film_settings,
        shards: ordered.len() as u32,
        tiles: g.tiles,
        scene: first.get("scene")?.to_string(),
    })
}
