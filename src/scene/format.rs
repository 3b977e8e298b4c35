//! The scene file as written: the TOML tables, deserialised with serde
//! before any checking. Every table rejects unknown keys
//! (`deny_unknown_fields`); values that later checks may reject carry their
//! span ([`Spanned`]) so that the error can name the line.
//!
//! The layout (see `scenes/*.toml` for complete files):
//!
//! ```toml
//! [render]      # width, height, spp, max_depth, ambient (light), ior (of the scene),
//!               # sampler, seed, filter, filter_radius, adaptive = { start, finer, threshold,
//!               # interpolation }, spatial_splits (the mesh BVH's SBVH share, 0: none),
//!               # allocation ("uniform" | "variance"), pilot_spp
//! [film]        # encoding = "srgb" | "linear", exposure, offset, overflow = "clamp" | "wrap"
//! [camera]      # eye, look_at | direction, up, fov (vertical, degrees),
//!               # aperture, lens = "disk" | "square", focus_distance, shutter
//! [background]  # color = [r, g, b] | sky = { zenith, horizon, up, exponent }
//! [[lights]]    # type = "point" (position) | "directional" (direction) | "rect" (position, edges)
//!               # | "disk" (position, normal, radius) | "sphere" (position, radius),
//!               # color, intensity, falloff
//! [textures.NAME]   # type = "checker", size, colors, axes, offset
//! [materials.NAME]  # ambient, diffuse, specular, shininess, mirror, transmission, ior,
//!                   # absorption, texture, gloss (or the lecture's r_a, r_d, r_s, s, r_r, r_t,
//!                   # n, sigma)
//! [[shapes]]    # type = "sphere" | "plane" | "box" | "mesh", material, translate, scale, rotate,
//!               # velocity (spheres, meshes)
//! ```

use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use std::collections::BTreeMap;
use std::fmt;
use toml::Spanned;

/// Three numbers.
pub type V3 = [f32; 3];

/// A colour or a scale: one number (the same on all three channels or axes)
/// or an array of three.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triple(pub [f32; 3]);

impl<'de> Deserialize<'de> for Triple {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Triple;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or an array of 3 numbers")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Triple, E> {
                Ok(Triple([v as f32; 3]))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Triple, E> {
                Ok(Triple([v as f32; 3]))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Triple, E> {
                Ok(Triple([v as f32; 3]))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Triple, A::Error> {
                let mut out = [0f32; 3];
                for (i, o) in out.iter_mut().enumerate() {
                    *o = seq
                        .next_element::<f32>()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<de::IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(4, &self));
                }
                Ok(Triple(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// The whole file.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// `[render]`.
    pub render: Option<Spanned<RenderDef>>,
    /// `[film]`.
    pub film: Option<Spanned<FilmDef>>,
    /// `[camera]` (required).
    pub camera: Option<Spanned<CameraDef>>,
    /// `[background]`.
    pub background: Option<Spanned<BackgroundDef>>,
    /// `[[lights]]`.
    #[serde(default)]
    pub lights: Vec<Spanned<LightDef>>,
    /// `[textures.NAME]`, by name.
    #[serde(default)]
    pub textures: BTreeMap<String, Spanned<TextureDef>>,
    /// `[materials.NAME]`, by name.
    #[serde(default)]
    pub materials: BTreeMap<String, Spanned<MaterialDef>>,
    /// `[[shapes]]`.
    #[serde(default)]
    pub shapes: Vec<Spanned<ShapeDef>>,
}

/// `[render]`: image size, samples, recursion, global light and medium.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub struct RenderDef {
    /// Image width in pixels.
    pub width: Option<Spanned<u64>>,
    /// Image height in pixels.
    pub height: Option<Spanned<u64>>,
    /// Samples per pixel.
    pub spp: Option<Spanned<u64>>,
    /// Bounces of reflection and refraction rays after the primary hit.
    pub max_depth: Option<Spanned<u64>>,
    /// The ambient light `L_a` that each material's `r_a` reflects.
    pub ambient: Option<Spanned<Triple>>,
    /// The refractive index of the space between the objects (`n_scene`).
    pub ior: Option<Spanned<f32>>,
    /// The per-pixel pattern: "hammersley" (default), "grid", "random",
    /// "poisson", "jitter", "adaptive", "sobol".
    pub sampler: Option<Spanned<String>>,
    /// The seed of the random samplers and of distribution effects.
    pub seed: Option<u64>,
    /// The reconstruction filter: "box" (default), "tent", "gaussian".
    pub filter: Option<Spanned<String>>,
    /// Its radius in pixels (default: 0.5 box, 1 tent, 1.5 gaussian).
    pub filter_radius: Option<Spanned<f32>>,
    /// Adaptive sampling's options.
    pub adaptive: Option<Spanned<AdaptiveDef>>,
    /// The mesh BVH's spatial splits (SBVH): up to this share of the
    /// triangle count again as extra references (0, the default: none).
    pub spatial_splits: Option<Spanned<f32>>,
    /// How the samples are shared among the pixels: "uniform" (default,
    /// `spp` each) or "variance" (`spp` on average, by the noise a pilot
    /// pass measures; needs the sobol or random sampler).
    pub allocation: Option<Spanned<String>>,
    /// Variance allocation: the pilot pass's samples per pixel (default:
    /// from `spp`).
    pub pilot_spp: Option<Spanned<u64>>,
}

/// `[render.adaptive]`.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveDef {
    /// The starting grid's cell side in pixels (a power of two, default 8).
    pub start: Option<u32>,
    /// Refinement levels below the pixel (default 2: quarter-pixel cells).
    pub finer: Option<u32>,
    /// The largest colour difference left unrefined (default 0.05).
    pub threshold: Option<f32>,
    /// "bilinear" (default), "constant" or "povray" (POV-Ray's +AM2 test).
    pub interpolation: Option<String>,
}

/// `[film]`: how linear radiance becomes 8-bit PNG values.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub struct FilmDef {
    /// `"srgb"` (the sRGB curve) or `"linear"` (`byte = offset + 255 * exposure * L`).
    pub encoding: Option<Spanned<String>>,
    /// The factor on the radiance before encoding (default 1).
    pub exposure: Option<Spanned<f32>>,
    /// Added to the byte value in the linear encoding (the card starts each pixel at 13).
    pub offset: Option<Spanned<f32>>,
    /// Linear encoding past 255: "clamp" (default) or "wrap" (the byte
    /// modulo 256, as the card program's `printf("%c", (int) v)`).
    pub overflow: Option<Spanned<String>>,
}

/// `[camera]`.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct CameraDef {
    /// The eye point.
    pub eye: V3,
    /// The point looked at (or give `direction`).
    pub look_at: Option<V3>,
    /// The view direction (or give `look_at`).
    pub direction: Option<V3>,
    /// The up direction (default `+y`).
    pub up: Option<V3>,
    /// The vertical field of view in degrees.
    pub fov: Option<Spanned<f32>>,
    /// The lens radius (depth of field; 0 is a pinhole).
    pub aperture: Option<Spanned<f32>>,
    /// The distance of the plane in focus (default: the distance to `look_at`).
    pub focus_distance: Option<Spanned<f32>>,
    /// The time interval `[open, close]` the exposure spans (motion blur, with
    /// moving shapes, comes with distribution ray tracing; default `[0, 0]`).
    pub shutter: Option<Spanned<[f32; 2]>>,
    /// The shape of the aperture: "disk" (default; `aperture` is its radius)
    /// or "square" (`aperture` is half its side).
    pub lens: Option<Spanned<String>>,
}

/// `[background]`: a colour or a sky gradient.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct BackgroundDef {
    /// One colour in every direction.
    pub color: Option<Triple>,
    /// A sky gradient.
    pub sky: Option<Spanned<SkyDef>>,
}

/// A sky gradient: `zenith + (horizon - zenith) * (1 - d·up)^exponent` for
/// the unit ray direction `d`; the card's sky is `horizon = [0.7, 0.6, 1]`,
/// `zenith = 0`, `up = +z`, `exponent = 4`.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct SkyDef {
    /// The colour straight up.
    pub zenith: Triple,
    /// The colour at the horizon.
    pub horizon: Triple,
    /// The up direction (default `+y`).
    pub up: Option<V3>,
    /// The exponent of the blend (default 1).
    pub exponent: Option<Spanned<f32>>,
}

/// `[[lights]]`.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct LightDef {
    /// `type`: "point", "directional", "rect", "disk" or "sphere".
    #[serde(rename = "type")]
    pub kind: Spanned<String>,
    /// A point light's position, an area light's corner or centre.
    pub position: Option<V3>,
    /// The direction the light travels in (directional lights).
    pub direction: Option<V3>,
    /// The colour (default white).
    pub color: Option<Triple>,
    /// The factor on the colour (default 1).
    pub intensity: Option<Spanned<f32>>,
    /// Point and area lights: `"inverse_square"` (the default) or `"none"`.
    pub falloff: Option<Spanned<String>>,
    /// A rectangle light's two edges from its corner `position`.
    pub edges: Option<[V3; 2]>,
    /// A disk light's normal (it shines to both sides).
    pub normal: Option<V3>,
    /// A disk or sphere light's radius (`position` is its centre).
    pub radius: Option<Spanned<f32>>,
}

/// `[textures.NAME]`.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct TextureDef {
    /// `type`: "checker".
    #[serde(rename = "type")]
    pub kind: Spanned<String>,
    /// The edge of a checker cell.
    pub size: Option<Spanned<f32>>,
    /// The colours of the even and the odd cells.
    pub colors: Option<[Triple; 2]>,
    /// The world axes the pattern varies along: `"xyz"` (default), `"xy"`, `"xz"`, ...
    pub axes: Option<Spanned<String>>,
    /// The origin of the cells (default 0).
    pub offset: Option<V3>,
}

/// `[materials.NAME]`: the lecture's parameters, under their names or their
/// symbols.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub struct MaterialDef {
    /// `r_a`, the ambient reflection.
    #[serde(alias = "r_a")]
    pub ambient: Option<Spanned<Triple>>,
    /// `r_d`, the diffuse reflection.
    #[serde(alias = "r_d")]
    pub diffuse: Option<Spanned<Triple>>,
    /// `r_s`, the specular reflection.
    #[serde(alias = "r_s")]
    pub specular: Option<Spanned<Triple>>,
    /// `s`, the Phong exponent.
    #[serde(alias = "s")]
    pub shininess: Option<Spanned<f32>>,
    /// `r_r`, the share of ideal mirror reflection.
    #[serde(alias = "r_r")]
    pub mirror: Option<Spanned<f32>>,
    /// `r_t`, the share of refracted light.
    #[serde(alias = "r_t")]
    pub transmission: Option<Spanned<f32>>,
    /// `n`, the refractive index inside.
    #[serde(alias = "n")]
    pub ior: Option<Spanned<f32>>,
    /// `sigma`, the absorption per unit length inside.
    #[serde(alias = "sigma")]
    pub absorption: Option<Spanned<f32>>,
    /// A texture's name, multiplying `r_a` and `r_d`.
    pub texture: Option<Spanned<String>>,
    /// Glossy reflection: the Phong exponent of the lobe that mirror rays
    /// are drawn from about the mirror direction (0 or absent: an ideal mirror).
    pub gloss: Option<Spanned<f32>>,
}

/// `[[shapes]]`: one table for every kind; which keys a kind takes is checked
/// after parsing (so that the error can say "a plane has no `radius`").
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct ShapeDef {
    /// `type`: "sphere", "plane", "box" or "mesh".
    #[serde(rename = "type")]
    pub kind: Spanned<String>,
    /// The material's name (meshes: default their MTL's, else grey).
    pub material: Option<Spanned<String>>,
    // sphere
    /// A sphere's centre.
    pub center: Option<V3>,
    /// Several spheres of one radius and material.
    pub centers: Option<Vec<V3>>,
    /// A sphere's radius.
    pub radius: Option<Spanned<f32>>,
    // plane
    /// A plane's normal.
    pub normal: Option<Spanned<V3>>,
    /// A point of a plane (default the origin).
    pub point: Option<V3>,
    // box
    /// A box's lower corner.
    pub min: Option<V3>,
    /// A box's upper corner.
    pub max: Option<Spanned<V3>>,
    // mesh
    /// A mesh's source: an OBJ file (relative to the scene file) or `builtin:NAME`.
    pub file: Option<Spanned<String>>,
    /// The mesh used when `file` is missing.
    pub fallback: Option<Spanned<FallbackDef>>,
    /// Smooth shading (vertex normals).
    pub smooth: Option<bool>,
    // every kind
    /// The translation, applied last.
    pub translate: Option<V3>,
    /// The scale: one number, or one per axis.
    pub scale: Option<Spanned<Triple>>,
    /// The rotations about x, y and z, in degrees.
    pub rotate: Option<V3>,
    /// Spheres and meshes: linear motion, units per unit of time (the
    /// position given is the one at time 0); see `[camera] shutter`.
    pub velocity: Option<V3>,
}

/// The mesh used when a mesh's `file` is missing, with its own placement
/// (applied before the shape's).
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct FallbackDef {
    /// The mesh source.
    pub file: String,
    /// The translation, applied last.
    pub translate: Option<V3>,
    /// The scale: one number, or one per axis.
    pub scale: Option<Spanned<Triple>>,
    /// The rotations about x, y and z, in degrees.
    pub rotate: Option<V3>,
}
