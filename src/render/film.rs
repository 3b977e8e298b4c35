//! The film: linear radiance per pixel, written as an 8-bit PNG (the sRGB
//! curve, or the card program's linear mapping) or as a PFM (32-bit float
//! RGB, the linear radiance itself). The files are read and written by
//! [`crate::io::image`] (atomically: never half-written); the film maps
//! radiance to bytes as the scene's `[film]` says.
//!
//! Before it is an image, a render is a set of [`TileSums`]: per tile, the
//! unnormalised weighted sums of radiance and the sums of filter weights
//! over every pixel its samples touch (a splatting filter reaches past the
//! tile's border). [`Sums::assemble`] adds them up in tile order and
//! [`Sums::resolve`] divides: a render in one process and the merge of its
//! shards (`strahl merge`) both go through these two calls, so their
//! images are the same bit for bit.

use crate::error::Result;
use crate::io::image;
use crate::render::filter::Filter;
use crate::scene::{Encoding, FilmSettings};
use glam::{Vec2, Vec3};
use std::path::Path;

pub use crate::io::image::ImageFormat;

/// Linear radiance, row by row from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` pixels.
    pub pixels: Vec<Vec3>,
}

/// The sRGB transfer curve of a linear value in `[0, 1]`.
#[inline]
pub fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// One 8-bit channel of linear radiance `v` under `film`.
#[inline]
pub fn to_byte(v: f32, film: &FilmSettings) -> u8 {
    let x = v * film.exposure;
    match film.encoding {
        Encoding::Srgb => {
            let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
            (srgb_encode(x) * 255.0 + 0.5) as u8
        }
        // As the card: (int) of the value, clamped, or wrapped modulo 256
        // as the card's printf("%c", (int) v) does.
        Encoding::Linear => {
            let b = film.offset + 255.0 * x;
            if b.is_nan() {
                0
            } else if film.wrap && b.is_finite() {
                (b.trunc() as i64).rem_euclid(256) as u8
            } else {
                b.clamp(0.0, 255.0) as u8
            }
        }
    }
}

impl Film {
    /// A black film of `width x height`.
    pub fn new(width: u32, height: u32) -> Self {
        Film {
            width,
            height,
            pixels: vec![Vec3::ZERO; width as usize * height as usize],
        }
    }

    /// The pixel at column `x`, row `y` (from the top).
    #[inline]
    pub fn get(&self, x: u32, y: u32) -> Vec3 {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// The image as 8-bit RGB, row by row from the top.
    pub fn to_rgb8(&self, film: &FilmSettings) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.pixels.len() * 3);
        for p in &self.pixels {
            out.extend([to_byte(p.x, film), to_byte(p.y, film), to_byte(p.z, film)]);
        }
        out
    }

    /// Write by the path's extension (see [`ImageFormat`]).
    pub fn write(&self, path: &Path, film: &FilmSettings) -> Result<()> {
        match ImageFormat::of(path)? {
            ImageFormat::Png => self.write_png(path, film),
            ImageFormat::Pfm => self.write_pfm(path),
        }
    }

    /// Write the image as an 8-bit PNG, encoded as `film` says.
    pub fn write_png(&self, path: &Path, film: &FilmSettings) -> Result<()> {
        image::write_png_rgb8(path, self.width, self.height, &self.to_rgb8(film))
    }

    /// Write the linear radiance as a portable float map
    /// ([`image::write_pfm`]).
    pub fn write_pfm(&self, path: &Path) -> Result<()> {
        image::write_pfm(path, self.width, self.height, &self.pixels)
    }
}

/// Read a PFM written by [`Film::write_pfm`] (or any little-endian colour
/// PFM); a malformed file is an error naming it ([`image::read_pfm`]).
pub fn read_pfm(path: &Path) -> Result<Film> {
    image::read_pfm(path).map(Film::from)
}

impl From<image::RgbF32> for Film {
    fn from(img: image::RgbF32) -> Film {
        Film {
            width: img.width,
            height: img.height,
            pixels: img.pixels,
        }
    }
}

/// One tile's contributions: the weighted sums of radiance and of filter
/// weights over the pixels its samples touch (a rectangle of the image:
/// the tile, padded by the filter's reach where it splats, clipped).
#[derive(Clone, Debug, PartialEq)]
pub struct TileSums {
    /// The tile's index, row by row from the top left.
    pub tile: u32,
    /// The left column of the rectangle.
    pub x0: u32,
    /// The top row of the rectangle.
    pub y0: u32,
    /// Width of the rectangle.
    pub w: u32,
    /// Height of the rectangle.
    pub h: u32,
    /// `w * h` sums of weighted radiance, row by row.
    pub sum: Vec<Vec3>,
    /// `w * h` sums of weights.
    pub wsum: Vec<f32>,
}

impl TileSums {
    /// Zero sums over the rectangle `x0, y0, w, h`.
    pub fn new(tile: u32, x0: u32, y0: u32, w: u32, h: u32) -> Self {
        let n = w as usize * h as usize;
        TileSums {
            tile,
            x0,
            y0,
            w,
            h,
            sum: vec![Vec3::ZERO; n],
            wsum: vec![0.0; n],
        }
    }

    /// Add the sample `l` at film position `p` to every pixel of the
    /// rectangle within the filter's radius.
    #[inline]
    pub fn splat(&mut self, f: &Filter, p: Vec2, l: Vec3) {
        let r = f.radius;
        let (xa, xb) = (
            (p.x - 0.5 - r).ceil() as i64,
            (p.x - 0.5 + r).floor() as i64,
        );
        let (ya, yb) = (
            (p.y - 0.5 - r).ceil() as i64,
            (p.y - 0.5 + r).floor() as i64,
        );
        let (x0, y0) = (self.x0 as i64, self.y0 as i64);
        for y in ya.max(y0)..=yb.min(y0 + self.h as i64 - 1) {
            let wy = f.eval1(y as f32 + 0.5 - p.y);
            if wy <= 0.0 {
                continue;
            }
            let row = (y - y0) as usize * self.w as usize;
            for x in xa.max(x0)..=xb.min(x0 + self.w as i64 - 1) {
                let w = wy * f.eval1(x as f32 + 0.5 - p.x);
                if w > 0.0 {
                    let k = row + (x - x0) as usize;
                    self.sum[k] += l * w;
                    self.wsum[k] += w;
                }
            }
        }
    }
}

/// A whole image's unnormalised sums (see [`TileSums`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Sums {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Weighted radiance per pixel.
    pub sum: Vec<Vec3>,
    /// Filter weight per pixel.
    pub wsum: Vec<f32>,
}

impl Sums {
    /// The sums of `tiles`, added in the order given (the callers give
    /// them in tile order), each rectangle within `width x height`.
    pub fn assemble(width: u32, height: u32, tiles: &[TileSums]) -> Sums {
        let n = width as usize * height as usize;
        let mut s = Sums {
            width,
            height,
            sum: vec![Vec3::ZERO; n],
            wsum: vec![0.0; n],
        };
        for t in tiles {
            debug_assert!(t.x0 + t.w <= width && t.y0 + t.h <= height);
            for y in 0..t.h as usize {
                let src = y * t.w as usize;
                let dst = (t.y0 as usize + y) * width as usize + t.x0 as usize;
                for x in 0..t.w as usize {
                    s.sum[dst + x] += t.sum[src + x];
                    s.wsum[dst + x] += t.wsum[src + x];
                }
            }
        }
        s
    }

    /// The image: each pixel's sum over its weight (black where no sample
    /// reached it).
    pub fn resolve(&self) -> Film {
        Film {
            width: self.width,
            height: self.height,
            pixels: self
                .sum
                .iter()
                .zip(&self.wsum)
                .map(|(s, w)| if *w > 0.0 { *s / *w } else { Vec3::ZERO })
                .collect(),
        }
    }
}
