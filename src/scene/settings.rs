//! The settings a scene file's `[render]` and `[film]` tables hold,
//! resolved: image size, samples, the sampler, the reconstruction filter,
//! adaptive sampling and the 8-bit encoding.
//!
//! These are plain values checked on load; the renderer reads them (and
//! re-exports the sampler and filter types where it uses them: its
//! `sampling` and `filter` modules). Nothing here depends on the renderer.

use crate::error::{Error, Result};
use glam::Vec3;

/// The side of a render tile, in pixels: the integrator's unit of work,
/// and the largest cell adaptive sampling starts from.
pub const TILE: u32 = 16;

/// `[render]`, resolved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Image width, in pixels.
    pub width: u32,
    /// Image height, in pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Reflection and refraction bounces.
    pub max_depth: u32,
    /// The ambient light `L_a`.
    pub ambient: Vec3,
    /// The refractive index of the space between objects.
    pub ior: f32,
    /// The per-pixel sample pattern (or adaptive sampling).
    pub sampler: SamplerKind,
    /// The seed of the random samplers and distribution effects.
    pub seed: u64,
    /// The reconstruction filter.
    pub filter: Filter,
    /// Adaptive sampling's parameters (used with [`SamplerKind::Adaptive`]).
    pub adaptive: AdaptiveOptions,
    /// The mesh BVH's spatial-split budget
    /// ([`crate::accel::BuildOptions::spatial`]; 0: none).
    pub spatial_splits: f32,
    /// How the samples are shared among the pixels.
    pub allocation: Allocation,
}

/// How a render shares its samples among the pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Allocation {
    /// `spp` samples in every pixel.
    Uniform,
    /// `spp` samples per pixel on average, shared by the noise measured:
    /// a pilot pass of `pilot` samples in every pixel measures each pixel's
    /// variance, and the rest of the budget goes where the error is
    /// ([`crate::render::integrator::allocate`]). `pilot` 0: chosen from
    /// `spp` ([`Allocation::pilot_for`]).
    Variance {
        /// The pilot pass's samples per pixel (0: from `spp`).
        pilot: u32,
    },
}

/// The most samples a pixel gets under [`Allocation::Variance`], as a
/// multiple of the mean.
pub const ALLOCATION_MAX_FACTOR: u32 = 16;

impl Allocation {
    /// The pilot pass's samples per pixel for a mean of `spp`: the pilot
    /// given, else the largest power of two at most `spp / 3`, within
    /// 4..=16 and at most `spp`. (Measured on the card, 10-16 spp: a
    /// pilot of 2 misses rare events, its error 1.48 against 1.43 with 4
    /// at 11 spp, and takes longer, 0.42 against 0.38 s; 8 at 11 spp
    /// leaves too little to share, 1.74.)
    pub fn pilot_for(self, spp: u32) -> u32 {
        match self {
            Allocation::Uniform => spp,
            Allocation::Variance { pilot: 0 } => {
                let p = (spp / 3).max(1);
                (1u32 << (31 - p.leading_zeros())).clamp(4, 16).min(spp)
            }
            Allocation::Variance { pilot } => pilot,
        }
    }

    /// The most samples one pixel gets for a mean of `spp` (at most `max`,
    /// the limit of samples per pixel).
    pub fn cap_for(self, spp: u32, max: u32) -> u32 {
        match self {
            Allocation::Uniform => spp,
            Allocation::Variance { .. } => {
                spp.saturating_mul(ALLOCATION_MAX_FACTOR).min(max).max(spp)
            }
        }
    }

    /// Check against the sampler and the mean `spp`: a pilot of at least 2
    /// samples (a variance needs two) and at most `spp`, and a sampler
    /// whose first `n` samples are a good set for every `n` (Sobol or
    /// random): the stratified patterns are made for one sample count.
    pub fn check(self, sampler: SamplerKind, spp: u32) -> crate::Result<()> {
        let Allocation::Variance { pilot } = self else {
            return Ok(());
        };
        if !matches!(sampler, SamplerKind::Sobol | SamplerKind::Random) {
            return Err(crate::Error::invalid(format!(
                "variance allocation gives pixels different sample counts: it needs a \
                 progressive sampler, sobol or random, not {}",
                sampler.name()
            )));
        }
        if spp < 2 {
            return Err(crate::Error::invalid(format!(
                "variance allocation needs at least 2 samples per pixel on average, got {spp}"
            )));
        }
        if pilot != 0 && !(2..=spp).contains(&pilot) {
            return Err(crate::Error::invalid(format!(
                "the pilot pass takes 2..={spp} samples per pixel (the mean), got {pilot}"
            )));
        }
        Ok(())
    }
}

/// How linear radiance is mapped to 8-bit PNG values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// The sRGB transfer curve of `exposure * L`, rounded.
    Srgb,
    /// `offset + 255 * exposure * L`, clamped and truncated: the card
    /// program's mapping (`13 + 3.5 * sum of 64 samples`).
    Linear,
}

/// `[film]`, resolved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilmSettings {
    /// The mapping of linear radiance to bytes.
    pub encoding: Encoding,
    /// The factor on the radiance before encoding.
    pub exposure: f32,
    /// Linear encoding: the byte value of zero radiance.
    pub offset: f32,
    /// Linear encoding: bytes past 255 wrap modulo 256 (the card program's
    /// `printf("%c", (int) v)`) instead of clamping.
    pub wrap: bool,
}

/// How the samples of a pixel are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SamplerKind {
    /// The Hammersley set (the default: deterministic, low-discrepancy).
    Hammersley,
    /// Regular: a sample at the centre of each cell of a grid.
    Grid,
    /// Uniform, independent.
    Random,
    /// Poisson disk: random with a minimum distance.
    Poisson,
    /// One uniform sample in each cell of the grid.
    Jitter,
    /// The lecture's adaptive refinement of a coarse grid.
    Adaptive,
    /// The 2D Sobol sequence, Owen-scrambled and shuffled per pixel and
    /// dimension (Burley 2020).
    Sobol,
}

crate::named_enum!(SamplerKind, "sampler", [
    Hammersley => "hammersley",
    Grid => "grid",
    Random => "random",
    Poisson => "poisson",
    Jitter => "jitter",
    Adaptive => "adaptive",
    Sobol => "sobol",
]);

/// How adaptive sampling interpolates a cell and decides to refine it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// The cell's value is the mean of its corners; refine where the corners
    /// differ by more than the threshold.
    Constant,
    /// Bilinear between the corners; refine where a ray through the cell's
    /// centre differs from the interpolated value by more than the threshold.
    Bilinear,
    /// POV-Ray 3.7's method 2 (`+AM2`, `SubdivideOnePixel`): the cell's
    /// value is the mean of its corners, as [`Interpolation::Constant`];
    /// refine where any two corners, each channel encoded `c^(1/2.5)`
    /// (POV-Ray's default `Antialias_Gamma`; negative values as 0), differ
    /// by at least the threshold in `|dR| + |dG| + |dB|`.
    Povray,
}

crate::named_enum!(Interpolation, "interpolation", [
    Constant => "constant",
    Bilinear => "bilinear",
    Povray => "povray",
]);

/// POV-Ray's default `Antialias_Gamma`, the encoding of [`Interpolation::Povray`]'s test.
pub const POVRAY_AA_GAMMA: f32 = 2.5;

impl Interpolation {
    /// Whether the split test reads the nodes' values encoded
    /// ([`Interpolation::encode`]) rather than as they are.
    pub fn encodes(self) -> bool {
        self == Interpolation::Povray
    }

    /// A node's value as the split test reads it: POV-Ray's gamma encoding
    /// `c^(1/2.5)` per channel (negative values as 0) for
    /// [`Interpolation::Povray`], else `c` itself.
    #[inline]
    pub fn encode(self, c: glam::Vec3) -> glam::Vec3 {
        if self.encodes() {
            c.max(glam::Vec3::ZERO).powf(1.0 / POVRAY_AA_GAMMA)
        } else {
            c
        }
    }

    /// Whether the cell with corner values `c` (as [`Interpolation::encode`]
    /// gives them) is refined at `threshold`, by this interpolation's test
    /// (the bilinear test needs the centre, `centre`; the others ignore it).
    #[inline]
    pub fn refines(self, c: &[glam::Vec3; 4], centre: glam::Vec3, threshold: f32) -> bool {
        match self {
            Interpolation::Bilinear => {
                let mean = (c[0] + c[1] + c[2] + c[3]) * 0.25;
                (centre - mean).abs().max_element() > threshold
            }
            Interpolation::Constant => {
                let lo = c[0].min(c[1]).min(c[2]).min(c[3]);
                let hi = c[0].max(c[1]).max(c[2]).max(c[3]);
                (hi - lo).max_element() > threshold
            }
            Interpolation::Povray => {
                (0..4).any(|i| (i + 1..4).any(|j| (c[i] - c[j]).abs().element_sum() >= threshold))
            }
        }
    }
}

/// The lecture's adaptive sampling ("Primärstrahlen Adaptives Sampling").
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AdaptiveOptions {
    /// The side of the starting grid's cells, in pixels (a power of two, at
    /// most the tile side).
    pub start: u32,
    /// Levels of refinement below the pixel (0: down to pixel-sized cells;
    /// `k`: to cells of `1/2^k` pixel).
    pub finer: u32,
    /// The largest difference (per channel, linear radiance) a cell may show
    /// without being refined.
    pub threshold: f32,
    /// How a cell is interpolated and tested.
    pub interpolation: Interpolation,
}

impl Default for AdaptiveOptions {
    fn default() -> Self {
        AdaptiveOptions {
            start: 8,
            finer: 2,
            threshold: 0.05,
            interpolation: Interpolation::Bilinear,
        }
    }
}

/// The most levels of adaptive refinement below the pixel.
pub const MAX_FINER: u32 = 4;

impl AdaptiveOptions {
    /// Check the options for tiles of side `tile` (the renderer's
    /// [`TILE`]): the start a power of two of at most `tile` pixels, at
    /// most [`MAX_FINER`] levels, a threshold `>= 0`.
    pub fn check(&self, tile: u32) -> Result<()> {
        if !self.start.is_power_of_two() || self.start > tile {
            return Err(Error::invalid(format!(
                "adaptive start {} must be a power of two of at most {tile} pixels",
                self.start
            )));
        }
        if self.finer > MAX_FINER {
            return Err(Error::invalid(format!(
                "adaptive refinement below the pixel is 0..={MAX_FINER} levels, got {}",
                self.finer
            )));
        }
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return Err(Error::invalid(format!(
                "adaptive threshold must be >= 0, got {}",
                self.threshold
            )));
        }
        Ok(())
    }
}

/// The reconstruction filter's shape (its weights: the renderer's `filter`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FilterKind {
    /// `f = 1` within the radius.
    Box,
    /// `f = max(0, 1 - |d| / r)`.
    Tent,
    /// A Gaussian of standard deviation `r / 3`, cut to zero at the radius.
    Gaussian,
}

crate::named_enum!(FilterKind, "filter", [
    Box => "box",
    Tent => "tent",
    Gaussian => "gaussian",
]);

impl FilterKind {
    /// The default radius, in pixels.
    pub fn default_radius(self) -> f32 {
        match self {
            FilterKind::Box => 0.5,
            FilterKind::Tent => 1.0,
            FilterKind::Gaussian => 1.5,
        }
    }
}

/// The largest filter radius, in pixels.
pub const MAX_RADIUS: f32 = 4.0;

/// A reconstruction filter: its shape and radius. Its weights are
/// evaluated by the renderer (its `filter` module).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Filter {
    /// The shape.
    pub kind: FilterKind,
    /// In pixels.
    pub radius: f32,
}

impl Default for Filter {
    fn default() -> Self {
        Filter {
            kind: FilterKind::Box,
            radius: 0.5,
        }
    }
}

impl Filter {
    /// The filter of `kind` with `radius` (default: the kind's), checked
    /// against `0.5..=`[`MAX_RADIUS`].
    pub fn new(kind: FilterKind, radius: Option<f32>) -> Result<Self> {
        let radius = radius.unwrap_or(kind.default_radius());
        if !(radius.is_finite() && (0.5..=MAX_RADIUS).contains(&radius)) {
            return Err(Error::invalid(format!(
                "filter radius {radius} is out of range 0.5..={MAX_RADIUS} pixels"
            )));
        }
        Ok(Filter { kind, radius })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_the_command_lines() {
        for (k, n) in [
            (SamplerKind::Hammersley, "hammersley"),
            (SamplerKind::Grid, "grid"),
            (SamplerKind::Random, "random"),
            (SamplerKind::Poisson, "poisson"),
            (SamplerKind::Jitter, "jitter"),
            (SamplerKind::Adaptive, "adaptive"),
        ] {
            assert_eq!(k.name(), n);
            assert_eq!(n.parse::<SamplerKind>(), Ok(k));
        }
        assert_eq!(FilterKind::parse("gaussian"), Some(FilterKind::Gaussian));
        assert_eq!(
            Interpolation::parse("constant"),
            Some(Interpolation::Constant)
        );
        assert_eq!(Interpolation::parse("povray"), Some(Interpolation::Povray));
    }

    /// POV-Ray's test encodes with gamma 2.5 and sums the channels, so it
    /// refines dark and grey differences that the linear largest-channel
    /// test leaves; any pair of corners counts; `>=`, not `>`.
    #[test]
    fn povray_split_test() {
        use glam::Vec3;
        let cell = |a: Vec3, b: Vec3| [a, a, a, b];
        let pov = |c: &[Vec3; 4], t| {
            let p = Interpolation::Povray;
            p.refines(&c.map(|v| p.encode(v)), Vec3::ZERO, t)
        };
        let lin = |c: &[Vec3; 4], t| Interpolation::Constant.refines(c, Vec3::ZERO, t);
        // 0.005^0.4 = 0.1202: a dark step POV-Ray refines and the linear test not
        let dark = cell(Vec3::ZERO, Vec3::new(0.005, 0.0, 0.0));
        assert!(pov(&dark, 0.1) && !lin(&dark, 0.1));
        let darker = cell(Vec3::ZERO, Vec3::new(0.001, 0.0, 0.0)); // 0.0631
        assert!(!pov(&darker, 0.1));
        // the channels add: 3 x 0.04 in encoded grey
        let g = |v: f32| Vec3::splat(v.powf(2.5));
        let grey = cell(g(0.5), g(0.54));
        assert!(pov(&grey, 0.1) && !pov(&cell(g(0.5), g(0.52)), 0.1));
        // >= at the threshold itself (exactly representable differences)
        let step = cell(g(0.25), g(0.5));
        let d = (g(0.5).powf(0.4) - g(0.25).powf(0.4)).element_sum();
        assert!(pov(&step, d) && !pov(&step, d + 1e-6));
        // negative radiance counts as 0; equal corners never refine
        assert!(!pov(&cell(Vec3::splat(-1.0), Vec3::ZERO), 0.0001));
        assert!(!pov(&[Vec3::splat(0.3); 4], 1e-6));
        assert!("Box".parse::<FilterKind>().is_err());
    }
}
