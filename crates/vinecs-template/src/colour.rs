//! Vertex colours from the views that see each vertex, weighted by the cosine between
//! normal and view ray, with outlier rejection (specular highlights, occluders,
//! calibration error), and a texture-free fallback when colours are unreliable.

use crate::View;
use crate::carve::{colour_samples, visibility};
use glam::Vec3;
use rayon::prelude::*;
use vinecs_geometry::Mesh;
use vinecs_geometry::topology::vertex_neighbors;

/// The colour used where no view gives a reliable colour.
pub const FALLBACK_GREY: [f32; 3] = [0.7, 0.7, 0.7];
/// Mean colour spread between views above which colours are not trusted at all.
const UNRELIABLE_SPREAD: f32 = 0.2;

/// How the vertex colours came about.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ColourReport {
    /// Vertices coloured from at least one view.
    pub seen_vertices: usize,
    /// Vertices no view saw, filled from their neighbours.
    pub filled_vertices: usize,
    /// Mean colour spread (std, sRGB units) between the views of vertices seen twice or more.
    pub mean_view_spread: f32,
    /// True when colours were unreliable (or absent) and the mesh was painted grey.
    pub fallback: bool,
}

fn robust_mean(samples: &[([f32; 3], f32)]) -> [f32; 3] {
    let mean_of = |s: &[&([f32; 3], f32)]| {
        let w: f32 = s.iter().map(|x| x.1).sum();
        std::array::from_fn::<f32, 3, _>(|k| s.iter().map(|(c, wi)| c[k] * wi).sum::<f32>() / w)
    };
    let all: Vec<&([f32; 3], f32)> = samples.iter().collect();
    let mean = mean_of(&all);
    let dist = |c: &[f32; 3]| (0..3).map(|k| (c[k] - mean[k]).powi(2)).sum::<f32>().sqrt();
    let spread = (samples
        .iter()
        .map(|(c, w)| w * dist(c).powi(2))
        .sum::<f32>()
        / samples.iter().map(|s| s.1).sum::<f32>())
    .sqrt();
    let kept: Vec<&([f32; 3], f32)> = samples
        .iter()
        .filter(|(c, _)| dist(c) <= (2.0 * spread).max(0.05))
        .collect();
    if kept.is_empty() {
        mean
    } else {
        mean_of(&kept)
    }
}

/// Colours of every vertex of `mesh` (which needs normals) from `views` with images.
pub fn vertex_colours(mesh: &Mesh, views: &[View]) -> (Vec<[f32; 3]>, ColourReport) {
    let n = mesh.vertex_count();
    let mut report = ColourReport::default();
    if views.iter().all(|v| v.image.is_none()) {
        report.fallback = true;
        return (vec![FALLBACK_GREY; n], report);
    }
    let normals = mesh
        .normals
        .clone()
        .unwrap_or_else(|| vinecs_geometry::normals::vertex_normals(mesh));
    let vis = visibility(views, &mesh.positions, &mesh.triangles);
    let (lo, hi) = mesh.bounds().unwrap_or(([0.0; 3], [1.0; 3]));
    let tolerance = 0.01 * (Vec3::from_array(hi) - Vec3::from_array(lo)).max_element();
    let per_vertex: Vec<(Option<[f32; 3]>, Option<f32>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let p = Vec3::from_array(mesh.positions[i]);
            let nrm = Vec3::from_array(normals[i]).normalize_or_zero();
            let samples = colour_samples(views, &vis, p, nrm, tolerance);
            if samples.is_empty() {
                return (None, None);
            }
            (
                Some(robust_mean(&samples)),
                crate::carve::colour_spread(&samples),
            )
        })
        .collect();
    let spreads: Vec<f32> = per_vertex.iter().filter_map(|p| p.1).collect();
    report.mean_view_spread = if spreads.is_empty() {
        0.0
    } else {
        spreads.iter().sum::<f32>() / spreads.len() as f32
    };
    report.seen_vertices = per_vertex.iter().filter(|p| p.0.is_some()).count();
    if report.seen_vertices == 0 || report.mean_view_spread > UNRELIABLE_SPREAD {
        report.fallback = true;
        return (vec![FALLBACK_GREY; n], report);
    }
    let mut colours: Vec<Option<[f32; 3]>> = per_vertex.iter().map(|p| p.0).collect();
    let neighbours = vertex_neighbors(n, &mesh.triangles);
    report.filled_vertices = n - report.seen_vertices;
    for _ in 0..n {
        let missing: Vec<usize> = (0..n).filter(|&i| colours[i].is_none()).collect();
        if missing.is_empty() {
            break;
        }
        let updates: Vec<(usize, [f32; 3])> = missing
            .iter()
            .filter_map(|&i| {
                let known: Vec<[f32; 3]> = neighbours[i]
                    .iter()
                    .filter_map(|&j| colours[j as usize])
                    .collect();
                (!known.is_empty()).then(|| {
                    (
                        i,
                        std::array::from_fn(|k| {
                            known.iter().map(|c| c[k]).sum::<f32>() / known.len() as f32
                        }),
                    )
                })
            })
            .collect();
        if updates.is_empty() {
            break;
        }
        for (i, c) in updates {
            colours[i] = Some(c);
        }
    }
    (
        colours
            .into_iter()
            .map(|c| c.unwrap_or(FALLBACK_GREY))
            .collect(),
        report,
    )
}
