//! Triangle meshes for vinecs: the indexed mesh type, OBJ/PLY files, topology,
//! normals, Laplacians, BVH queries, surface sampling and decimation.
//!
//! Positions are metres, `f32`; sparse operators are `f64` (DESIGN.md §3).

pub mod bvh;
pub mod decimate;
pub mod error;
pub mod geodesic;
pub mod io;
pub mod isosurface;
pub mod laplacian;
mod mesh;
pub mod normals;
pub mod obj;
pub mod ply;
pub mod sampling;
pub mod shapes;
mod subdivide;
pub mod topology;

pub use bvh::{ClosestPoint, RayHit, TriangleBvh};
pub use decimate::{DecimateError, decimate};
pub use error::FileError;
pub use glam;
pub use mesh::{Mesh, TexCoords};
pub use obj::{parse_obj, read_obj, write_obj};
pub use ply::{PlyFormat, parse_ply, read_ply, write_ply};
pub use sampling::{SurfaceSample, sample_surface};
pub use subdivide::subdivide_midpoint;
pub use topology::MeshTopology;

/// The extension of `path` in lower case (`""` when it has none or it is not UTF-8).
pub fn lowercase_extension(path: &std::path::Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Reads a `.ply` or `.obj` mesh by extension (case-insensitive); any other extension is
/// an error naming the file.
pub fn read_mesh(path: &std::path::Path) -> Result<Mesh, FileError> {
    let ext = lowercase_extension(path);
    match ext.as_str() {
        "ply" => read_ply(path),
        "obj" => read_obj(path),
        other => Err(FileError::invalid(
            path,
            format!("unknown mesh type `.{other}` (expected .ply or .obj)"),
        )),
    }
}
