//! Primitives and their intersection tests.

pub mod aabox;
pub mod leaf;
pub mod mesh;
pub mod plane;
pub mod procedural;
pub mod sphere;
pub mod surface;
pub mod triangle;

pub use leaf::{LeafTest, PacketLeaf, ShapeLeaf};
pub use mesh::TriangleMesh;
pub use triangle::{Fast, TriangleTest, Watertight};
