//! Loading a scene: the TOML text ([`super::format`]) checked and resolved
//! into a [`Scene`] (materials by index, shapes in one array per kind,
//! meshes concatenated into one [`crate::geometry::TriangleMesh`]).
//!
//! Errors name the scene file and the line: syntax errors, unknown keys
//! and wrong types through the spans of `toml`'s errors; missing keys,
//! unknown material and texture names, out-of-range values and unreadable
//! meshes through the spans kept with the values ([`toml::Spanned`]).
//!
//! One file per part of the scene file: `render` (`[render]`, `[film]`),
//! `camera` (`[camera]`), `lights` (`[[lights]]`, `[background]`),
//! `materials` (`[textures]`, `[materials]`), `shapes` (`[[shapes]]`).

mod camera;
mod lights;
mod materials;
mod render;
mod shapes;

use super::format::{SceneFile, Triple};
use super::settings::{AdaptiveOptions, Encoding, FilmSettings, Filter, SamplerKind, Settings};
use super::{Background, CameraDesc, LensShape, Scene, SceneFeatures};
use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::io::part::fnv1a64;
use glam::Vec3;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The scenes compiled into the binary, loaded as `builtin:NAME`.
pub const BUILTIN: &[(&str, &str)] = &[
    ("card", include_str!("../../../scenes/card.toml")),
    ("whitted", include_str!("../../../scenes/whitted.toml")),
];

/// Load and check a scene file, or a built-in scene (`builtin:NAME`, one of
/// [`BUILTIN`]).
pub fn load(path: &Path) -> Result<Scene> {
    load_hashed(path).map(|s| s.0)
}

/// [`load`], and the FNV-1a 64 hash of the scene file's bytes (of the
/// built-in scene's text), which names the scene in the part files of a
/// sharded render.
pub fn load_hashed(path: &Path) -> Result<(Scene, u64)> {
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
        let scene = parse(
            text,
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("scenes")
                .join(format!("{name}.toml")),
        )?;
        return Ok((scene, fnv1a64(text.as_bytes())));
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Ok((parse(&text, path)?, fnv1a64(text.as_bytes())))
}

/// Parse and check the text of a scene file; `path` names it in errors, and
/// mesh files are found relative to its directory.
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
                spatial_splits: 0.0,
                allocation: crate::scene::settings::Allocation::Uniform,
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
}
