//! Meshes of a scene: loading (our OBJ parser, or `tobj` where the MTL
//! materials are wanted, or a built-in procedural mesh), placement
//! ([`Transform`]) and smooth vertex normals.

use super::Material;
use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use glam::{Mat3, Vec3};
use std::path::Path;

/// `p -> translate + R (scale * p)`: scale per axis, then the rotations
/// about x, y and z (in that order, about the world axes, in degrees), then
/// the translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// The scale per axis.
    pub scale: Vec3,
    /// The rotation.
    pub rotation: Mat3,
    /// The translation.
    pub translate: Vec3,
    /// Whether any rotation angle is non-zero.
    pub rotated: bool,
}

impl Default for Transform {
    fn default() -> Self {
        Transform {
            scale: Vec3::ONE,
            rotation: Mat3::IDENTITY,
            translate: Vec3::ZERO,
            rotated: false,
        }
    }
}

impl Transform {
    /// From the scene keys; `Err` names what is wrong (a zero or non-finite
    /// scale, a non-finite angle or offset).
    pub fn new(
        translate: Option<[f32; 3]>,
        scale: Option<[f32; 3]>,
        rotate: Option<[f32; 3]>,
    ) -> std::result::Result<Self, String> {
        let translate = Vec3::from(translate.unwrap_or([0.0; 3]));
        let scale = Vec3::from(scale.unwrap_or([1.0; 3]));
        let rot = Vec3::from(rotate.unwrap_or([0.0; 3]));
        if !translate.is_finite() {
            return Err(format!("`translate` must be finite, got {translate}"));
        }
        if !scale.is_finite() || scale.cmpeq(Vec3::ZERO).any() {
            return Err(format!("`scale` must be finite and non-zero, got {scale}"));
        }
        if !rot.is_finite() {
            return Err(format!("`rotate` must be finite, got {rot}"));
        }
        let r = rot * (std::f32::consts::PI / 180.0);
        let rotation =
            Mat3::from_rotation_z(r.z) * Mat3::from_rotation_y(r.y) * Mat3::from_rotation_x(r.x);
        Ok(Transform {
            scale,
            rotation,
            translate,
            rotated: rot != Vec3::ZERO,
        })
    }

    /// The transform `self` applied after `first`.
    pub fn then_after(&self, first: &Transform) -> ComposedTransform {
        ComposedTransform {
            first: *first,
            second: *self,
        }
    }

    /// The image of the point `p`.
    #[inline]
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.rotation * (self.scale * p) + self.translate
    }

    /// A normal direction (the inverse transpose of `R S` is `R S^-1`), unit length.
    #[inline]
    pub fn normal(&self, n: Vec3) -> Vec3 {
        (self.rotation * (n / self.scale)).normalize_or_zero()
    }

    /// Whether the transform mirrors (an odd number of negative scales), so
    /// that triangle windings must be reversed to keep their orientation.
    pub fn mirrors(&self) -> bool {
        self.scale.x * self.scale.y * self.scale.z < 0.0
    }

    /// Whether the scale is the same on every axis (up to sign and 1e-6).
    pub fn uniform_scale(&self) -> Option<f32> {
        let a = self.scale.abs();
        let m = a.max_element();
        ((m - a.min_element()) <= 1e-6 * m).then_some(m)
    }
}

/// Two transforms, one after the other (a fallback mesh's own placement,
/// then the shape's).
#[derive(Clone, Copy, Debug)]
pub struct ComposedTransform {
    first: Transform,
    second: Transform,
}

impl ComposedTransform {
    /// Move `mesh` by the first transform, then by the second.
    pub fn apply(&self, mesh: &mut TriangleMesh) {
        transform_mesh(mesh, &self.first);
        transform_mesh(mesh, &self.second);
    }
}

/// Move every vertex; reverse the windings of a mirroring transform.
pub fn transform_mesh(mesh: &mut TriangleMesh, t: &Transform) {
    if *t == Transform::default() {
        return;
    }
    for p in &mut mesh.positions {
        *p = t.point(*p);
    }
    if t.mirrors() {
        for tri in &mut mesh.indices {
            tri.swap(1, 2);
        }
    }
}

/// A loaded mesh and, where it came with an MTL file, its materials and the
/// material of each triangle (an index into `materials`, `u32::MAX` for
/// triangles without one).
#[derive(Debug, Default)]
pub struct MeshPart {
    /// The mesh.
    pub mesh: TriangleMesh,
    /// The MTL file's materials, by name.
    pub materials: Vec<(String, Material)>,
    /// The material of each triangle: an index into `materials`, `u32::MAX` for none.
    pub face_material: Vec<u32>,
}

/// Load a mesh source: `builtin:NAME` ([`crate::geometry::procedural::by_name`])
/// or an OBJ path relative to `base`. With `with_mtl`, the OBJ is read by
/// `tobj` so that its `usemtl` statements and MTL file are kept; otherwise
/// (and for gzip-compressed `.obj.gz` files, which `tobj` cannot read) by our
/// own parser (faster, and its errors name the line).
pub fn load_source(source: &str, base: &Path, with_mtl: bool) -> Result<MeshPart> {
    if let Some(name) = source.strip_prefix("builtin:") {
        let mesh = crate::geometry::procedural::by_name(name).ok_or_else(|| {
            Error::invalid(format!(
                "unknown built-in mesh `{name}` (known: {})",
                crate::geometry::procedural::NAMES.join(", ")
            ))
        })?;
        return Ok(MeshPart {
            mesh,
            ..Default::default()
        });
    }
    let path = base.join(source);
    if !path.is_file() {
        return Err(Error::io(
            &path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such mesh file"),
        ));
    }
    let gz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    if !with_mtl || gz {
        return Ok(MeshPart {
            mesh: crate::io::obj::load_obj(&path)?,
            ..Default::default()
        });
    }
    load_with_mtl(&path)
}

/// An OBJ with its MTL materials, through `tobj`.
fn load_with_mtl(path: &Path) -> Result<MeshPart> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    let (models, mats) = match tobj::load_obj(path, &opts) {
        Ok(r) => r,
        Err(e) => {
            // Our parser names the line of a syntax error; tobj does not.
            crate::io::obj::load_obj(path)?;
            return Err(Error::format(path, format!("cannot read the OBJ: {e}")));
        }
    };
    let mats =
        mats.map_err(|e| Error::format(path, format!("cannot read its MTL material file: {e}")))?;
    let mut part = MeshPart {
        materials: mats.iter().map(|m| (m.name.clone(), from_mtl(m))).collect(),
        ..Default::default()
    };
    for model in &models {
        let m = &model.mesh;
        let base = part.mesh.positions.len() as u32;
        part.mesh.positions.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        let mat = m
            .material_id
            .filter(|&i| i < part.materials.len())
            .map_or(u32::MAX, |i| i as u32);
        for t in m.indices.chunks_exact(3) {
            part.mesh
                .indices
                .push([t[0] + base, t[1] + base, t[2] + base]);
            part.face_material.push(mat);
        }
    }
    if part.mesh.is_empty() {
        return Err(Error::format(path, "the mesh has no triangles"));
    }
    let nv = part.mesh.positions.len() as u32;
    if part.mesh.indices.iter().flatten().any(|&i| i >= nv) {
        return Err(Error::format(
            path,
            "a face refers to a vertex that does not exist",
        ));
    }
    if part.mesh.positions.iter().any(|p| !p.is_finite()) {
        return Err(Error::format(path, "a vertex is not finite"));
    }
    Ok(part)
}

/// The lecture's parameters from an MTL material: `Ka` → r_a, `Kd` → r_d,
/// `Ks` → r_s, `Ns` → s, `Ni` → n; the illumination models with ray-traced
/// reflection (`illum` 3 to 7) reflect the mean of `Ks` as the mirror share
/// r_r, and a dissolve `d` below 1 (or `Tr` above 0) is the transmission
/// share r_t (the models with refraction, 4, 6, 7, or any `d < 1`).
pub fn from_mtl(m: &tobj::Material) -> Material {
    let c = |v: Option<[f32; 3]>| v.map_or(Vec3::ZERO, |a| Vec3::from(a).max(Vec3::ZERO));
    let specular = c(m.specular);
    let illum = m.illumination_model.unwrap_or(2);
    let mirror = if (3..=7).contains(&illum) {
        (specular.x + specular.y + specular.z) / 3.0
    } else {
        0.0
    };
    let tr = m
        .unknown_param
        .get("Tr")
        .and_then(|s| s.trim().parse::<f32>().ok());
    let transmission = match (m.dissolve, tr) {
        (Some(d), _) if d < 1.0 => 1.0 - d,
        (_, Some(t)) if t > 0.0 => t,
        _ => 0.0,
    };
    Material {
        ambient: c(m.ambient),
        diffuse: c(m.diffuse),
        specular,
        shininess: m.shininess.unwrap_or(10.0).max(0.0),
        mirror: mirror.clamp(0.0, 1.0),
        transmission: transmission.clamp(0.0, 1.0),
        ior: m.optical_density.filter(|&n| n > 0.0).unwrap_or(1.0),
        absorption: 0.0,
        texture: None,
        gloss: 0.0,
    }
}

/// Area-weighted vertex normals of `mesh` (the sum of the unnormalised face
/// normals at each vertex), unit length; zero for vertices of degenerate
/// triangles only.
pub fn vertex_normals(mesh: &TriangleMesh) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; mesh.positions.len()];
    for (i, t) in mesh.indices.iter().enumerate() {
        let g = mesh.geometric_normal(i);
        for &v in t {
            n[v as usize] += g;
        }
    }
    for v in &mut n {
        *v = v.normalize_or_zero();
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transform_order_scale_rotate_translate() {
        let t = Transform::new(
            Some([1.0, 2.0, 3.0]),
            Some([2.0; 3]),
            Some([0.0, 0.0, 90.0]),
        )
        .unwrap();
        let p = t.point(Vec3::X);
        assert!((p - Vec3::new(1.0, 4.0, 3.0)).length() < 1e-5, "{p}");
        assert!((t.normal(Vec3::X) - Vec3::Y).length() < 1e-6);
        assert!(Transform::new(None, Some([1.0, 0.0, 1.0]), None).is_err());
        assert_eq!(
            Transform::new(None, Some([-2.0, 2.0, 2.0]), None)
                .unwrap()
                .uniform_scale(),
            Some(2.0)
        );
        assert!(
            !Transform::new(None, Some([1.0, 2.0, 1.0]), None)
                .unwrap()
                .mirrors()
        );
        assert!(
            Transform::new(None, Some([-1.0, 2.0, 1.0]), None)
                .unwrap()
                .mirrors()
        );
    }

    #[test]
    fn mtl_materials_are_mapped() {
        let dir = std::env::temp_dir().join(format!("strahl-mtl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("two.mtl"),
            "newmtl red\nKa 0.1 0 0\nKd 0.8 0.1 0.1\nKs 0.5 0.5 0.5\nNs 50\nillum 3\n\
             newmtl glass\nKd 0 0 0\nNi 1.5\nd 0.1\nillum 7\n",
        )
        .unwrap();
        std::fs::write(
            dir.join("two.obj"),
            "mtllib two.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n\
             usemtl red\nf 1 2 3\nusemtl glass\nf 2 4 3\n",
        )
        .unwrap();
        let part = load_source("two.obj", &dir, true).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(part.mesh.len(), 2);
        assert_eq!(part.materials.len(), 2);
        let red = &part.materials[part.face_material[0] as usize];
        assert_eq!(red.0, "red");
        assert_eq!(red.1.diffuse, Vec3::new(0.8, 0.1, 0.1));
        assert_eq!(red.1.shininess, 50.0);
        assert!((red.1.mirror - 0.5).abs() < 1e-6);
        assert_eq!(red.1.transmission, 0.0);
        let glass = &part.materials[part.face_material[1] as usize];
        assert_eq!(glass.0, "glass");
        assert!((glass.1.transmission - 0.9).abs() < 1e-6);
        assert_eq!(glass.1.ior, 1.5);
    }

    #[test]
    fn vertex_normals_of_a_closed_sphere_point_outwards() {
        let m = crate::geometry::procedural::icosphere(2, 1.0);
        let n = vertex_normals(&m);
        for (p, n) in m.positions.iter().zip(&n) {
            assert!(p.normalize().dot(*n) > 0.99);
        }
    }
}
