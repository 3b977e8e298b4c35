//! Input and output: OBJ meshes, the protocol's ray files, images, the
//! part files of sharded renders.

pub mod atomic;
pub mod compare;
pub mod image;
pub mod obj;
pub mod part;
pub mod rays;
pub mod raysets;
