//! Scenes: the TOML scene file ([`format`]), checked and resolved into a
//! [`Scene`] (materials by index, shapes in one array per kind, meshes
//! concatenated into one [`TriangleMesh`]), and [`SceneFeatures`], what the
//! scene uses, derived on load so that the renderer builds only the
//! structures and runs only the code paths that the scene needs.
//!
//! Errors name the scene file and the line: syntax errors, unknown keys
//! and wrong types through the spans of `toml`'s errors; missing keys,
//! unknown material and texture names, out-of-range values and unreadable
//! meshes through the spans kept with the values ([`toml::Spanned`]).
//!
//! The shading parameters are the lecture's (Gumhold, "Raytracing"):
//! ambient `r_a`, diffuse `r_d`, specular `r_s` with shininess `s` (Phong),
//! the mirror share `r_r`, the transmission share `r_t`, the refractive
//! index `n` and the absorption `sigma` of transparent shadows.

pub mod format;
pub mod mesh;

use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::geometry::aabox::AaBox;
use crate::geometry::plane::Plane;
use crate::geometry::sphere::Sphere;
use crate::render::filter::{Filter, FilterKind};
use crate::render::sampling::{AdaptiveOptions, Interpolation, SamplerKind};
use format::{SceneFile, ShapeDef, Triple};
use glam::Vec3;
use mesh::Transform;
use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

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

/// `[render]`, resolved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub max_depth: u32,
    /// The ambient light `L_a`.
    pub ambient: Vec3,
    /// The refractive index of the space between objects.
    pub ior: f32,
    pub sampler: SamplerKind,
    pub seed: u64,
    pub filter: Filter,
    pub adaptive: AdaptiveOptions,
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
    pub encoding: Encoding,
    pub exposure: f32,
    pub offset: f32,
    /// Linear encoding: bytes past 255 wrap modulo 256 (the card program's
    /// `printf("%c", (int) v)`) instead of clamping.
    pub wrap: bool,
}

/// The shape of a thin lens's aperture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LensShape {
    /// A disk of radius `aperture`.
    Disk,
    /// A square of half-side `aperture` (the card program's lens).
    Square,
}

/// `[camera]`, resolved: unit `forward`, `up` orthogonal to it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraDesc {
    pub eye: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov: f32,
    /// The thin lens: the aperture's radius (0: a pinhole) and shape.
    pub aperture: f32,
    pub lens: LensShape,
    /// The distance of the plane in focus, along `forward`.
    pub focus_distance: f32,
    /// The exposure interval `[open, close]`; each ray takes a time in it.
    pub shutter: [f32; 2],
}

/// What a ray that leaves the scene sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Background {
    Color(Vec3),
    /// `zenith + (horizon - zenith) * (1 - d·up)^exponent`.
    Sky {
        zenith: Vec3,
        horizon: Vec3,
        up: Vec3,
        exponent: f32,
    },
}

/// How a point light's radiance falls off with the distance `r`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Falloff {
    /// `1 / r²`.
    InverseSquare,
    /// Constant (the card's light).
    None,
}

/// A light source.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    Point {
        position: Vec3,
        color: Vec3,
        falloff: Falloff,
    },
    /// Light from infinitely far away, travelling along the unit `direction`.
    Directional { direction: Vec3, color: Vec3 },
    /// A parallelogram: `corner + a u + b v` for `a, b` in `[0, 1]`.
    Rect {
        corner: Vec3,
        u: Vec3,
        v: Vec3,
        color: Vec3,
        falloff: Falloff,
    },
    /// A disk of `radius` about `center` with the unit `normal`.
    Disk {
        center: Vec3,
        normal: Vec3,
        radius: f32,
        color: Vec3,
        falloff: Falloff,
    },
    /// A sphere of `radius` about `center` (sampled on the half facing the
    /// shading point).
    Sphere {
        center: Vec3,
        radius: f32,
        color: Vec3,
        falloff: Falloff,
    },
}

impl Light {
    /// Whether the light has an extent (sampled per sample: soft shadows).
    pub fn is_area(&self) -> bool {
        matches!(
            self,
            Light::Rect { .. } | Light::Disk { .. } | Light::Sphere { .. }
        )
    }
}

/// The lecture's material parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// `r_a`, times the texture.
    pub ambient: Vec3,
    /// `r_d`, times the texture.
    pub diffuse: Vec3,
    /// `r_s`.
    pub specular: Vec3,
    /// `s`, the Phong exponent.
    pub shininess: f32,
    /// `r_r`, the share of ideal mirror reflection.
    pub mirror: f32,
    /// `r_t`, the share of refracted light.
    pub transmission: f32,
    /// `n`, the refractive index inside.
    pub ior: f32,
    /// `sigma`, the absorption per unit length inside.
    pub absorption: f32,
    pub texture: Option<u32>,
    /// The Phong exponent of the glossy reflection lobe; 0: ideal mirror.
    pub gloss: f32,
}

impl Default for Material {
    /// Black: every parameter 0, except `s` = 10 and `n` = 1.
    fn default() -> Self {
        Material {
            ambient: Vec3::ZERO,
            diffuse: Vec3::ZERO,
            specular: Vec3::ZERO,
            shininess: 10.0,
            mirror: 0.0,
            transmission: 0.0,
            ior: 1.0,
            absorption: 0.0,
            texture: None,
            gloss: 0.0,
        }
    }
}

/// The material of mesh triangles that have none: grey, diffuse.
pub const DEFAULT_MATERIAL: Material = Material {
    ambient: Vec3::splat(0.1),
    diffuse: Vec3::splat(0.7),
    specular: Vec3::ZERO,
    shininess: 10.0,
    mirror: 0.0,
    transmission: 0.0,
    ior: 1.0,
    absorption: 0.0,
    texture: None,
    gloss: 0.0,
};

/// A texture: a colour per point of space that multiplies `r_a` and `r_d`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Texture {
    /// Cells of edge `size` along the chosen axes, coloured by the parity of
    /// the sum of the cell numbers (`colors[0]` even, `colors[1]` odd).
    Checker {
        size: f32,
        colors: [Vec3; 2],
        axes: [bool; 3],
        offset: Vec3,
    },
}

impl Texture {
    #[inline]
    pub fn eval(&self, p: Vec3) -> Vec3 {
        match *self {
            Texture::Checker {
                size,
                colors,
                axes,
                offset,
            } => {
                let q = (p - offset) / size;
                let mut s = 0i64;
                for a in 0..3 {
                    if axes[a] {
                        s += q[a].floor() as i64;
                    }
                }
                colors[(s & 1) as usize]
            }
        }
    }
}

/// What a scene uses, derived on load. The renderer picks a monomorphised
/// path from it; a feature that is absent costs nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SceneFeatures {
    pub triangles: bool,
    pub spheres: bool,
    pub boxes: bool,
    pub planes: bool,
    /// Some shape's material transmits (`r_t > 0`): refraction rays and
    /// transparent shadows.
    pub transparency: bool,
    /// Some shape's material reflects (`r_r > 0`).
    pub mirrors: bool,
    pub textures: bool,
    pub smooth_normals: bool,
    pub point_lights: bool,
    pub directional_lights: bool,
    /// More than one sample per pixel.
    pub supersampling: bool,
    /// The distribution effects: some light has an extent, the camera a
    /// lens, something moves while the shutter is open, some mirror is glossy.
    pub area_lights: bool,
    pub depth_of_field: bool,
    pub motion: bool,
    pub glossy: bool,
}

impl SceneFeatures {
    /// Whether any sample draws its own parameters (lens, time, light
    /// position, glossy direction).
    pub fn distribution(&self) -> bool {
        self.area_lights || self.depth_of_field || self.motion || self.glossy
    }
}

impl fmt::Display for SceneFeatures {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let names = [
            (self.triangles, "triangles"),
            (self.spheres, "spheres"),
            (self.boxes, "boxes"),
            (self.planes, "planes"),
            (self.transparency, "transparency"),
            (self.mirrors, "mirrors"),
            (self.textures, "textures"),
            (self.smooth_normals, "smooth normals"),
            (self.point_lights, "point lights"),
            (self.directional_lights, "directional lights"),
            (self.supersampling, "supersampling"),
            (self.area_lights, "area lights"),
            (self.depth_of_field, "depth of field"),
            (self.motion, "motion"),
            (self.glossy, "glossy reflection"),
        ];
        let on: Vec<&str> = names.iter().filter(|x| x.0).map(|x| x.1).collect();
        if on.is_empty() {
            f.write_str("nothing")
        } else {
            f.write_str(&on.join(", "))
        }
    }
}

/// A sphere in linear motion: at time `t` its centre is
/// `sphere.center + velocity * t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingSphere {
    pub sphere: Sphere,
    pub velocity: Vec3,
    pub material: u32,
}

/// A mesh instance in linear motion: at time `t` its vertices are
/// `mesh + velocity * t` (flat shaded).
#[derive(Clone, Debug)]
pub struct MovingMesh {
    pub mesh: TriangleMesh,
    pub velocity: Vec3,
    pub materials: Vec<u32>,
}

/// A loaded, checked scene.
#[derive(Clone, Debug)]
pub struct Scene {
    pub path: PathBuf,
    pub settings: Settings,
    pub film: FilmSettings,
    pub camera: CameraDesc,
    pub background: Background,
    pub lights: Vec<Light>,
    pub materials: Vec<Material>,
    pub material_names: Vec<String>,
    pub textures: Vec<Texture>,
    pub spheres: Vec<Sphere>,
    pub sphere_materials: Vec<u32>,
    pub boxes: Vec<AaBox>,
    pub box_materials: Vec<u32>,
    pub planes: Vec<Plane>,
    pub plane_materials: Vec<u32>,
    /// Every mesh of the scene, concatenated.
    pub mesh: TriangleMesh,
    pub triangle_materials: Vec<u32>,
    /// Per vertex of `mesh`: the smooth shading normal, or zero where the
    /// mesh is flat-shaded. Empty when no mesh is smooth.
    pub vertex_normals: Vec<Vec3>,
    /// Shapes that move while the shutter is open (empty when it is not).
    pub moving_spheres: Vec<MovingSphere>,
    pub moving_meshes: Vec<MovingMesh>,
    pub features: SceneFeatures,
    /// What the loader chose that the user should know (a fallback mesh).
    pub notes: Vec<String>,
}

impl Scene {
    /// Re-derive [`SceneFeatures`] (after changing the scene by hand).
    pub fn update_features(&mut self) {
        let mut used = vec![false; self.materials.len()];
        for ids in [
            &self.sphere_materials,
            &self.box_materials,
            &self.plane_materials,
            &self.triangle_materials,
        ] {
            for &m in ids.iter() {
                used[m as usize] = true;
            }
        }
        for m in &self.moving_spheres {
            used[m.material as usize] = true;
        }
        for m in &self.moving_meshes {
            for &i in &m.materials {
                used[i as usize] = true;
            }
        }
        let all: Vec<Material> = self
            .materials
            .iter()
            .zip(&used)
            .filter(|x| *x.1)
            .map(|x| *x.0)
            .collect();
        self.features = SceneFeatures {
            triangles: !self.mesh.is_empty(),
            spheres: !self.spheres.is_empty(),
            boxes: !self.boxes.is_empty(),
            planes: !self.planes.is_empty(),
            transparency: all.iter().any(|m| m.transmission > 0.0),
            mirrors: all.iter().any(|m| m.mirror > 0.0),
            textures: all.iter().any(|m| m.texture.is_some()),
            smooth_normals: self.vertex_normals.iter().any(|n| *n != Vec3::ZERO),
            point_lights: self.lights.iter().any(|l| matches!(l, Light::Point { .. })),
            directional_lights: self
                .lights
                .iter()
                .any(|l| matches!(l, Light::Directional { .. })),
            supersampling: self.settings.spp > 1,
            area_lights: self.lights.iter().any(Light::is_area),
            depth_of_field: self.camera.aperture > 0.0,
            motion: !(self.moving_spheres.is_empty() && self.moving_meshes.is_empty()),
            glossy: all.iter().any(|m| m.mirror > 0.0 && m.gloss > 0.0)
                || self.moving_spheres.iter().any(|m| {
                    let x = &self.materials[m.material as usize];
                    x.mirror > 0.0 && x.gloss > 0.0
                }),
        };
    }

    /// Primitives of every kind.
    pub fn primitive_count(&self) -> usize {
        self.mesh.len()
            + self.spheres.len()
            + self.boxes.len()
            + self.planes.len()
            + self.moving_spheres.len()
            + self
                .moving_meshes
                .iter()
                .map(|m| m.mesh.len())
                .sum::<usize>()
    }
}

/// Load and check a scene file.
pub fn load(path: &Path) -> Result<Scene> {
    if let Some(name) = path.to_str().and_then(|s| s.strip_prefix("builtin:")) {
        let text = BUILTIN
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
                Error::invalid(format!(
                    "unknown built-in scene '{name}' (known: {})",
                    names.join(", ")
                ))
            })?;
        // Relative paths in a built-in scene resolve from the crate's scenes/.
        return parse(
            text,
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("scenes")
                .join(format!("{name}.toml")),
        );
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(&text, path)
}

/// Parse and check the text of a scene file; `path` names it in errors, and
/// mesh files are found relative to its directory.
/// The scenes compiled into the binary, loaded as `builtin:NAME`.
pub const BUILTIN: &[(&str, &str)] = &[
    ("card", include_str!("../../scenes/card.toml")),
    ("whitted", include_str!("../../scenes/whitted.toml")),
];

pub fn parse(text: &str, path: &Path) -> Result<Scene> {
    let cx = Ctx { path, src: text };
    let file: SceneFile = toml::from_str(text).map_err(|e| cx.toml_error(&e))?;
    Resolver::new(cx).resolve(file)
}

/// The scene file's text, for turning spans into lines.
struct Ctx<'a> {
    path: &'a Path,
    src: &'a str,
}

impl Ctx<'_> {
    fn line(&self, offset: usize) -> usize {
        let end = offset.min(self.src.len());
        self.src.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    fn line_text(&self, line: usize) -> &str {
        self.src.lines().nth(line - 1).unwrap_or("").trim()
    }

    fn err(&self, span: &Range<usize>, msg: impl Into<String>) -> Error {
        Error::parse(self.path, self.line(span.start), msg)
    }

    fn toml_error(&self, e: &toml::de::Error) -> Error {
        let msg = e.message().trim().to_string();
        match e.span() {
            Some(s) => {
                let line = self.line(s.start);
                let text = self.line_text(line);
                if text.is_empty() {
                    Error::parse(self.path, line, msg)
                } else {
                    Error::parse(self.path, line, format!("{msg} (at `{text}`)"))
                }
            }
            None => Error::format(self.path, msg),
        }
    }
}

fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from(a)
}

fn rgb(t: Triple) -> Vec3 {
    Vec3::from(t.0)
}

struct Resolver<'a> {
    cx: Ctx<'a>,
    base: PathBuf,
    scene: Scene,
    material_index: BTreeMap<String, u32>,
    default_material: Option<u32>,
    smooth_any: bool,
}

impl<'a> Resolver<'a> {
    fn new(cx: Ctx<'a>) -> Self {
        let base = cx
            .path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        let scene = Scene {
            path: cx.path.to_path_buf(),
            settings: Settings {
                width: 512,
                height: 512,
                spp: 1,
                max_depth: 5,
                ambient: Vec3::ONE,
                ior: 1.0,
                sampler: SamplerKind::Hammersley,
                seed: 0,
                filter: Filter::default(),
                adaptive: AdaptiveOptions::default(),
            },
            film: FilmSettings {
                encoding: Encoding::Srgb,
                exposure: 1.0,
                offset: 0.0,
                wrap: false,
            },
            camera: CameraDesc {
                eye: Vec3::ZERO,
                forward: Vec3::NEG_Z,
                up: Vec3::Y,
                fov: 45.0,
                aperture: 0.0,
                lens: LensShape::Disk,
                focus_distance: 1.0,
                shutter: [0.0, 0.0],
            },
            background: Background::Color(Vec3::ZERO),
            lights: Vec::new(),
            materials: Vec::new(),
            material_names: Vec::new(),
            textures: Vec::new(),
            spheres: Vec::new(),
            sphere_materials: Vec::new(),
            boxes: Vec::new(),
            box_materials: Vec::new(),
            planes: Vec::new(),
            plane_materials: Vec::new(),
            mesh: TriangleMesh::default(),
            triangle_materials: Vec::new(),
            vertex_normals: Vec::new(),
            moving_spheres: Vec::new(),
            moving_meshes: Vec::new(),
            features: SceneFeatures::default(),
            notes: Vec::new(),
        };
        Resolver {
            cx,
            base,
            scene,
            material_index: BTreeMap::new(),
            default_material: None,
            smooth_any: false,
        }
    }

    fn resolve(mut self, f: SceneFile) -> Result<Scene> {
        if let Some(r) = &f.render {
            self.render(r)?;
        }
        if let Some(fm) = &f.film {
            self.film(fm)?;
        }
        let Some(cam) = &f.camera else {
            return Err(Error::format(
                self.cx.path,
                "the scene has no [camera] table (eye, look_at or direction, up, fov)",
            ));
        };
        self.camera(cam)?;
        if let Some(b) = &f.background {
            self.background(b)?;
        }
        for (i, l) in f.lights.iter().enumerate() {
            self.light(i, l)?;
        }
        let mut texture_index = BTreeMap::new();
        for (name, t) in &f.textures {
            texture_index.insert(name.clone(), self.scene.textures.len() as u32);
            let tex = self.texture(name, t)?;
            self.scene.textures.push(tex);
        }
        for (name, m) in &f.materials {
            let mat = self.material(name, m, &texture_index)?;
            self.material_index
                .insert(name.clone(), self.scene.materials.len() as u32);
            self.scene.materials.push(mat);
            self.scene.material_names.push(name.clone());
        }
        for (i, s) in f.shapes.iter().enumerate() {
            self.shape(i, s)?;
        }
        if !self.smooth_any {
            self.scene.vertex_normals.clear();
        }
        self.scene.update_features();
        Ok(self.scene)
    }

    fn render(&mut self, r: &Spanned<format::RenderDef>) -> Result<()> {
        let r = r.get_ref();
        let s = &mut self.scene.settings;
        let num = |v: &Option<Spanned<u64>>, d: u32| v.as_ref().map_or(d as u64, |x| *x.get_ref());
        let (w, h) = (num(&r.width, s.width), num(&r.height, s.height));
        let (spp, depth) = (num(&r.spp, s.spp), num(&r.max_depth, s.max_depth));
        if let Err(e) = check_limits(w, h, spp, depth) {
            let span = [&r.width, &r.height, &r.spp, &r.max_depth]
                .iter()
                .find_map(|x| x.as_ref().map(|x| x.span()))
                .unwrap_or(0..0);
            return Err(self.cx.err(&span, format!("[render]: {e}")));
        }
        (s.width, s.height, s.spp, s.max_depth) = (w as u32, h as u32, spp as u32, depth as u32);
        if let Some(a) = &r.ambient {
            self.scene.settings.ambient = self.colour(a, "[render] `ambient`")?;
        }
        if let Some(n) = &r.ior {
            let v = *n.get_ref();
            if !(v.is_finite() && v > 0.0) {
                return Err(self.cx.err(
                    &n.span(),
                    format!("[render] `ior` must be positive, got {v}"),
                ));
            }
            self.scene.settings.ior = v;
        }
        let st = &mut self.scene.settings;
        if let Some(k) = &r.sampler {
            st.sampler = SamplerKind::parse(k.get_ref()).ok_or_else(|| {
                self.cx.err(
                    &k.span(),
                    format!(
                        "[render] `sampler` is \"hammersley\", \"grid\", \"random\", \"poisson\", \
                         \"jitter\" or \"adaptive\", not \"{}\"",
                        k.get_ref()
                    ),
                )
            })?;
        }
        if let Some(seed) = r.seed {
            st.seed = seed;
        }
        let kind = match &r.filter {
            Some(f) => FilterKind::parse(f.get_ref()).ok_or_else(|| {
                self.cx.err(
                    &f.span(),
                    format!(
                        "[render] `filter` is \"box\", \"tent\" or \"gaussian\", not \"{}\"",
                        f.get_ref()
                    ),
                )
            })?,
            None => FilterKind::Box,
        };
        let radius = r.filter_radius.as_ref().map(|x| *x.get_ref());
        st.filter = Filter::new(kind, radius).map_err(|e| {
            let span = r.filter_radius.as_ref().map_or(0..0, |x| x.span());
            self.cx.err(&span, format!("[render]: {e}"))
        })?;
        if let Some(a) = &r.adaptive {
            let ad = a.get_ref();
            let d = AdaptiveOptions::default();
            let interpolation = match ad.interpolation.as_deref() {
                None | Some("bilinear") => Interpolation::Bilinear,
                Some("constant") => Interpolation::Constant,
                Some(other) => {
                    return Err(self.cx.err(
                        &a.span(),
                        format!(
                            "[render] adaptive `interpolation` is \"bilinear\" or \"constant\", \
                             not \"{other}\""
                        ),
                    ));
                }
            };
            let opts = AdaptiveOptions {
                start: ad.start.unwrap_or(d.start),
                finer: ad.finer.unwrap_or(d.finer),
                threshold: ad.threshold.unwrap_or(d.threshold),
                interpolation,
            };
            opts.check(crate::render::integrator::whitted::TILE)
                .map_err(|e| self.cx.err(&a.span(), format!("[render] adaptive: {e}")))?;
            st.adaptive = opts;
        }
        Ok(())
    }

    fn colour(&self, c: &Spanned<Triple>, what: &str) -> Result<Vec3> {
        let v = rgb(*c.get_ref());
        if !v.is_finite() || v.min_element() < 0.0 {
            return Err(self.cx.err(
                &c.span(),
                format!("{what} must be finite and not negative, got {v}"),
            ));
        }
        Ok(v)
    }

    fn positive(&self, x: &Spanned<f32>, what: &str) -> Result<f32> {
        let v = *x.get_ref();
        if !(v.is_finite() && v > 0.0) {
            return Err(self
                .cx
                .err(&x.span(), format!("{what} must be positive, got {v}")));
        }
        Ok(v)
    }

    fn film(&mut self, f: &Spanned<format::FilmDef>) -> Result<()> {
        let fd = f.get_ref();
        if let Some(e) = &fd.encoding {
            self.scene.film.encoding = match e.get_ref().as_str() {
                "srgb" => Encoding::Srgb,
                "linear" => Encoding::Linear,
                other => {
                    return Err(self.cx.err(
                        &e.span(),
                        format!("[film] `encoding` is \"srgb\" or \"linear\", not \"{other}\""),
                    ));
                }
            };
        }
        if let Some(x) = &fd.exposure {
            self.scene.film.exposure = self.positive(x, "[film] `exposure`")?;
        }
        if let Some(o) = &fd.offset {
            let v = *o.get_ref();
            if !v.is_finite() {
                return Err(self.cx.err(&o.span(), "[film] `offset` must be finite"));
            }
            if self.scene.film.encoding != Encoding::Linear {
                return Err(self.cx.err(
                    &o.span(),
                    "[film] `offset` applies to encoding = \"linear\" only",
                ));
            }
            self.scene.film.offset = v;
        }
        if let Some(o) = &fd.overflow {
            self.scene.film.wrap = match o.get_ref().as_str() {
                "clamp" => false,
                "wrap" => true,
                other => {
                    return Err(self.cx.err(
                        &o.span(),
                        format!("[film] `overflow` is \"clamp\" or \"wrap\", not \"{other}\""),
                    ));
                }
            };
            if self.scene.film.wrap && self.scene.film.encoding != Encoding::Linear {
                return Err(self.cx.err(
                    &o.span(),
                    "[film] `overflow = \"wrap\"` applies to encoding = \"linear\" only",
                ));
            }
        }
        Ok(())
    }

    fn camera(&mut self, c: &Spanned<format::CameraDef>) -> Result<()> {
        let span = c.span();
        let cd = c.get_ref();
        let err = |m: String| self.cx.err(&span, format!("[camera]: {m}"));
        let eye = v3(cd.eye);
        let (forward, dist) = match (cd.look_at, cd.direction) {
            (Some(_), Some(_)) => {
                return Err(err("give `look_at` or `direction`, not both".into()));
            }
            (None, None) => return Err(err("missing `look_at` or `direction`".into())),
            (Some(t), None) => (v3(t) - eye, (v3(t) - eye).length()),
            (None, Some(d)) => (v3(d), 1.0),
        };
        let up = v3(cd.up.unwrap_or([0.0, 1.0, 0.0]));
        if !eye.is_finite() || !forward.is_finite() || !up.is_finite() {
            return Err(err(
                "`eye`, `look_at`, `direction` and `up` must be finite".into()
            ));
        }
        let Some(forward) = forward.try_normalize() else {
            return Err(err(
                "the view direction is zero (`look_at` equals `eye`?)".into()
            ));
        };
        let Some(up) = (up - forward * up.dot(forward)).try_normalize() else {
            return Err(err("`up` is zero or parallel to the view direction".into()));
        };
        let mut cam = CameraDesc {
            eye,
            forward,
            up,
            fov: 45.0,
            aperture: 0.0,
            lens: LensShape::Disk,
            focus_distance: dist,
            shutter: [0.0, 0.0],
        };
        if let Some(f) = &cd.fov {
            let v = *f.get_ref();
            if !(v > 0.0 && v < 180.0) {
                return Err(self.cx.err(
                    &f.span(),
                    format!("[camera] `fov` (degrees) must be in (0, 180), got {v}"),
                ));
            }
            cam.fov = v;
        }
        if let Some(a) = &cd.aperture {
            let v = *a.get_ref();
            if !(v.is_finite() && v >= 0.0) {
                return Err(self.cx.err(
                    &a.span(),
                    format!("[camera] `aperture` must be >= 0, got {v}"),
                ));
            }
            cam.aperture = v;
        }
        if let Some(l) = &cd.lens {
            cam.lens = match l.get_ref().as_str() {
                "disk" => LensShape::Disk,
                "square" => LensShape::Square,
                other => {
                    return Err(self.cx.err(
                        &l.span(),
                        format!("[camera] `lens` is \"disk\" or \"square\", not \"{other}\""),
                    ));
                }
            };
        }
        if let Some(d) = &cd.focus_distance {
            cam.focus_distance = self.positive(d, "[camera] `focus_distance`")?;
        }
        if let Some(sh) = &cd.shutter {
            let [a, b] = *sh.get_ref();
            if !(a.is_finite() && b.is_finite() && a <= b) {
                return Err(self.cx.err(
                    &sh.span(),
                    format!(
                        "[camera] `shutter` is [open, close] with open <= close, got [{a}, {b}]"
                    ),
                ));
            }
            cam.shutter = [a, b];
        }
        self.scene.camera = cam;
        Ok(())
    }

    fn background(&mut self, b: &Spanned<format::BackgroundDef>) -> Result<()> {
        let bd = b.get_ref();
        let span = b.span();
        self.scene.background = match (&bd.color, &bd.sky) {
            (Some(c), None) => Background::Color(
                self.colour(&Spanned::new(span.clone(), *c), "[background] `color`")?,
            ),
            (None, Some(s)) => {
                let sd = s.get_ref();
                let z = self.colour(&Spanned::new(s.span(), sd.zenith), "sky `zenith`")?;
                let h = self.colour(&Spanned::new(s.span(), sd.horizon), "sky `horizon`")?;
                let up = v3(sd.up.unwrap_or([0.0, 1.0, 0.0]));
                let Some(up) = up.try_normalize() else {
                    return Err(self
                        .cx
                        .err(&s.span(), "sky `up` must be a non-zero direction"));
                };
                let exponent = match &sd.exponent {
                    Some(e) => self.positive(e, "sky `exponent`")?,
                    None => 1.0,
                };
                Background::Sky {
                    zenith: z,
                    horizon: h,
                    up,
                    exponent,
                }
            }
            _ => {
                return Err(self
                    .cx
                    .err(&span, "[background] takes `color` or `sky` (one of them)"));
            }
        };
        Ok(())
    }

    fn light(&mut self, i: usize, l: &Spanned<format::LightDef>) -> Result<()> {
        let ld = l.get_ref();
        let span = l.span();
        let what = format!("lights[{i}]");
        let color = self.colour(
            &Spanned::new(span.clone(), ld.color.unwrap_or(Triple([1.0; 3]))),
            &format!("{what} `color`"),
        )?;
        let intensity = match &ld.intensity {
            Some(x) => {
                let v = *x.get_ref();
                if !(v.is_finite() && v >= 0.0) {
                    return Err(self.cx.err(
                        &x.span(),
                        format!("{what} `intensity` must be >= 0, got {v}"),
                    ));
                }
                v
            }
            None => 1.0,
        };
        let color = color * intensity;
        let kind = ld.kind.get_ref().as_str();
        let allowed: &[&str] = match kind {
            "point" => &["position", "falloff"],
            "directional" => &["direction"],
            "rect" => &["position", "edges", "falloff"],
            "disk" => &["position", "normal", "radius", "falloff"],
            "sphere" => &["position", "radius", "falloff"],
            _ => &[],
        };
        if !allowed.is_empty() {
            let given = [
                ("position", ld.position.is_some()),
                ("direction", ld.direction.is_some()),
                ("falloff", ld.falloff.is_some()),
                ("edges", ld.edges.is_some()),
                ("normal", ld.normal.is_some()),
                ("radius", ld.radius.is_some()),
            ];
            for (key, present) in given {
                if present && !allowed.contains(&key) {
                    return Err(self.cx.err(
                        &span,
                        format!(
                            "{what}: a {kind} light has no `{key}` (its keys: type, color, \
                             intensity, {})",
                            allowed.join(", ")
                        ),
                    ));
                }
            }
        }
        let falloff = match &ld.falloff {
            None => Falloff::InverseSquare,
            Some(f) => match f.get_ref().as_str() {
                "inverse_square" => Falloff::InverseSquare,
                "none" => Falloff::None,
                other => {
                    return Err(self.cx.err(
                        &f.span(),
                        format!(
                            "{what} `falloff` is \"inverse_square\" or \"none\", not \"{other}\""
                        ),
                    ));
                }
            },
        };
        let position = || -> Result<Vec3> {
            ld.position
                .map(v3)
                .filter(|p| p.is_finite())
                .ok_or_else(|| {
                    self.cx.err(
                        &span,
                        format!("{what}: a {kind} light needs a finite `position`"),
                    )
                })
        };
        let radius = || -> Result<f32> {
            match &ld.radius {
                Some(r) => self.positive(r, &format!("{what} `radius`")),
                None => Err(self
                    .cx
                    .err(&span, format!("{what}: a {kind} light needs a `radius`"))),
            }
        };
        let light = match kind {
            "rect" => {
                let corner = position()?;
                let Some([u, v]) = ld.edges.map(|[a, b]| [v3(a), v3(b)]) else {
                    return Err(self.cx.err(
                        &span,
                        format!("{what}: a rect light needs `edges` (two vectors from its corner)"),
                    ));
                };
                if !(u.is_finite() && v.is_finite()) || u.cross(v).length_squared() == 0.0 {
                    return Err(self.cx.err(
                        &span,
                        format!(
                            "{what}: the `edges` of a rect light must be finite and not parallel"
                        ),
                    ));
                }
                Light::Rect {
                    corner,
                    u,
                    v,
                    color,
                    falloff,
                }
            }
            "disk" => {
                let center = position()?;
                let Some(normal) = ld
                    .normal
                    .map(v3)
                    .filter(|n| n.is_finite())
                    .and_then(Vec3::try_normalize)
                else {
                    return Err(self.cx.err(
                        &span,
                        format!("{what}: a disk light needs a non-zero `normal`"),
                    ));
                };
                Light::Disk {
                    center,
                    normal,
                    radius: radius()?,
                    color,
                    falloff,
                }
            }
            "sphere" => Light::Sphere {
                center: position()?,
                radius: radius()?,
                color,
                falloff,
            },
            "point" => {
                if ld.direction.is_some() {
                    return Err(self
                        .cx
                        .err(&span, format!("{what}: a point light has no `direction`")));
                }
                let Some(p) = ld.position.map(v3).filter(|p| p.is_finite()) else {
                    return Err(self.cx.err(
                        &span,
                        format!("{what}: a point light needs a finite `position`"),
                    ));
                };
                let falloff = match &ld.falloff {
                    None => Falloff::InverseSquare,
                    Some(f) => match f.get_ref().as_str() {
                        "inverse_square" => Falloff::InverseSquare,
                        "none" => Falloff::None,
                        other => {
                            return Err(self.cx.err(
                                &f.span(),
                                format!(
                                    "{what} `falloff` is \"inverse_square\" or \"none\", not \"{other}\""
                                ),
                            ));
                        }
                    },
                };
                Light::Point {
                    position: p,
                    color,
                    falloff,
                }
            }
            "directional" => {
                if ld.position.is_some() || ld.falloff.is_some() {
                    return Err(self.cx.err(
                        &span,
                        format!("{what}: a directional light has no `position` or `falloff`"),
                    ));
                }
                let Some(d) = ld
                    .direction
                    .map(v3)
                    .filter(|d| d.is_finite())
                    .and_then(Vec3::try_normalize)
                else {
                    return Err(self.cx.err(
                        &span,
                        format!("{what}: a directional light needs a non-zero `direction`"),
                    ));
                };
                Light::Directional {
                    direction: d,
                    color,
                }
            }
            other => {
                return Err(self.cx.err(
                    &ld.kind.span(),
                    format!(
                        "{what}: unknown light type \"{other}\" (point, directional, rect, disk, \
                         sphere)"
                    ),
                ));
            }
        };
        self.scene.lights.push(light);
        Ok(())
    }

    fn texture(&self, name: &str, t: &Spanned<format::TextureDef>) -> Result<Texture> {
        let td = t.get_ref();
        let what = format!("texture `{name}`");
        if td.kind.get_ref() != "checker" {
            return Err(self.cx.err(
                &td.kind.span(),
                format!(
                    "{what}: unknown texture type \"{}\" (checker)",
                    td.kind.get_ref()
                ),
            ));
        }
        let size = match &td.size {
            Some(s) => self.positive(s, &format!("{what} `size`"))?,
            None => 1.0,
        };
        let colors = match td.colors {
            Some([a, b]) => [
                self.colour(&Spanned::new(t.span(), a), &format!("{what} `colors`"))?,
                self.colour(&Spanned::new(t.span(), b), &format!("{what} `colors`"))?,
            ],
            None => [Vec3::ONE, Vec3::ZERO],
        };
        let mut axes = [true; 3];
        if let Some(a) = &td.axes {
            axes = [false; 3];
            let s = a.get_ref();
            for ch in s.chars() {
                let k = match ch {
                    'x' => 0,
                    'y' => 1,
                    'z' => 2,
                    _ => 3,
                };
                if k == 3 || axes[k] {
                    return Err(self.cx.err(
                        &a.span(),
                        format!("{what} `axes` takes distinct letters x, y, z, got \"{s}\""),
                    ));
                }
                axes[k] = true;
            }
            if s.is_empty() {
                return Err(self.cx.err(&a.span(), format!("{what} `axes` is empty")));
            }
        }
        let offset = v3(td.offset.unwrap_or([0.0; 3]));
        if !offset.is_finite() {
            return Err(self
                .cx
                .err(&t.span(), format!("{what} `offset` must be finite")));
        }
        Ok(Texture::Checker {
            size,
            colors,
            axes,
            offset,
        })
    }

    fn material(
        &self,
        name: &str,
        m: &Spanned<format::MaterialDef>,
        textures: &BTreeMap<String, u32>,
    ) -> Result<Material> {
        let md = m.get_ref();
        let what = format!("material `{name}`");
        let mut out = Material::default();
        let col = |c: &Option<Spanned<Triple>>, key: &str, d: Vec3| -> Result<Vec3> {
            c.as_ref()
                .map_or(Ok(d), |c| self.colour(c, &format!("{what} `{key}`")))
        };
        out.ambient = col(&md.ambient, "ambient", out.ambient)?;
        out.diffuse = col(&md.diffuse, "diffuse", out.diffuse)?;
        out.specular = col(&md.specular, "specular", out.specular)?;
        let range =
            |x: &Option<Spanned<f32>>, key: &str, lo: f32, hi: f32, d: f32| -> Result<f32> {
                let Some(x) = x else { return Ok(d) };
                let v = *x.get_ref();
                if !(v >= lo && v <= hi) {
                    return Err(self.cx.err(
                        &x.span(),
                        format!("{what} `{key}` must be in [{lo}, {hi}], got {v}"),
                    ));
                }
                Ok(v)
            };
        out.shininess = range(&md.shininess, "shininess", 0.0, 1e6, out.shininess)?;
        out.mirror = range(&md.mirror, "mirror", 0.0, 1.0, 0.0)?;
        out.transmission = range(&md.transmission, "transmission", 0.0, 1.0, 0.0)?;
        out.ior = range(&md.ior, "ior", 1e-3, 1e3, 1.0)?;
        out.absorption = range(&md.absorption, "absorption", 0.0, f32::MAX, 0.0)?;
        out.gloss = range(&md.gloss, "gloss", 0.0, 1e6, 0.0)?;
        if let Some(t) = &md.texture {
            let Some(&i) = textures.get(t.get_ref()) else {
                let known: Vec<&str> = textures.keys().map(String::as_str).collect();
                return Err(self.cx.err(
                    &t.span(),
                    format!(
                        "{what}: unknown texture `{}` (known: {})",
                        t.get_ref(),
                        if known.is_empty() {
                            "none".to_string()
                        } else {
                            known.join(", ")
                        }
                    ),
                ));
            };
            out.texture = Some(i);
        }
        Ok(out)
    }

    /// The material index a shape names.
    fn material_ref(&self, what: &str, m: &Spanned<String>) -> Result<u32> {
        self.material_index
            .get(m.get_ref())
            .copied()
            .ok_or_else(|| {
                let known: Vec<&str> = self.material_index.keys().map(String::as_str).collect();
                self.cx.err(
                    &m.span(),
                    format!(
                        "{what}: unknown material `{}` (known: {})",
                        m.get_ref(),
                        if known.is_empty() {
                            "none".to_string()
                        } else {
                            known.join(", ")
                        }
                    ),
                )
            })
    }

    fn required_material(&self, what: &str, s: &ShapeDef) -> Result<u32> {
        match &s.material {
            Some(m) => self.material_ref(what, m),
            None => Err(self
                .cx
                .err(&s.kind.span(), format!("{what}: missing key `material`"))),
        }
    }

    fn default_material(&mut self) -> u32 {
        *self.default_material.get_or_insert_with(|| {
            self.scene.materials.push(DEFAULT_MATERIAL);
            self.scene.material_names.push("(default)".into());
            (self.scene.materials.len() - 1) as u32
        })
    }

    fn shape(&mut self, i: usize, s: &Spanned<ShapeDef>) -> Result<()> {
        let sd = s.get_ref();
        let kind = sd.kind.get_ref().as_str();
        let what = format!("shapes[{i}] ({kind})");
        let allowed: &[&str] = match kind {
            "sphere" => &["center", "centers", "radius", "velocity"],
            "plane" => &["normal", "point"],
            "box" => &["min", "max"],
            "mesh" => &["file", "fallback", "smooth", "velocity"],
            other => {
                return Err(self.cx.err(
                    &sd.kind.span(),
                    format!(
                        "shapes[{i}]: unknown shape type \"{other}\" (sphere, plane, box, mesh)"
                    ),
                ));
            }
        };
        let given = [
            ("center", sd.center.is_some()),
            ("centers", sd.centers.is_some()),
            ("radius", sd.radius.is_some()),
            ("normal", sd.normal.is_some()),
            ("point", sd.point.is_some()),
            ("min", sd.min.is_some()),
            ("max", sd.max.is_some()),
            ("file", sd.file.is_some()),
            ("fallback", sd.fallback.is_some()),
            ("smooth", sd.smooth.is_some()),
            ("velocity", sd.velocity.is_some()),
        ];
        for (key, present) in given {
            if present && !allowed.contains(&key) {
                return Err(self.cx.err(
                    &s.span(),
                    format!(
                        "{what}: a {kind} has no key `{key}` (its keys: type, material, {}, \
                         translate, scale, rotate)",
                        allowed.join(", ")
                    ),
                ));
            }
        }
        let transform = Transform::new(
            sd.translate,
            sd.scale.as_ref().map(|x| x.get_ref().0),
            sd.rotate,
        )
        .map_err(|m| self.cx.err(&s.span(), format!("{what}: {m}")))?;
        match kind {
            "sphere" => self.sphere(&what, s, &transform),
            "plane" => self.plane(&what, s, &transform),
            "box" => self.aabox(&what, s, &transform),
            _ => self.mesh(&what, s, &transform),
        }
    }

    /// The shape's velocity if it moves while the shutter is open, and the
    /// displacement to place it at the shutter's opening otherwise.
    fn motion(&self, what: &str, s: &Spanned<ShapeDef>) -> Result<(Option<Vec3>, Vec3)> {
        let Some(v) = s.get_ref().velocity.map(v3) else {
            return Ok((None, Vec3::ZERO));
        };
        if !v.is_finite() {
            return Err(self
                .cx
                .err(&s.span(), format!("{what}: `velocity` must be finite")));
        }
        let [open, close] = self.scene.camera.shutter;
        if v == Vec3::ZERO || open == close {
            // Nothing moves during the exposure: a static shape where it is
            // when the shutter opens.
            return Ok((None, v * open));
        }
        Ok((Some(v), Vec3::ZERO))
    }

    fn sphere(&mut self, what: &str, s: &Spanned<ShapeDef>, t: &Transform) -> Result<()> {
        let sd = s.get_ref();
        let (velocity, shift) = self.motion(what, s)?;
        let mat = self.required_material(what, sd)?;
        let Some(r) = &sd.radius else {
            return Err(self
                .cx
                .err(&s.span(), format!("{what}: missing key `radius`")));
        };
        let radius = *r.get_ref();
        if !(radius.is_finite() && radius > 0.0) {
            return Err(self.cx.err(
                &r.span(),
                format!("{what}: `radius` must be positive, got {radius}"),
            ));
        }
        let centers: Vec<Vec3> = match (&sd.center, &sd.centers) {
            (Some(c), None) => vec![v3(*c)],
            (None, Some(cs)) => cs.iter().map(|&c| v3(c)).collect(),
            (Some(_), Some(_)) => {
                return Err(self.cx.err(
                    &s.span(),
                    format!("{what}: give `center` or `centers`, not both"),
                ));
            }
            (None, None) => {
                return Err(self
                    .cx
                    .err(&s.span(), format!("{what}: missing key `center`")));
            }
        };
        let Some(scale) = t.uniform_scale() else {
            return Err(self.cx.err(
                &s.span(),
                format!("{what}: a sphere takes a uniform `scale` (one number)"),
            ));
        };
        for c in centers {
            let c = t.point(c);
            if !c.is_finite() {
                return Err(self
                    .cx
                    .err(&s.span(), format!("{what}: the centre must be finite")));
            }
            match velocity {
                Some(velocity) => self.scene.moving_spheres.push(MovingSphere {
                    sphere: Sphere::new(c, radius * scale),
                    velocity,
                    material: mat,
                }),
                None => {
                    self.scene
                        .spheres
                        .push(Sphere::new(c + shift, radius * scale));
                    self.scene.sphere_materials.push(mat);
                }
            }
        }
        Ok(())
    }

    fn plane(&mut self, what: &str, s: &Spanned<ShapeDef>, t: &Transform) -> Result<()> {
        let sd = s.get_ref();
        let mat = self.required_material(what, sd)?;
        let Some(n) = &sd.normal else {
            return Err(self
                .cx
                .err(&s.span(), format!("{what}: missing key `normal`")));
        };
        let point = t.point(v3(sd.point.unwrap_or([0.0; 3])));
        let normal = t.normal(v3(*n.get_ref()));
        let Some(plane) = Plane::from_point_normal(point, normal) else {
            return Err(self.cx.err(
                &n.span(),
                format!("{what}: `normal` must be a finite non-zero direction and `point` finite"),
            ));
        };
        self.scene.planes.push(plane);
        self.scene.plane_materials.push(mat);
        Ok(())
    }

    fn aabox(&mut self, what: &str, s: &Spanned<ShapeDef>, t: &Transform) -> Result<()> {
        let sd = s.get_ref();
        let mat = self.required_material(what, sd)?;
        let (Some(lo), Some(hi)) = (&sd.min, &sd.max) else {
            return Err(self
                .cx
                .err(&s.span(), format!("{what}: missing key `min` or `max`")));
        };
        let (lo, hi_v) = (v3(*lo), v3(*hi.get_ref()));
        if !lo.is_finite() || !hi_v.is_finite() || lo.cmpge(hi_v).any() {
            return Err(self.cx.err(
                &hi.span(),
                format!("{what}: `min` must lie below `max` on every axis, got {lo} and {hi_v}"),
            ));
        }
        if t.rotated {
            // A rotated box is not axis-aligned any more: 12 triangles.
            let mut m = crate::geometry::procedural::box_mesh(lo, hi_v, 1);
            mesh::transform_mesh(&mut m, t);
            self.add_mesh(&m, |_| mat, false);
            return Ok(());
        }
        let (a, b) = (t.point(lo), t.point(hi_v));
        self.scene.boxes.push(AaBox::new(a.min(b), a.max(b)));
        self.scene.box_materials.push(mat);
        Ok(())
    }

    fn mesh(&mut self, what: &str, s: &Spanned<ShapeDef>, t: &Transform) -> Result<()> {
        let sd = s.get_ref();
        let Some(file) = &sd.file else {
            return Err(self
                .cx
                .err(&s.span(), format!("{what}: missing key `file`")));
        };
        let given_mat = match &sd.material {
            Some(m) => Some(self.material_ref(what, m)?),
            None => None,
        };
        let with_mtl = given_mat.is_none();
        let loaded = mesh::load_source(file.get_ref(), &self.base, with_mtl);
        let (mut part, place) = match (loaded, &sd.fallback) {
            (Ok(p), _) => (p, Transform::default()),
            (Err(Error::Io { path, .. }), Some(fb)) => {
                let fd = fb.get_ref();
                let place = Transform::new(
                    fd.translate,
                    fd.scale.as_ref().map(|x| x.get_ref().0),
                    fd.rotate,
                )
                .map_err(|m| self.cx.err(&fb.span(), format!("{what} `fallback`: {m}")))?;
                let p = mesh::load_source(&fd.file, &self.base, with_mtl).map_err(|e| {
                    self.cx
                        .err(&fb.span(), format!("{what}: fallback mesh: {e}"))
                })?;
                self.scene.notes.push(format!(
                    "{what}: {} not found, using the fallback {}",
                    path.display(),
                    fd.file
                ));
                (p, place)
            }
            (Err(e @ Error::Io { .. }), None) => {
                return Err(self.cx.err(
                    &file.span(),
                    format!("{what}: cannot read mesh `{}`: {e}", file.get_ref()),
                ));
            }
            (Err(e), _) => {
                return Err(self.cx.err(
                    &file.span(),
                    format!("{what}: mesh `{}`: {e}", file.get_ref()),
                ));
            }
        };
        t.then_after(&place).apply(&mut part.mesh);
        let (velocity, shift) = self.motion(what, s)?;
        if shift != Vec3::ZERO {
            for p in &mut part.mesh.positions {
                *p += shift;
            }
        }
        // Materials: the scene's, else the MTL's, else the default.
        let mut ids = Vec::with_capacity(part.materials.len());
        for (name, m) in &part.materials {
            ids.push(self.scene.materials.len() as u32);
            self.scene.materials.push(*m);
            self.scene
                .material_names
                .push(format!("{}:{name}", file.get_ref()));
        }
        let fallback_mat = match given_mat {
            Some(m) => m,
            None => self.default_material(),
        };
        let face = std::mem::take(&mut part.face_material);
        let smooth = sd.smooth.unwrap_or(false);
        if let Some(velocity) = velocity {
            if smooth {
                return Err(self.cx.err(
                    &s.span(),
                    format!("{what}: a moving mesh is flat shaded (`smooth` is not supported)"),
                ));
            }
            let materials = (0..part.mesh.len())
                .map(|i| match (given_mat, face.get(i)) {
                    (None, Some(&f)) if f != u32::MAX => ids[f as usize],
                    _ => fallback_mat,
                })
                .collect();
            self.scene.moving_meshes.push(MovingMesh {
                mesh: part.mesh,
                velocity,
                materials,
            });
            return Ok(());
        }
        self.add_mesh(
            &part.mesh,
            |i| match (given_mat, face.get(i)) {
                (None, Some(&f)) if f != u32::MAX => ids[f as usize],
                _ => fallback_mat,
            },
            smooth,
        );
        Ok(())
    }

    /// Append a placed mesh with a material per triangle.
    fn add_mesh(&mut self, m: &TriangleMesh, mat: impl Fn(usize) -> u32, smooth: bool) {
        let sc = &mut self.scene;
        let before = sc.mesh.positions.len();
        sc.mesh.append(m);
        sc.triangle_materials.extend((0..m.len()).map(mat));
        sc.vertex_normals.resize(before, Vec3::ZERO);
        if smooth {
            sc.vertex_normals.extend(mesh::vertex_normals(m));
            self.smooth_any = true;
        } else {
            sc.vertex_normals
                .resize(before + m.positions.len(), Vec3::ZERO);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(s: &str) -> Result<Scene> {
        parse(s, Path::new("test.toml"))
    }

    const MINI: &str = r#"
[camera]
eye = [0, 0, 5]
look_at = [0, 0, 0]

[materials.red]
diffuse = [0.8, 0.1, 0.1]

[[shapes]]
type = "sphere"
center = [0, 0, 0]
radius = 1
material = "red"
"#;

    #[test]
    fn minimal_scene_and_features() {
        let s = parse_str(MINI).unwrap();
        assert_eq!(s.spheres.len(), 1);
        assert_eq!(s.materials[0].diffuse, Vec3::new(0.8, 0.1, 0.1));
        assert!(s.features.spheres && !s.features.triangles && !s.features.transparency);
        assert_eq!(s.camera.forward, Vec3::NEG_Z);
    }

    #[test]
    fn errors_name_the_line() {
        let bad = MINI.replace("radius = 1", "radius = -1");
        let e = parse_str(&bad).unwrap_err().to_string();
        assert!(
            e.starts_with("test.toml:12:") && e.contains("radius"),
            "{e}"
        );
        let bad = MINI.replace("material = \"red\"", "material = \"blue\"");
        let e = parse_str(&bad).unwrap_err().to_string();
        assert!(
            e.starts_with("test.toml:13:") && e.contains("unknown material `blue`"),
            "{e}"
        );
        let bad = MINI.replace("radius = 1", "radius = 1\ncolour = 3");
        let e = parse_str(&bad).unwrap_err().to_string();
        assert!(
            e.starts_with("test.toml:13:") && e.contains("colour"),
            "{e}"
        );
        let bad = MINI.replace("radius = 1", "normal = [0, 1, 0]");
        let e = parse_str(&bad).unwrap_err().to_string();
        assert!(e.contains("has no key `normal`"), "{e}");
    }

    #[test]
    fn checker_parity() {
        let t = Texture::Checker {
            size: 5.0,
            colors: [Vec3::ONE, Vec3::ZERO],
            axes: [true, true, false],
            offset: Vec3::ZERO,
        };
        assert_eq!(t.eval(Vec3::new(1.0, 1.0, -1e-7)), Vec3::ONE);
        assert_eq!(t.eval(Vec3::new(6.0, 1.0, 0.0)), Vec3::ZERO);
        assert_eq!(t.eval(Vec3::new(-1.0, 1.0, 0.0)), Vec3::ZERO);
    }
}
