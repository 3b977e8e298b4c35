//! Input and output: OBJ meshes, the protocol's ray files, images.

pub mod atomic;
pub mod compare;
pub mod image;
pub mod obj;
pub mod rays;
pub mod raysets;
