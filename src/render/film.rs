//! The film: linear radiance per pixel, written as an 8-bit PNG (the sRGB
//! curve, or the card program's linear mapping) or as a PFM (32-bit float
//! RGB, the linear radiance itself). Files are written through
//! [`write_file_atomic`]: never half-written, and an existing file is
//! replaced only by a complete new one.

use crate::error::{Error, Result};
use crate::io::rays::write_file_atomic;
use crate::scene::{Encoding, FilmSettings};
use glam::Vec3;
use image::ImageEncoder;
use std::path::Path;

/// Linear radiance, row by row from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
}

/// The output formats, by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Pfm,
}

impl ImageFormat {
    /// The format of an output path (`.png`, `.pfm`), or an error naming the path.
    pub fn of(path: &Path) -> Result<Self> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("png") => Ok(ImageFormat::Png),
            Some("pfm") => Ok(ImageFormat::Pfm),
            _ => Err(Error::invalid(format!(
                "{}: the output must be a .png (8-bit) or a .pfm (linear, HDR) file",
                path.display()
            ))),
        }
    }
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
    pub fn new(width: u32, height: u32) -> Self {
        Film {
            width,
            height,
            pixels: vec![Vec3::ZERO; width as usize * height as usize],
        }
    }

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

    pub fn write_png(&self, path: &Path, film: &FilmSettings) -> Result<()> {
        let bytes = self.to_rgb8(film);
        let (w, h) = (self.width, self.height);
        write_file_atomic(path, |out| {
            image::codecs::png::PngEncoder::new(out)
                .write_image(&bytes, w, h, image::ExtendedColorType::Rgb8)
                .map_err(std::io::Error::other)
        })
    }

    /// The portable float map: `PF`, size, `-1` (little-endian), then the
    /// rows from the bottom up, three `f32` per pixel.
    pub fn write_pfm(&self, path: &Path) -> Result<()> {
        write_file_atomic(path, |out| {
            write!(out, "PF\n{} {}\n-1.0\n", self.width, self.height)?;
            let w = self.width as usize;
            let mut row = Vec::with_capacity(w * 12);
            for y in (0..self.height as usize).rev() {
                row.clear();
                for p in &self.pixels[y * w..(y + 1) * w] {
                    for c in [p.x, p.y, p.z] {
                        row.extend_from_slice(&c.to_le_bytes());
                    }
                }
                out.write_all(&row)?;
            }
            Ok(())
        })
    }
}

/// Read a PFM written by [`Film::write_pfm`] (or any little-endian colour PFM).
pub fn read_pfm(path: &Path) -> Result<Film> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |m: &str| Error::format(path, m.to_string());
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(bad("truncated PFM header"));
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1;
    if fields[0] != "PF" {
        return Err(bad("not a colour PFM (PF)"));
    }
    let w: usize = fields[1].parse().map_err(|_| bad("bad width"))?;
    let h: usize = fields[2].parse().map_err(|_| bad("bad height"))?;
    let scale: f32 = fields[3].parse().map_err(|_| bad("bad scale"))?;
    if scale >= 0.0 {
        return Err(bad("big-endian PFM is not supported"));
    }
    let need = w
        .checked_mul(h)
        .and_then(|n| n.checked_mul(12))
        .ok_or_else(|| bad("too large"))?;
    if bytes.len() < pos + need {
        return Err(bad("truncated PFM data"));
    }
    let mut film = Film::new(w as u32, h as u32);
    let data = &bytes[pos..pos + need];
    for (i, px) in data.chunks_exact(12).enumerate() {
        let f = |k: usize| f32::from_le_bytes([px[k], px[k + 1], px[k + 2], px[k + 3]]);
        let (x, y) = (i % w, h - 1 - i / w);
        film.pixels[y * w + x] = Vec3::new(f(0), f(4), f(8));
    }
    Ok(film)
}
