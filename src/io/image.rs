//! Image files: the portable float map (PFM, 32-bit float RGB: linear
//! radiance) read and written, 8-bit RGB written as PNG, and the output
//! format chosen by a path's extension.
//!
//! Images here are plain pixel arrays, row by row from the top; the
//! renderer's film writes and reads through these. Files are written
//! through [`write_file_atomic`]: never half-written, and an existing file
//! is replaced only by a complete new one. A malformed file is an [`Error`] naming it, never a panic.

use crate::error::{Error, Result};
use crate::io::atomic::write_file_atomic;
use ::image::ImageEncoder;
use glam::Vec3;
use std::path::Path;

/// The output formats, by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// 8-bit RGB PNG.
    Png,
    /// Little-endian colour PFM (linear radiance).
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

/// A float RGB image, row by row from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbF32 {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` pixels.
    pub pixels: Vec<Vec3>,
}

/// Write `rgb` (8-bit RGB, `width * height * 3` bytes, row by row from the
/// top) as a PNG.
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_file_atomic(path, |out| {
        ::image::codecs::png::PngEncoder::new(out)
            .write_image(rgb, width, height, ::image::ExtendedColorType::Rgb8)
            .map_err(std::io::Error::other)
    })
}

/// Write `pixels` (`width * height`, row by row from the top) as a portable
/// float map: `PF`, size, `-1` (little-endian), then the rows from the
/// bottom up, three `f32` per pixel.
pub fn write_pfm(path: &Path, width: u32, height: u32, pixels: &[Vec3]) -> Result<()> {
    let mut bytes = Vec::with_capacity(32 + pixels.len() * 12);
    write_pfm_bytes(width, height, pixels, &mut bytes);
    write_file_atomic(path, |out| out.write_all(&bytes))
}

/// Read a little-endian colour PFM (as [`write_pfm`] writes it).
pub fn read_pfm(path: &Path) -> Result<RgbF32> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_pfm(&bytes, path)
}

/// Decode the bytes of a little-endian colour PFM; `path` names it in
/// errors. Every size is checked before it is used: a header whose width
/// or height does not fit `u32`, whose data size overflows, or that
/// promises more data than there is, is an error, not a panic.
pub fn parse_pfm(bytes: &[u8], path: &Path) -> Result<RgbF32> {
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
    // One whitespace byte ends the header.
    pos += 1;
    if fields[0] != "PF" {
        return Err(bad("not a colour PFM (PF)"));
    }
    let w: u32 = fields[1].parse().map_err(|_| bad("bad width"))?;
    let h: u32 = fields[2].parse().map_err(|_| bad("bad height"))?;
    let scale: f32 = fields[3].parse().map_err(|_| bad("bad scale"))?;
    if !scale.is_finite() || scale == 0.0 {
        return Err(bad("bad scale"));
    }
    if scale > 0.0 {
        return Err(bad("big-endian PFM is not supported"));
    }
    let (wu, hu) = (w as usize, h as usize);
    let need = wu
        .checked_mul(hu)
        .and_then(|n| n.checked_mul(12))
        .ok_or_else(|| bad(&format!("too large: {w} x {h} pixels")))?;
    let end = pos
        .checked_add(need)
        .ok_or_else(|| bad(&format!("too large: {w} x {h} pixels")))?;
    if bytes.len() < end {
        return Err(bad("truncated PFM data"));
    }
    let mut pixels = vec![Vec3::ZERO; wu * hu];
    for (i, px) in bytes[pos..end].chunks_exact(12).enumerate() {
        let f = |k: usize| f32::from_le_bytes([px[k], px[k + 1], px[k + 2], px[k + 3]]);
        let (x, y) = (i % wu, hu - 1 - i / wu);
        pixels[y * wu + x] = Vec3::new(f(0), f(4), f(8));
    }
    Ok(RgbF32 {
        width: w,
        height: h,
        pixels,
    })
}

/// Read a float image: PFM, or EXR (its RGB channels).
pub fn read_float_image(path: &Path) -> Result<RgbF32> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("pfm") => read_pfm(path),
        Some("exr") => {
            let img = ::image::ImageReader::open(path)
                .map_err(|e| Error::io(path, e))?
                .decode()
                .map_err(|e| Error::format(path, format!("cannot read the EXR: {e}")))?
                .into_rgb32f();
            let (w, h) = img.dimensions();
            Ok(RgbF32 {
                width: w,
                height: h,
                pixels: img.pixels().map(|p| Vec3::from(p.0)).collect(),
            })
        }
        _ => Err(Error::invalid(format!(
            "{}: a reference is a float image, .pfm or .exr",
            path.display()
        ))),
    }
}

/// The PFM bytes of `pixels` (`width * height`, row by row from the top),
/// appended to `out`: what [`write_pfm`] writes.
pub fn write_pfm_bytes(width: u32, height: u32, pixels: &[Vec3], out: &mut Vec<u8>) {
    out.extend_from_slice(format!("PF\n{width} {height}\n-1.0\n").as_bytes());
    let w = width as usize;
    for y in (0..height as usize).rev() {
        for p in &pixels[y * w..(y + 1) * w] {
            for c in [p.x, p.y, p.z] {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
}

/// An image as `imgdiff` reads it: 8-bit or float, RGB.
#[derive(Clone, Debug)]
pub enum Image {
    /// 8 bits per channel (PNG, PPM, PGM).
    U8 {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// `width * height` pixels, row by row from the top.
        px: Vec<[u8; 3]>,
    },
    /// Float channels (PFM, EXR, 16-bit PNG scaled to `[0, 1]`).
    F32 {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// `width * height` pixels, row by row from the top.
        px: Vec<[f32; 3]>,
    },
}

impl Image {
    /// `(width, height)`.
    pub fn size(&self) -> (u32, u32) {
        match self {
            Image::U8 { width, height, .. } | Image::F32 { width, height, .. } => (*width, *height),
        }
    }
    /// "8-bit" or "float".
    pub fn kind(&self) -> &'static str {
        match self {
            Image::U8 { .. } => "8-bit",
            Image::F32 { .. } => "float",
        }
    }
}

/// Read an image for `imgdiff`: PFM and EXR as float, PNG and PPM/PGM as
/// 8-bit (16-bit PNGs as float in `[0, 1]`), grey replicated to RGB.
pub fn read_image(path: &Path) -> Result<Image> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let film = |f: RgbF32| Image::F32 {
        width: f.width,
        height: f.height,
        px: f.pixels.iter().map(|p| p.to_array()).collect(),
    };
    match ext.as_deref() {
        Some("pfm") | Some("exr") => Ok(film(read_float_image(path)?)),
        Some("png") | Some("ppm") | Some("pgm") | Some("pnm") | Some("pbm") => {
            let img = ::image::ImageReader::open(path)
                .map_err(|e| Error::io(path, e))?
                .with_guessed_format()
                .map_err(|e| Error::io(path, e))?
                .decode()
                .map_err(|e| Error::format(path, format!("cannot read the image: {e}")))?;
            use ::image::ColorType as C;
            match img.color() {
                C::L8 | C::La8 | C::Rgb8 | C::Rgba8 => {
                    let rgb = img.into_rgb8();
                    let (w, h) = rgb.dimensions();
                    Ok(Image::U8 {
                        width: w,
                        height: h,
                        px: rgb.pixels().map(|p| p.0).collect(),
                    })
                }
                _ => {
                    let rgb = img.into_rgb32f();
                    let (w, h) = rgb.dimensions();
                    Ok(Image::F32 {
                        width: w,
                        height: h,
                        px: rgb.pixels().map(|p| p.0).collect(),
                    })
                }
            }
        }
        _ => Err(Error::invalid(format!(
            "{}: imgdiff reads .png, .ppm, .pgm, .pnm, .pfm and .exr images",
            path.display()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(bytes: &[u8]) -> Result<RgbF32> {
        parse_pfm(bytes, Path::new("crafted.pfm"))
    }

    /// The error's text, which must name the file.
    fn err(bytes: &[u8]) -> String {
        let e = parse(bytes).unwrap_err().to_string();
        assert!(e.starts_with("crafted.pfm: "), "{e}");
        e
    }

    #[test]
    fn round_trip_bytes() {
        let mut b = b"PF\n2 1\n-1.0\n".to_vec();
        for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let img = parse(&b).unwrap();
        assert_eq!((img.width, img.height), (2, 1));
        assert_eq!(
            img.pixels,
            [Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 5.0, 6.0)]
        );
    }

    #[test]
    fn crafted_headers_are_errors_naming_the_file() {
        // A width past u32 (it used to be truncated by `as u32`, and the
        // pixels then indexed past the film).
        assert!(err(b"PF\n4294967297 1\n-1.0\n").contains("bad width"));
        assert!(err(b"PF\n1 99999999999999999999\n-1.0\n").contains("bad height"));
        // width * height * 12 past usize (or, on 64 bits, far past the data).
        let e = err(b"PF\n4294967295 4294967295\n-1.0\n");
        assert!(e.contains("too large") || e.contains("truncated"), "{e}");
        // Truncated data: one pixel short.
        let mut b = b"PF\n2 2\n-1.0\n".to_vec();
        b.extend_from_slice(&[0u8; 36]);
        assert!(err(&b).contains("truncated PFM data"));
        // The header ends at the end of the file (the byte after it missing).
        assert!(err(b"PF\n0 0\n-1.0").contains("truncated PFM data"));
        assert!(err(b"PF\n3 3").contains("truncated PFM header"));
        // Bad scales: not a number, not finite, zero, big-endian.
        assert!(err(b"PF\n1 1\nabc\n").contains("bad scale"));
        assert!(err(b"PF\n1 1\nNaN\n").contains("bad scale"));
        assert!(err(b"PF\n1 1\n-inf\n").contains("bad scale"));
        assert!(err(b"PF\n1 1\n0\n").contains("bad scale"));
        assert!(err(b"PF\n1 1\n1.0\n").contains("big-endian"));
        assert!(err(b"Pf\n1 1\n-1.0\n").contains("not a colour PFM"));
        assert!(err(b"PF\n-1 1\n-1.0\n").contains("bad width"));
    }

    #[test]
    fn pfm_file_round_trip() {
        let dir = std::env::temp_dir().join(format!("strahl-io-image-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.pfm");
        let px = [Vec3::new(0.5, -1.0, 1e9), Vec3::ZERO, Vec3::ONE];
        write_pfm(&path, 1, 3, &px).unwrap();
        let img = read_pfm(&path).unwrap();
        assert_eq!((img.width, img.height), (1, 3));
        assert_eq!(img.pixels, px);
        let missing = dir.join("missing.pfm");
        let e = read_pfm(&missing).unwrap_err().to_string();
        assert!(e.contains("missing.pfm"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
