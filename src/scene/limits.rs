//! The limits on what a scene or the command line may ask for: image size,
//! samples and depth, checked before anything is allocated for them.

use crate::error::{Error, Result};

/// The largest image side.
pub const MAX_SIDE: u32 = 16384;
/// The most pixels in an image (the film holds 12 bytes per pixel).
pub const MAX_PIXELS: u64 = 1 << 26;
/// The most samples per pixel.
pub const MAX_SPP: u32 = 1 << 16;
/// The deepest recursion (reflection and refraction bounces).
pub const MAX_DEPTH: u32 = 64;

/// Check image size, samples and depth against the limits, before anything
/// is allocated for them.
pub fn check_limits(width: u64, height: u64, spp: u64, max_depth: u64) -> Result<()> {
    if width == 0 || height == 0 || width > MAX_SIDE as u64 || height > MAX_SIDE as u64 {
        return Err(Error::invalid(format!(
            "image size {width} x {height} is out of range (each side 1..={MAX_SIDE})"
        )));
    }
    if width * height > MAX_PIXELS {
        return Err(Error::invalid(format!(
            "image size {width} x {height} has more than {MAX_PIXELS} pixels"
        )));
    }
    if spp == 0 || spp > MAX_SPP as u64 {
        return Err(Error::invalid(format!(
            "{spp} samples per pixel is out of range 1..={MAX_SPP}"
        )));
    }
    if max_depth > MAX_DEPTH as u64 {
        return Err(Error::invalid(format!(
            "max depth {max_depth} is out of range 0..={MAX_DEPTH}"
        )));
    }
    Ok(())
}
