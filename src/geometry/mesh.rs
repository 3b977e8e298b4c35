//! The triangle mesh: triangle `i` is the protocol's triangle `i`.

use crate::math::Aabb;
use glam::Vec3;

/// An indexed triangle mesh. `indices[i]` are the corners of the protocol's
/// triangle `i`, in file order.
#[derive(Clone, Debug, Default)]
pub struct TriangleMesh {
    /// The vertices, shared between triangles.
    pub positions: Vec<Vec3>,
    /// Per triangle, the indices of its corners `p0, p1, p2` in `positions`.
    pub indices: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// The mesh of `positions` and `indices`, taken as given (indices are not
    /// checked here).
    pub fn new(positions: Vec<Vec3>, indices: Vec<[u32; 3]>) -> Self {
        TriangleMesh { positions, indices }
    }

    /// The number of triangles.
    #[inline]
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// Whether the mesh has no triangles.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// The three corners of triangle `i`.
    #[inline]
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        let [a, b, c] = self.indices[i];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// The bounding box of triangle `i`'s three corners.
    pub fn triangle_bounds(&self, i: usize) -> Aabb {
        let [a, b, c] = self.triangle(i);
        Aabb::new(a.min(b).min(c), a.max(b).max(c))
    }

    /// The bounding box over the vertices that triangles use.
    pub fn bounds(&self) -> Aabb {
        (0..self.len()).fold(Aabb::EMPTY, |b, i| b.union(self.triangle_bounds(i)))
    }

    /// The geometric normal of triangle `i` (not normalised): `(p1-p0) x (p2-p0)`.
    pub fn geometric_normal(&self, i: usize) -> Vec3 {
        let [a, b, c] = self.triangle(i);
        (b - a).cross(c - a)
    }

    /// Bytes of the vertex and index buffers.
    pub fn bytes(&self) -> usize {
        self.positions.len() * 12 + self.indices.len() * 12
    }

    /// Append another mesh (its triangles are numbered after ours).
    pub fn append(&mut self, other: &TriangleMesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.indices.extend(
            other
                .indices
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Apply `p -> p * scale + offset` to every vertex.
    pub fn transform(&mut self, scale: f32, offset: Vec3) {
        for p in &mut self.positions {
            *p = *p * scale + offset;
        }
    }
}
