//! Per-vertex human-parsing labels (DESIGN.md §4.3, paper supplement "Human
//! Parsing Labels").
//!
//! Label images hold LIP class ids (see [`LIP_CLASSES`]). Each vertex votes in
//! every view where it is visible: it projects inside the image, in front of the
//! camera, and the segment from the vertex to the camera centre meets no other
//! triangle of the mesh (a BVH ray cast that ignores the vertex's own
//! triangles; this is the front-surface test, done with rays rather than a
//! z-buffer so it needs no depth tolerance). The vote is the class of the pixel
//! holding the projection. The winner is the most voted class; when that is
//! background, the runner-up. Vertices left without a non-background winner are
//! filled iteratively from the mode of their labelled one-ring neighbours, then
//! one pass of a one-ring mode filter (the vertex's own label counts, and wins
//! ties) smooths the result.
//!
//! Without label images, [`skin_label_image`] makes them from the captured
//! colour images with a skin-colour rule.

use crate::RigError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vinecs_capture::Camera;
use vinecs_capture::image::{LabelImage, Mask, RgbImage};
use vinecs_geometry::topology::{vertex_neighbors, vertex_triangles};
use vinecs_geometry::{Mesh, TriangleBvh};

/// The 20 LIP classes, indexed by class id.
pub const LIP_CLASSES: [&str; 20] = [
    "background",
    "hat",
    "hair",
    "glove",
    "sunglasses",
    "upper-clothes",
    "dress",
    "coat",
    "socks",
    "pants",
    "jumpsuits",
    "scarf",
    "skirt",
    "face",
    "left-arm",
    "right-arm",
    "left-leg",
    "right-leg",
    "left-shoe",
    "right-shoe",
];

/// LIP class id of the background.
pub const BACKGROUND: u8 = 0;
/// LIP class id of the face (what [`skin_label_image`] writes for skin pixels).
pub const FACE: u8 = 13;
/// LIP class id of upper clothes (what [`skin_label_image`] writes for other foreground pixels).
pub const UPPER_CLOTHES: u8 = 5;

/// The two materials the part regularizer distinguishes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Material {
    /// Deforms (almost) rigidly with its bone: the set G.
    Skin,
    /// Loose material with pose-dependent deformation.
    Clothes,
}

/// The material of a LIP class; `None` for background and unknown ids.
///
/// Skin (rigid-ish): hat 1, hair 2, glove 3, sunglasses 4, socks 8, face 13,
/// left/right arm 14/15, left/right leg 16/17, left/right shoe 18/19 (bare limbs
/// are LIP's arm/leg classes; shoes and tight accessories move with their bone,
/// as ddc's segmentation counts shoes with skin). Clothes: upper-clothes 5,
/// dress 6, coat 7, pants 9, jumpsuits 10, scarf 11, skirt 12.
pub fn material(class: u8) -> Option<Material> {
    match class {
        1..=4 | 8 | 13..=19 => Some(Material::Skin),
        5..=7 | 9..=12 => Some(Material::Clothes),
        _ => None,
    }
}

/// Parameters of [`vote_labels`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LabelVoteOptions {
    /// Run the final one-ring mode filter.
    pub smooth: bool,
    /// Rays stop this far (metres) short of the camera centre.
    pub camera_clearance: f32,
}

impl Default for LabelVoteOptions {
    fn default() -> Self {
        LabelVoteOptions {
            smooth: true,
            camera_clearance: 1e-3,
        }
    }
}

/// The most voted class of `counts`, background only when nothing else has a
/// vote; ties go to the lower class id.
fn winner(counts: &[u32; 256]) -> u8 {
    let mut best = (0u32, BACKGROUND);
    for (c, &count) in counts.iter().enumerate().skip(1) {
        if count > best.0 {
            best = (count, c as u8);
        }
    }
    best.1
}

/// Per-vertex LIP labels voted from `views` (camera, label image of that camera
/// at the mesh's frame); see the module docs. Every returned label is
/// non-background unless no vertex of a connected piece got any vote.
pub fn vote_labels(
    mesh: &Mesh,
    views: &[(Camera, LabelImage)],
    options: &LabelVoteOptions,
) -> Result<Vec<u8>, RigError> {
    mesh.validate().map_err(RigError::InvalidMesh)?;
    if let Some((vertex, p)) = mesh
        .positions
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
    {
        return Err(RigError::NonFinitePosition {
            vertex,
            position: *p,
        });
    }
    for (camera, image) in views {
        if image.width != camera.width || image.height != camera.height {
            return Err(RigError::Input(format!(
                "camera {} is {}×{} but its label image is {}×{}",
                camera.name, camera.width, camera.height, image.width, image.height
            )));
        }
        if image.pixels.len() != (image.width as usize) * (image.height as usize) {
            return Err(RigError::Input(format!(
                "the label image of camera {} has {} pixels for {}×{}",
                camera.name,
                image.pixels.len(),
                image.width,
                image.height
            )));
        }
    }
    let n = mesh.vertex_count();
    let bvh = TriangleBvh::new(&mesh.positions, &mesh.triangles);
    let incident = vertex_triangles(n, &mesh.triangles);
    let centres: Vec<glam::DVec3> = views.iter().map(|(c, _)| c.centre()).collect();
    let mut labels: Vec<u8> = (0..n)
        .into_par_iter()
        .map(|v| {
            let p = glam::DVec3::from(mesh.positions[v].map(f64::from));
            let mut counts = [0u32; 256];
            for ((camera, image), centre) in views.iter().zip(&centres) {
                let uvz = camera.project(p);
                if uvz.z.is_nan() || uvz.z <= 0.0 || !camera.contains_pixel(uvz.x, uvz.y) {
                    continue;
                }
                let to_camera = *centre - p;
                let len = to_camera.length();
                let max_t = len as f32 - options.camera_clearance;
                if max_t > 0.0 {
                    let dir = (to_camera / len).as_vec3().to_array();
                    let inc = &incident[v];
                    let origin = p.as_vec3().to_array();
                    if bvh.occluded(origin, dir, max_t, |t| !inc.contains(&t)) {
                        continue;
                    }
                }
                let (x, y) = (uvz.x.floor() as u32, uvz.y.floor() as u32);
                counts[image.get(x, y) as usize] += 1;
            }
            winner(&counts)
        })
        .collect();
    let rings = vertex_neighbors(n, &mesh.triangles);
    // Fill vertices without a label from their labelled neighbours, repeatedly.
    loop {
        let updates: Vec<(usize, u8)> = (0..n)
            .filter(|&v| labels[v] == BACKGROUND)
            .filter_map(|v| {
                let mut counts = [0u32; 256];
                for &w in &rings[v] {
                    counts[labels[w as usize] as usize] += 1;
                }
                let l = winner(&counts);
                (l != BACKGROUND).then_some((v, l))
            })
            .collect();
        if updates.is_empty() {
            break;
        }
        for (v, l) in updates {
            labels[v] = l;
        }
    }
    if options.smooth {
        labels = (0..n)
            .map(|v| {
                let mut counts = [0u32; 256];
                for &w in &rings[v] {
                    counts[labels[w as usize] as usize] += 1;
                }
                let own = labels[v];
                counts[own as usize] += 1;
                let best = winner(&counts);
                if counts[best as usize] > counts[own as usize] {
                    best
                } else {
                    own
                }
            })
            .collect();
    }
    Ok(labels)
}

/// True for a skin-coloured pixel: the colour (sRGB-encoded in [0, 1], as
/// [`vinecs_capture::image::read_rgb`] returns it) converted to 8-bit YCbCr
/// (ITU-R BT.601) falls in Chai & Ngan's (1999) skin box `77 ≤ Cb ≤ 127`,
/// `133 ≤ Cr ≤ 173`, and is not too dark (`Y ≥ 40`).
pub fn is_skin_colour(rgb: [f32; 3]) -> bool {
    let [r, g, b] = rgb.map(|c| c.clamp(0.0, 1.0) * 255.0);
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    let cb = 128.0 - 0.168_736 * r - 0.331_264 * g + 0.5 * b;
    let cr = 128.0 + 0.5 * r - 0.418_688 * g - 0.081_312 * b;
    y >= 40.0 && (77.0..=127.0).contains(&cb) && (133.0..=173.0).contains(&cr)
}

/// A LIP-coded label image from a colour image when no parsing model is at hand:
/// pixels outside `mask` (when given) are background, skin-coloured pixels
/// ([`is_skin_colour`]) are face (13, a skin class), the rest upper-clothes (5,
/// a clothes class). Errors when the mask's size differs from the image's.
pub fn skin_label_image(image: &RgbImage, mask: Option<&Mask>) -> Result<LabelImage, RigError> {
    if let Some(m) = mask
        && (m.width != image.width || m.height != image.height)
    {
        return Err(RigError::Input(format!(
            "the mask is {}×{} but the image {}×{}",
            m.width, m.height, image.width, image.height
        )));
    }
    let pixels = image
        .pixels
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            if mask.is_some_and(|m| !m.pixels[i]) {
                BACKGROUND
            } else if is_skin_colour(c) {
                FACE
            } else {
                UPPER_CLOTHES
            }
        })
        .collect();
    Ok(LabelImage {
        width: image.width,
        height: image.height,
        pixels,
    })
}
