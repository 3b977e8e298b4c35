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

/// The 8-bit sRGB value of a linear `x` (NaN and `x <= 0` give 0, `x >= 1`
/// gives 255): `(srgb_encode(x) * 255 + 0.5) as u8`, bit for bit, by
/// table. The byte is a non-decreasing step function of `x`, so it is
/// known from 255 thresholds (the least `x` of each byte, found once by
/// bisection over the `f32` bit patterns with the curve itself); a
/// 32 K-entry table indexed by the top 17 bits of `x` (exponent and 8
/// mantissa bits) gives the byte at the start of `x`'s bucket, and the
/// thresholds inside the bucket (at most one: a bucket spans 0.4 % of `x`,
/// 0.4 of a byte at most) finish it. The curve's `powf` per channel was
/// 2 % of whitted-pov's profile, and `to_rgb8` as much again.
#[inline]
pub fn srgb_byte(x: f32) -> u8 {
    if x.is_nan() || x <= 0.0 {
        return 0;
    }
    if x >= 1.0 {
        return 255;
    }
    let t = srgb_tables();
    let bits = x.to_bits();
    let mut b = t.bucket[(bits >> SRGB_SHIFT) as usize];
    while b < 255 && bits >= t.threshold[b as usize + 1] {
        b += 1;
    }
    b
}

/// The low bits of `x` a bucket of [`srgb_byte`]'s table spans.
const SRGB_SHIFT: u32 = 15;

/// [`srgb_byte`]'s tables: `threshold[b]`, the bits of the least `x` whose
/// byte is `b` or more (`threshold[0] = 0`), and per bucket the byte of its
/// least `x`.
struct SrgbTables {
    threshold: [u32; 256],
    bucket: Vec<u8>,
}

/// The byte of the curve itself (what [`srgb_byte`] equals).
#[inline]
fn srgb_byte_by_curve(x: f32) -> u8 {
    (srgb_encode(x) * 255.0 + 0.5) as u8
}

fn srgb_tables() -> &'static SrgbTables {
    static T: std::sync::OnceLock<SrgbTables> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let one = 1f32.to_bits();
        let mut threshold = [0u32; 256];
        for (b, th) in threshold.iter_mut().enumerate().skip(1) {
            // The least bit pattern in [0, 1] whose byte is b or more.
            let (mut lo, mut hi) = (0u32, one);
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if srgb_byte_by_curve(f32::from_bits(mid)) as usize >= b {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            *th = lo;
        }
        let buckets = (one >> SRGB_SHIFT) as usize + 1;
        let mut b = 0;
        let bucket = (0..buckets)
            .map(|k| {
                let start = (k as u32) << SRGB_SHIFT;
                while b < 255 && threshold[b + 1] <= start {
                    b += 1;
                }
                b as u8
            })
            .collect();
        SrgbTables { threshold, bucket }
    })
}

/// One 8-bit channel of linear radiance `v` under `film`.
#[inline]
pub fn to_byte(v: f32, film: &FilmSettings) -> u8 {
    let x = v * film.exposure;
    match film.encoding {
        Encoding::Srgb => srgb_byte(x),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The clamped curve, as `to_byte` computed it before the table.
    fn by_curve(x: f32) -> u8 {
        let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
        srgb_byte_by_curve(x)
    }

    /// The table is the curve: on every 61st bit pattern of [0, 1], on
    /// every pattern within 2^12 of each threshold and within 16 of each
    /// bucket's start, and on the special values. (Every pattern of [0, 1], 1.07e9 of
    /// them, agreed when the table was written: 2026-12-24, AMD EPYC.)
    #[test]
    fn srgb_byte_is_the_curve() {
        let one = 1f32.to_bits();
        let check = |bits: u32| {
            let x = f32::from_bits(bits);
            assert_eq!(srgb_byte(x), by_curve(x), "x = {x:e} (bits {bits:#x})");
        };
        for bits in (0..=one).step_by(61) {
            check(bits);
        }
        let t = srgb_tables();
        for c in t.threshold {
            for bits in c.saturating_sub(4096)..=(c + 4096).min(one) {
                check(bits);
            }
        }
        for k in 0..=one >> SRGB_SHIFT {
            let c = k << SRGB_SHIFT;
            for bits in c.saturating_sub(16)..=(c + 16).min(one) {
                check(bits);
            }
        }
        for x in [
            f32::NAN,
            -f32::NAN,
            f32::NEG_INFINITY,
            -1.0,
            -0.0,
            0.0,
            f32::MIN_POSITIVE,
            1.0,
            1.0000001,
            2.0,
            f32::INFINITY,
        ] {
            assert_eq!(srgb_byte(x), by_curve(x), "{x}");
        }
        // The thresholds are strictly increasing: every byte occurs.
        assert!(t.threshold.windows(2).all(|w| w[0] < w[1]));
    }

    /// Every bit pattern of [0, 1] (2.4 s in a release build on a Zen 5 EPYC).
    #[test]
    #[ignore]
    fn srgb_byte_is_the_curve_everywhere() {
        for bits in 0..=1f32.to_bits() {
            let x = f32::from_bits(bits);
            assert_eq!(srgb_byte(x), by_curve(x), "x = {x:e}");
        }
    }
}
