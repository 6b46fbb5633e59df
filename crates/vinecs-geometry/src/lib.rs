//! Triangle meshes for vinecs: the indexed mesh type, OBJ/PLY files, topology,
//! normals, Laplacians, BVH queries, surface sampling and decimation.
//!
//! Positions are metres, `f32`; sparse operators are `f64` (DESIGN.md §3).

pub mod error;
pub mod io;
mod mesh;

pub use error::FileError;
pub use glam;
pub use mesh::{Mesh, TexCoords};
