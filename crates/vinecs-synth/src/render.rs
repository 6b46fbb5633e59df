//! Shaded rendering of the posed ground-truth mesh for synthesis: per-pixel albedo from
//! vertex colours or a texture, Lambert shading under an ambient term and directional
//! lights with shadow maps, a plain or textured background, and the per-pixel label
//! image, all from one visibility pass of `vinecs_raster::rasterize`.

use crate::noise::Rng;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use vinecs_capture::Camera;
use vinecs_capture::image::{
    Image, LabelImage, RgbImage, linear_to_srgb, sample_bilinear, srgb_to_linear,
};
use vinecs_geometry::TexCoords;
use vinecs_raster::{Rasterization, rasterize};

/// A directional light: `direction` is where the light travels (from the light to the scene).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DirectionalLight {
    pub direction: [f64; 3],
    /// Linear RGB intensity.
    pub color: [f32; 3],
}

/// The light rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lighting {
    /// Linear RGB ambient intensity.
    pub ambient: [f32; 3],
    pub lights: Vec<DirectionalLight>,
    /// Cast shadows (one shadow map per light and frame).
    pub shadows: bool,
    pub shadow_map_size: u32,
}

impl Default for Lighting {
    /// A studio rig: warm key light from the front right above, cool fill from the
    /// left, a rim light from behind above.
    fn default() -> Self {
        Lighting {
            ambient: [0.28, 0.28, 0.3],
            lights: vec![
                DirectionalLight {
                    direction: [-0.45, -0.7, -0.55],
                    color: [0.85, 0.8, 0.72],
                },
                DirectionalLight {
                    direction: [0.7, -0.25, -0.35],
                    color: [0.25, 0.28, 0.34],
                },
                DirectionalLight {
                    direction: [0.1, -0.5, 0.85],
                    color: [0.3, 0.3, 0.3],
                },
            ],
            shadows: true,
            shadow_map_size: 512,
        }
    }
}

/// What is behind the subject.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackgroundKind {
    /// A plain sRGB colour.
    Color([f32; 3]),
    /// A smooth random pattern, different per camera (for mask-extraction tests).
    Textured,
}

/// The per-vertex or texture albedo of the mesh (sRGB in [0,1]).
#[derive(Clone, Copy)]
pub enum Albedo<'a> {
    Vertex(&'a [[f32; 3]]),
    Texture {
        image: &'a RgbImage,
        uvs: &'a TexCoords,
    },
    Constant([f32; 3]),
}

/// A procedural background image for one camera: low-frequency colour blobs over a
/// faint checkerboard, deterministic in `seed`.
pub fn textured_background(width: u32, height: u32, seed: u64) -> RgbImage {
    let mut rng = Rng::new(seed);
    let waves: Vec<(f32, f32, f32, [f32; 3])> = (0..6)
        .map(|_| {
            (
                rng.range(1.0, 6.0) as f32,
                rng.range(1.0, 6.0) as f32,
                rng.range(0.0, 6.3) as f32,
                [
                    rng.range(-0.2, 0.2) as f32,
                    rng.range(-0.2, 0.2) as f32,
                    rng.range(-0.2, 0.2) as f32,
                ],
            )
        })
        .collect();
    let base = [
        rng.range(0.3, 0.6) as f32,
        rng.range(0.3, 0.6) as f32,
        rng.range(0.3, 0.6) as f32,
    ];
    let cell = (width.max(height) / 12).max(4);
    Image::from_fn(width, height, |x, y| {
        let (u, v) = (x as f32 / width as f32, y as f32 / height as f32);
        let mut c = base;
        for (fu, fv, ph, amp) in &waves {
            let s = (std::f32::consts::TAU * (fu * u + fv * v) + ph).sin();
            for k in 0..3 {
                c[k] += amp[k] * s;
            }
        }
        let check = if ((x / cell) + (y / cell)) % 2 == 0 {
            0.05
        } else {
            -0.05
        };
        c.map(|v| (v + check).clamp(0.0, 1.0))
    })
}

/// One light's shadow map: a camera along the light and its depth buffer.
pub struct ShadowMap {
    camera: Camera,
    raster: Rasterization,
    bias: f64,
}

impl ShadowMap {
    /// A shadow map of the mesh for a light, framing the bounding sphere of `positions`.
    pub fn new(
        light: &DirectionalLight,
        positions: &[[f32; 3]],
        triangles: &[[u32; 3]],
        size: u32,
    ) -> Self {
        let (lo, hi) = crate::rig_cameras::bounds(positions.iter().copied())
            .unwrap_or((DVec3::ZERO, DVec3::ONE));
        let centre = 0.5 * (lo + hi);
        let radius = (0.5 * (hi - lo).length()).max(1e-3);
        let dir = DVec3::from(light.direction).normalize_or(DVec3::NEG_Y);
        let distance = 10.0 * radius;
        let up = if dir.y.abs() > 0.95 {
            DVec3::Z
        } else {
            DVec3::Y
        };
        let fov = 2.0 * (1.05 * radius / distance).asin();
        let camera = Camera::look_at(
            "light",
            size,
            size,
            fov,
            centre - dir * distance,
            centre,
            up,
        );
        let raster = rasterize(&camera, positions, triangles);
        ShadowMap {
            camera,
            raster,
            bias: 0.012 * radius,
        }
    }

    /// Fraction of light reaching world point `p` (1 lit, 0 shadowed), 3×3 PCF.
    pub fn light(&self, p: DVec3) -> f32 {
        let q = self.camera.project(p);
        if q.z <= 0.0 {
            return 1.0;
        }
        let (w, h) = (self.raster.width as i64, self.raster.height as i64);
        let (cx, cy) = (q.x.floor() as i64, q.y.floor() as i64);
        let mut lit = 0;
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (x, y) = (cx + dx, cy + dy);
                if x < 0 || y < 0 || x >= w || y >= h {
                    lit += 1;
                    continue;
                }
                let d = self.raster.depth[(y * w + x) as usize] as f64;
                if q.z <= d + self.bias {
                    lit += 1;
                }
            }
        }
        lit as f32 / 9.0
    }
}

/// A rendered view.
pub struct View {
    pub color: RgbImage,
    pub labels: LabelImage,
    pub raster: Rasterization,
}

/// Renders one view of a posed mesh: visibility, albedo, shading with shadows, background,
/// and labels (the label of each covered pixel's nearest triangle corner; background 0).
#[allow(clippy::too_many_arguments)]
pub fn render_view(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    normals: &[[f32; 3]],
    albedo: Albedo,
    vertex_labels: &[u8],
    lighting: &Lighting,
    shadows: &[Option<ShadowMap>],
    background: &RgbImage,
) -> View {
    let raster = rasterize(camera, positions, triangles);
    let (w, h) = (camera.width, camera.height);
    let mut color = background.clone();
    let mut labels = Image::new(w, h, 0u8);
    let eye = camera.centre();
    let lights: Vec<(DVec3, [f32; 3])> = lighting
        .lights
        .iter()
        .map(|l| {
            (
                -DVec3::from(l.direction).normalize_or(DVec3::NEG_Y),
                l.color,
            )
        })
        .collect();
    for i in 0..raster.triangle.len() {
        let t = raster.triangle[i];
        if t == vinecs_raster::NO_TRIANGLE {
            continue;
        }
        let b = raster.barycentric[i];
        let tri = triangles[t as usize];
        let corner = |k: usize| tri[k] as usize;
        let mix3 = |a: &[[f32; 3]]| -> [f32; 3] {
            let (p, q, r) = (a[corner(0)], a[corner(1)], a[corner(2)]);
            std::array::from_fn(|c| b[0] * p[c] + b[1] * q[c] + b[2] * r[c])
        };
        let p = DVec3::from(mix3(positions).map(f64::from));
        let mut n = DVec3::from(mix3(normals).map(f64::from)).normalize_or(DVec3::Y);
        if n.dot(eye - p) < 0.0 {
            n = -n;
        }
        let a = match albedo {
            Albedo::Vertex(c) => mix3(c),
            Albedo::Texture { image, uvs } => {
                let ut = uvs.triangles[t as usize];
                let (p0, p1, p2) = (
                    uvs.coords[ut[0] as usize],
                    uvs.coords[ut[1] as usize],
                    uvs.coords[ut[2] as usize],
                );
                let u = b[0] * p0[0] + b[1] * p1[0] + b[2] * p2[0];
                let v = b[0] * p0[1] + b[1] * p1[1] + b[2] * p2[1];
                sample_bilinear(
                    image,
                    u * image.width as f32,
                    (1.0 - v) * image.height as f32,
                )
            }
            Albedo::Constant(c) => c,
        };
        let mut irr = lighting.ambient;
        for (k, (l, c)) in lights.iter().enumerate() {
            let d = n.dot(*l).max(0.0) as f32;
            if d <= 0.0 {
                continue;
            }
            let s = match shadows.get(k) {
                Some(Some(map)) if lighting.shadows => map.light(p + n * map.bias),
                _ => 1.0,
            };
            for ch in 0..3 {
                irr[ch] += c[ch] * d * s;
            }
        }
        let out: [f32; 3] = std::array::from_fn(|ch| {
            linear_to_srgb((srgb_to_linear(a[ch]) * irr[ch]).clamp(0.0, 1.0))
        });
        color.pixels[i] = out;
        let k = if b[0] >= b[1] && b[0] >= b[2] {
            0
        } else if b[1] >= b[2] {
            1
        } else {
            2
        };
        labels.pixels[i] = vertex_labels.get(corner(k)).copied().unwrap_or(0);
    }
    View {
        color,
        labels,
        raster,
    }
}

/// Tiles images into a grid of `columns` (row-major), 2-pixel dark gaps; images of
/// different sizes are placed in cells of the largest size.
pub fn contact_sheet(images: &[RgbImage], columns: usize) -> RgbImage {
    let columns = columns.max(1);
    if images.is_empty() {
        return Image::new(1, 1, [0.0; 3]);
    }
    let cw = images.iter().map(|i| i.width).max().unwrap_or(1);
    let ch = images.iter().map(|i| i.height).max().unwrap_or(1);
    let rows = images.len().div_ceil(columns);
    let gap = 2;
    let cols = columns.min(images.len()) as u32;
    let w = cols * cw + (cols + 1) * gap;
    let h = rows as u32 * ch + (rows as u32 + 1) * gap;
    let mut sheet = Image::new(w, h, [0.08, 0.08, 0.08]);
    for (k, img) in images.iter().enumerate() {
        let (cx, cy) = ((k % columns) as u32, (k / columns) as u32);
        let (ox, oy) = (gap + cx * (cw + gap), gap + cy * (ch + gap));
        for y in 0..img.height {
            for x in 0..img.width {
                sheet.set(ox + x, oy + y, img.get(x, y));
            }
        }
    }
    sheet
}
