//! The indexed triangle mesh every vinecs stage shares.

use std::path::PathBuf;

/// Texture coordinates with their own corner indexing, so UV seams do not split
/// vertices: triangle `t` uses `coords[triangles[t][k]]` at corner `k`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TexCoords {
    pub coords: Vec<[f32; 2]>,
    pub triangles: Vec<[u32; 3]>,
}

/// An indexed triangle mesh with optional per-vertex colours and normals, and
/// optional per-corner texture coordinates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions in metres.
    pub positions: Vec<[f32; 3]>,
    /// Counter-clockwise (outward-facing) vertex index triples.
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex colours, sRGB-encoded in [0, 1] like the images they come from.
    pub colors: Option<Vec<[f32; 3]>>,
    /// Per-vertex unit normals.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Texture coordinates, one triangle of UV indices per mesh triangle.
    pub uvs: Option<TexCoords>,
    /// The texture image the UVs refer to, when a material names one.
    pub texture: Option<PathBuf>,
}

impl Mesh {
    /// A mesh of bare positions and triangles.
    pub fn new(positions: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        Mesh {
            positions,
            triangles,
            ..Default::default()
        }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Axis-aligned bounds `(min, max)`; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.positions.first()?;
        let mut lo = first;
        let mut hi = first;
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Checks that every index is in range and every attribute has the right length.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.positions.len();
        if let Some((t, _)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
        {
            return Err(format!(
                "triangle {t} refers to a vertex beyond the {n} vertices"
            ));
        }
        if let Some(i) = self
            .positions
            .iter()
            .position(|p| p.iter().any(|c| !c.is_finite()))
        {
            return Err(format!("vertex {i} has a non-finite coordinate"));
        }
        for (name, len) in [
            ("colours", self.colors.as_ref().map(Vec::len)),
            ("normals", self.normals.as_ref().map(Vec::len)),
        ] {
            if let Some(len) = len.filter(|&len| len != n) {
                return Err(format!("{len} vertex {name} for {n} vertices"));
            }
        }
        if let Some(uv) = &self.uvs {
            if uv.triangles.len() != self.triangles.len() {
                return Err(format!(
                    "{} UV triangles for {} triangles",
                    uv.triangles.len(),
                    self.triangles.len()
                ));
            }
            let m = uv.coords.len();
            if uv
                .triangles
                .iter()
                .any(|t| t.iter().any(|&i| i as usize >= m))
            {
                return Err(format!(
                    "a UV triangle refers beyond the {m} texture coordinates"
                ));
            }
        }
        Ok(())
    }
}
