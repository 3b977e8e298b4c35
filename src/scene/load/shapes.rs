//! `[[shapes]]`: spheres, planes, boxes and meshes, placed by their
//! transforms, with their materials and motion.

use super::{Resolver, v3};
use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::geometry::aabox::AaBox;
use crate::geometry::plane::Plane;
use crate::geometry::sphere::Sphere;
use crate::scene::format::ShapeDef;
use crate::scene::mesh::{self, Transform};
use crate::scene::{DEFAULT_MATERIAL, MovingMesh, MovingSphere};
use glam::Vec3;
use toml::Spanned;

impl Resolver<'_> {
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

    /// One `[[shapes]]` entry: its keys checked against its type, then
    /// placed by its transform.
    pub(super) fn shape(&mut self, i: usize, s: &Spanned<ShapeDef>) -> Result<()> {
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
