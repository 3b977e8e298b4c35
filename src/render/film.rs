//! The film: linear radiance per pixel, written as an 8-bit PNG (the sRGB
//! curve, or the card program's linear mapping) or as a PFM (32-bit float
//! RGB, the linear radiance itself). The files are read and written by
//! [`crate::io::image`] (atomically: never half-written); the film maps
//! radiance to bytes as the scene's `[film]` says.

use crate::error::Result;
use crate::io::image;
use crate::scene::{Encoding, FilmSettings};
use glam::Vec3;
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
