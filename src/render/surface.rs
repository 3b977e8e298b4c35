//! The surface record at a ray's closest hit, shared by the scene tracer
//! ([`super::tracer`]) and the motion layer ([`super::motion`]).

use glam::Vec3;

/// The surface at a ray's closest hit: what shading needs, built once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surf {
    /// `+inf` on a miss.
    pub t: f32,
    /// Global primitive id; `u32::MAX` on a miss.
    pub prim: u32,
    /// Index into the scene's materials (0 on a miss).
    pub material: u32,
    /// Unit geometric normal: outward for closed primitives, the winding's
    /// for triangles, the stored one for planes.
    pub ng: Vec3,
    /// Unit shading normal, on the same side as `ng`.
    pub ns: Vec3,
    /// Whether the primitive bounds a volume (spheres, boxes, triangles;
    /// not planes), so that crossing it enters or leaves a medium.
    pub closed: bool,
}

impl Surf {
    /// No hit: `t = +inf`, `prim = u32::MAX`, material 0, normals `+z`, not
    /// closed.
    pub const MISS: Surf = Surf {
        t: f32::INFINITY,
        prim: u32::MAX,
        material: 0,
        ng: Vec3::Z,
        ns: Vec3::Z,
        closed: false,
    };
    /// Whether this records a hit (`prim != u32::MAX`).
    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != u32::MAX
    }
}
