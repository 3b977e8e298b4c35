//! Scenes: the data model of a loaded, checked scene ([`Scene`]: materials
//! by index, shapes in one array per kind, meshes concatenated into one
//! [`TriangleMesh`]), and around it:
//!
//! - [`format`](mod@format): the TOML scene file as written;
//! - [`load`](mod@load): the file checked and resolved into a [`Scene`] ([`load()`],
//!   [`parse`]), errors naming the file and the line;
//! - [`settings`]: the `[render]` and `[film]` settings (sampler, filter,
//!   adaptive sampling, encoding), which the renderer reads;
//! - [`features`]: [`SceneFeatures`], what the scene uses, derived on load
//!   so that the renderer builds only the structures and runs only the
//!   code paths that the scene needs;
//! - [`limits`]: the largest image, sample count and depth;
//! - [`mesh`]: mesh sources, transforms and vertex normals.
//!
//! The shading parameters are the lecture's (Gumhold, "Raytracing"):
//! ambient `r_a`, diffuse `r_d`, specular `r_s` with shininess `s` (Phong),
//! the mirror share `r_r`, the transmission share `r_t`, the refractive
//! index `n` and the absorption `sigma` of transparent shadows.
//!
//! `scene` depends on nothing above it: not on the renderer.

pub mod features;
pub mod format;
pub mod limits;
pub mod load;
pub mod mesh;
pub mod settings;

use crate::geometry::TriangleMesh;
use crate::geometry::aabox::AaBox;
use crate::geometry::plane::Plane;
use crate::geometry::sphere::Sphere;
use glam::Vec3;
use std::path::PathBuf;

pub use features::SceneFeatures;
pub use limits::{MAX_DEPTH, MAX_PIXELS, MAX_SIDE, MAX_SPP, check_limits};
pub use load::{BUILTIN, load, load_hashed, parse};
pub use settings::{Encoding, FilmSettings, Settings};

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
    /// The eye point.
    pub eye: Vec3,
    /// The unit view direction.
    pub forward: Vec3,
    /// The unit up direction, orthogonal to `forward`.
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov: f32,
    /// The thin lens: the aperture's radius (0: a pinhole) and shape.
    pub aperture: f32,
    /// The aperture's shape.
    pub lens: LensShape,
    /// The distance of the plane in focus, along `forward`.
    pub focus_distance: f32,
    /// The exposure interval `[open, close]`; each ray takes a time in it.
    pub shutter: [f32; 2],
}

/// What a ray that leaves the scene sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Background {
    /// One colour in every direction.
    Color(Vec3),
    /// `zenith + (horizon - zenith) * (1 - d·up)^exponent`.
    Sky {
        /// The colour straight up.
        zenith: Vec3,
        /// The colour at the horizon (and below).
        horizon: Vec3,
        /// The unit up direction.
        up: Vec3,
        /// The exponent of the blend.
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
    /// A point: light from `position`, falling off as `falloff` says.
    Point {
        /// Where the light is.
        position: Vec3,
        /// The radiance it sends (colour times intensity).
        color: Vec3,
        /// How it falls off with distance.
        falloff: Falloff,
    },
    /// Light from infinitely far away, travelling along the unit `direction`.
    Directional {
        /// The unit direction the light travels along.
        direction: Vec3,
        /// The radiance it sends (colour times intensity).
        color: Vec3,
    },
    /// A parallelogram: `corner + a u + b v` for `a, b` in `[0, 1]`.
    Rect {
        /// One corner.
        corner: Vec3,
        /// The first edge from `corner`.
        u: Vec3,
        /// The second edge from `corner`.
        v: Vec3,
        /// The radiance each sample sends (colour times intensity).
        color: Vec3,
        /// How a sample's light falls off with distance.
        falloff: Falloff,
    },
    /// A disk of `radius` about `center` with the unit `normal`.
    Disk {
        /// The centre.
        center: Vec3,
        /// The unit normal of its plane.
        normal: Vec3,
        /// The radius.
        radius: f32,
        /// The radiance each sample sends (colour times intensity).
        color: Vec3,
        /// How a sample's light falls off with distance.
        falloff: Falloff,
    },
    /// A sphere of `radius` about `center` (sampled on the half facing the
    /// shading point).
    Sphere {
        /// The centre.
        center: Vec3,
        /// The radius.
        radius: f32,
        /// The radiance each sample sends (colour times intensity).
        color: Vec3,
        /// How a sample's light falls off with distance.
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
    /// The texture (an index into [`Scene::textures`]) multiplying `r_a` and `r_d`.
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
        /// The cells' edge.
        size: f32,
        /// The colours of even and odd cells.
        colors: [Vec3; 2],
        /// The axes (x, y, z) the cells are cut along.
        axes: [bool; 3],
        /// The origin of the cells.
        offset: Vec3,
    },
}

impl Texture {
    /// The texture's colour at `p`.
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

/// A sphere in linear motion: at time `t` its centre is
/// `sphere.center + velocity * t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingSphere {
    /// The sphere at time 0.
    pub sphere: Sphere,
    /// Its velocity.
    pub velocity: Vec3,
    /// Its material (an index into [`Scene::materials`]).
    pub material: u32,
}

/// A mesh instance in linear motion: at time `t` its vertices are
/// `mesh + velocity * t` (flat shaded).
#[derive(Clone, Debug)]
pub struct MovingMesh {
    /// The mesh at time 0.
    pub mesh: TriangleMesh,
    /// Its velocity.
    pub velocity: Vec3,
    /// The material of each triangle.
    pub materials: Vec<u32>,
}

/// A loaded, checked scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file (names it in messages).
    pub path: PathBuf,
    /// `[render]`.
    pub settings: Settings,
    /// `[film]`.
    pub film: FilmSettings,
    /// `[camera]`.
    pub camera: CameraDesc,
    /// `[background]`.
    pub background: Background,
    /// `[[lights]]`.
    pub lights: Vec<Light>,
    /// The materials, by index (the file's, each mesh's MTL materials, the default).
    pub materials: Vec<Material>,
    /// The name of each material.
    pub material_names: Vec<String>,
    /// The textures, by index.
    pub textures: Vec<Texture>,
    /// The static spheres.
    pub spheres: Vec<Sphere>,
    /// The material of each sphere.
    pub sphere_materials: Vec<u32>,
    /// The axis-aligned boxes.
    pub boxes: Vec<AaBox>,
    /// The material of each box.
    pub box_materials: Vec<u32>,
    /// The planes.
    pub planes: Vec<Plane>,
    /// The material of each plane.
    pub plane_materials: Vec<u32>,
    /// Every mesh of the scene, concatenated.
    pub mesh: TriangleMesh,
    /// The material of each triangle of `mesh`.
    pub triangle_materials: Vec<u32>,
    /// Per vertex of `mesh`: the smooth shading normal, or zero where the
    /// mesh is flat-shaded. Empty when no mesh is smooth.
    pub vertex_normals: Vec<Vec3>,
    /// Shapes that move while the shutter is open (empty when it is not).
    pub moving_spheres: Vec<MovingSphere>,
    /// Meshes that move while the shutter is open.
    pub moving_meshes: Vec<MovingMesh>,
    /// What the scene uses, derived on load.
    pub features: SceneFeatures,
    /// What the loader chose that the user should know (a fallback mesh).
    pub notes: Vec<String>,
}

impl Scene {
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

#[cfg(test)]
mod tests {
    use super::*;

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
