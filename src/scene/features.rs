//! What a scene uses ([`SceneFeatures`]), derived on load so that the
//! renderer builds only the structures and runs only the code paths that
//! the scene needs.

use super::{Light, Material, Scene};
use glam::Vec3;
use std::fmt;

/// What a scene uses, derived on load. The renderer picks a monomorphised
/// path from it; a feature that is absent costs nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SceneFeatures {
    /// Some mesh triangles (static).
    pub triangles: bool,
    /// Some static spheres.
    pub spheres: bool,
    /// Some axis-aligned boxes.
    pub boxes: bool,
    /// Some planes.
    pub planes: bool,
    /// Some shape's material transmits (`r_t > 0`): refraction rays and
    /// transparent shadows.
    pub transparency: bool,
    /// Some shape's material reflects (`r_r > 0`).
    pub mirrors: bool,
    /// Some used material has a texture.
    pub textures: bool,
    /// Some mesh is smooth shaded (vertex normals).
    pub smooth_normals: bool,
    /// Some light is a point light.
    pub point_lights: bool,
    /// Some light is directional.
    pub directional_lights: bool,
    /// More than one sample per pixel.
    pub supersampling: bool,
    /// The distribution effects: some light has an extent,
    pub area_lights: bool,
    /// the camera a lens,
    pub depth_of_field: bool,
    /// something moves while the shutter is open,
    pub motion: bool,
    /// some mirror is glossy.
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
}
