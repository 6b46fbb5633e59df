//! Shaded rendering for synthetic captures and reports: Lambert + ambient in linear
//! light, optional shadow maps, label images and overlays.

use crate::raster::{
    NO_TRIANGLE, Projection, Rasterization, ScreenMesh, ScreenVertex, raster_screen, rasterize,
    screen_triangle,
};
use glam::DVec3;
use rayon::prelude::*;
use vinecs_capture::Camera;
use vinecs_capture::image::{
    LabelImage, Mask, RgbImage, linear_to_srgb, sample_bilinear, srgb_to_linear,
};
use vinecs_geometry::TexCoords;

/// Where surface colour comes from.
#[derive(Clone, Copy, Debug)]
pub enum Albedo<'a> {
    /// Per-vertex sRGB-encoded colours in [0, 1], interpolated in linear light.
    Vertex(&'a [[f32; 3]]),
    /// A texture (sRGB-encoded) sampled bilinearly at per-corner UVs; `v = 0` is the
    /// bottom row of the image, as in OBJ. UVs outside [0, 1] repeat.
    Texture {
        /// The texture image.
        image: &'a RgbImage,
        /// Per-corner texture coordinates, one UV triangle per mesh triangle.
        uvs: &'a TexCoords,
    },
    /// One sRGB-encoded colour everywhere.
    Constant([f32; 3]),
}

/// A light at infinity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionalLight {
    /// World direction towards the light (need not be unit length).
    pub direction: [f32; 3],
    /// Linear RGB intensity.
    pub color: [f32; 3],
}

/// Lighting of a render.
#[derive(Clone, Debug, PartialEq)]
pub struct Shading {
    /// Linear RGB ambient term, added to every lit pixel.
    pub ambient: [f32; 3],
    /// Directional lights (Lambert).
    pub lights: Vec<DirectionalLight>,
    /// Cast shadows from every light with an orthographic shadow map.
    pub shadows: bool,
    /// Side of each square shadow map, texels.
    pub shadow_map_size: u32,
}

impl Default for Shading {
    /// Ambient 0.25, one white light from above and in front (+y, +z), no shadows.
    fn default() -> Self {
        Shading {
            ambient: [0.25; 3],
            lights: vec![DirectionalLight {
                direction: [0.3, 1.0, 0.6],
                color: [0.8; 3],
            }],
            shadows: false,
            shadow_map_size: 1024,
        }
    }
}

impl Shading {
    /// A three-light rig fixed to `camera`: key light above-left of the camera, a
    /// weaker fill from the right and a rim light from behind; shadows off.
    pub fn studio(camera: &Camera) -> Self {
        // Directions given in camera axes (x right, y down, z forward) and turned to world.
        let to_world = |x: f64, y: f64, z: f64| {
            let d = camera.rotation.transpose() * DVec3::new(x, y, z);
            [d.x as f32, d.y as f32, d.z as f32]
        };
        Shading {
            ambient: [0.2; 3],
            lights: vec![
                DirectionalLight {
                    direction: to_world(-0.5, -0.7, -1.0),
                    color: [0.75; 3],
                },
                DirectionalLight {
                    direction: to_world(0.8, -0.1, -0.6),
                    color: [0.3; 3],
                },
                DirectionalLight {
                    direction: to_world(0.0, -0.6, 1.0),
                    color: [0.2; 3],
                },
            ],
            shadows: false,
            shadow_map_size: 1024,
        }
    }
}

/// What lies behind the mesh.
#[derive(Clone, Copy, Debug)]
pub enum Background<'a> {
    /// One sRGB-encoded colour.
    Color([f32; 3]),
    /// An sRGB-encoded image, resampled bilinearly if its size differs from the view.
    Image(&'a RgbImage),
}

/// A shaded image with the visibility it was shaded from.
#[derive(Clone, Debug, PartialEq)]
pub struct Render {
    /// sRGB-encoded colour in [0, 1].
    pub color: RgbImage,
    /// The rasterization of the mesh in the same view.
    pub raster: Rasterization,
}

/// Renders a mesh from `camera` with Lambert + ambient shading in linear light, encoded
/// to sRGB. `normals` are per-vertex (interpolated, renormalized, turned towards the
/// viewer on back faces); pass an empty slice for flat face normals. Panics when a
/// per-vertex array is shorter than `positions` or the UVs have fewer triangles.
pub fn render(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    normals: &[[f32; 3]],
    albedo: Albedo,
    shading: &Shading,
    background: &Background,
) -> Render {
    let raster = rasterize(camera, positions, triangles);
    let (w, h) = (camera.width, camera.height);
    let vertex_linear: Vec<[f32; 3]> = match albedo {
        Albedo::Vertex(c) => c.iter().map(|c| c.map(srgb_to_linear)).collect(),
        _ => Vec::new(),
    };
    let lights: Vec<(DVec3, [f32; 3])> = shading
        .lights
        .iter()
        .map(|l| (to_dvec(l.direction).normalize_or_zero(), l.color))
        .collect();
    let shadow_maps: Vec<Option<ShadowMap>> = lights
        .iter()
        .map(|(d, _)| {
            (shading.shadows && *d != DVec3::ZERO)
                .then(|| ShadowMap::build(*d, positions, triangles, shading.shadow_map_size.max(1)))
        })
        .collect();
    let eye = camera.centre();
    let mut color = RgbImage::new(w, h, [0.0; 3]);
    color
        .pixels
        .par_chunks_mut(w.max(1) as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let i = y * w as usize + x;
                let t = raster.triangle[i];
                if t == NO_TRIANGLE {
                    *out = background_at(background, w, h, x as u32, y as u32);
                    continue;
                }
                let tri = triangles[t as usize];
                let b = raster.barycentric[i].map(|v| v as f64);
                let corner = |k: usize| to_dvec(positions[tri[k] as usize]);
                let (p0, p1, p2) = (corner(0), corner(1), corner(2));
                let p = p0 * b[0] + p1 * b[1] + p2 * b[2];
                let face = (p1 - p0).cross(p2 - p0).normalize_or_zero();
                let mut n = if normals.is_empty() {
                    face
                } else {
                    let m = |k: usize| to_dvec(normals[tri[k] as usize]);
                    (m(0) * b[0] + m(1) * b[1] + m(2) * b[2]).normalize_or_zero()
                };
                // Two-sided lighting: a face seen from behind is lit as its other side.
                if face.dot(eye - p) < 0.0 {
                    n = -n;
                }
                let a = match albedo {
                    Albedo::Constant(c) => c.map(srgb_to_linear),
                    Albedo::Vertex(_) => {
                        let c = |k: usize| vertex_linear[tri[k] as usize];
                        std::array::from_fn(|j| {
                            (c(0)[j] as f64 * b[0] + c(1)[j] as f64 * b[1] + c(2)[j] as f64 * b[2])
                                as f32
                        })
                    }
                    Albedo::Texture { image, uvs } => {
                        let ut = uvs.triangles[t as usize];
                        let uv = |k: usize| uvs.coords[ut[k] as usize];
                        let u = uv(0)[0] as f64 * b[0]
                            + uv(1)[0] as f64 * b[1]
                            + uv(2)[0] as f64 * b[2];
                        let v = uv(0)[1] as f64 * b[0]
                            + uv(1)[1] as f64 * b[1]
                            + uv(2)[1] as f64 * b[2];
                        let wrap = |c: f64| {
                            if (0.0..=1.0).contains(&c) {
                                c
                            } else {
                                c.rem_euclid(1.0)
                            }
                        };
                        let (u, v) = (wrap(u), wrap(v));
                        let s = sample_bilinear(
                            image,
                            (u * image.width as f64) as f32,
                            ((1.0 - v) * image.height as f64) as f32,
                        );
                        s.map(srgb_to_linear)
                    }
                };
                let mut light = shading.ambient.map(|c| c as f64);
                for ((d, c), map) in lights.iter().zip(&shadow_maps) {
                    let cos = n.dot(*d);
                    if cos <= 0.0 {
                        continue;
                    }
                    let lit = map.as_ref().map_or(1.0, |m| m.lit_fraction(p, cos));
                    for j in 0..3 {
                        light[j] += c[j] as f64 * cos * lit;
                    }
                }
                *out = std::array::from_fn(|j| linear_to_srgb((a[j] as f64 * light[j]) as f32));
            }
        });
    Render { color, raster }
}

fn to_dvec(p: [f32; 3]) -> DVec3 {
    DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

fn background_at(background: &Background, w: u32, h: u32, x: u32, y: u32) -> [f32; 3] {
    match background {
        Background::Color(c) => *c,
        Background::Image(img) if img.width == w && img.height == h => img.get(x, y),
        Background::Image(img) => sample_bilinear(
            img,
            (x as f32 + 0.5) * img.width as f32 / w as f32,
            (y as f32 + 0.5) * img.height as f32 / h as f32,
        ),
    }
}

/// An orthographic depth map seen from a directional light, fitted to the mesh bounds.
struct ShadowMap {
    /// Light frame: map x, map y (down) and depth axis (from the light into the scene).
    axes: [DVec3; 3],
    /// Map-frame coordinates of texel (0, 0)'s corner, and texels per metre.
    min: [f64; 2],
    scale: f64,
    size: u32,
    depth: Vec<f32>,
}

impl ShadowMap {
    fn build(
        towards_light: DVec3,
        positions: &[[f32; 3]],
        triangles: &[[u32; 3]],
        size: u32,
    ) -> Self {
        let forward = -towards_light;
        let helper = if forward.y.abs() < 0.9 {
            DVec3::Y
        } else {
            DVec3::X
        };
        let right = forward.cross(helper).normalize();
        let down = forward.cross(right);
        let axes = [right, down, forward];
        let local: Vec<DVec3> = positions
            .iter()
            .map(|p| {
                let p = to_dvec(*p);
                DVec3::new(p.dot(right), p.dot(down), p.dot(forward))
            })
            .collect();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for p in &local {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        // Square texels with a two-texel margin so silhouettes do not touch the border.
        let extent = (hi.x - lo.x).max(hi.y - lo.y).max(1e-9);
        let scale = (size as f64 - 4.0).max(1.0) / extent;
        let min = [lo.x - 2.0 / scale, lo.y - 2.0 / scale];
        let tris: Vec<_> = triangles
            .par_iter()
            .enumerate()
            .filter_map(|(t, tri)| {
                let v = tri.map(|i| {
                    let p = local[i as usize];
                    ScreenVertex {
                        uv: [(p.x - min[0]) * scale, (p.y - min[1]) * scale],
                        z: p.z,
                        bary: [0.0; 3],
                    }
                });
                screen_triangle(v, t as u32, size, size, Projection::Orthographic)
            })
            .collect();
        let mut mesh = ScreenMesh::with_capacity(tris.len());
        for t in tris {
            mesh.push(t, true);
        }
        let mut raster = Rasterization::empty(0, 0);
        raster_screen(size, size, &mesh, &mut raster);
        let depth = raster.depth;
        ShadowMap {
            axes,
            min,
            scale,
            size,
            depth,
        }
    }

    /// Fraction of a 3×3 texel neighbourhood (percentage-closer filtering) from which
    /// `p` is seen by the light. The depth bias grows with the slope `tan θ` of the
    /// surface to the light, in texel sizes, to avoid shadow acne.
    fn lit_fraction(&self, p: DVec3, cos: f64) -> f64 {
        let (u, v, z) = (
            (p.dot(self.axes[0]) - self.min[0]) * self.scale,
            (p.dot(self.axes[1]) - self.min[1]) * self.scale,
            p.dot(self.axes[2]),
        );
        let tan = (1.0 - cos * cos).max(0.0).sqrt() / cos.max(1e-3);
        let bias = (1.5 + 2.0 * tan.min(8.0)) / self.scale;
        let (cx, cy) = (u.floor() as i64, v.floor() as i64);
        let n = self.size as i64;
        let mut lit = 0;
        for y in cy - 1..=cy + 1 {
            for x in cx - 1..=cx + 1 {
                let d = if x < 0 || y < 0 || x >= n || y >= n {
                    f32::INFINITY
                } else {
                    self.depth[(y * n + x) as usize]
                };
                if z <= d as f64 + bias {
                    lit += 1;
                }
            }
        }
        lit as f64 / 9.0
    }
}

/// A label image: every covered pixel takes the label of the covering triangle's corner
/// with the largest barycentric weight (the first corner on ties), others `background`.
pub fn render_labels(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    vertex_labels: &[u8],
    background: u8,
) -> LabelImage {
    let raster = rasterize(camera, positions, triangles);
    let pixels = raster
        .triangle
        .par_iter()
        .zip(raster.barycentric.par_iter())
        .map(|(&t, b)| {
            if t == NO_TRIANGLE {
                return background;
            }
            let mut k = 0;
            for j in 1..3 {
                if b[j] > b[k] {
                    k = j;
                }
            }
            vertex_labels[triangles[t as usize][k] as usize]
        })
        .collect();
    LabelImage {
        width: camera.width,
        height: camera.height,
        pixels,
    }
}

/// `base` with `over` blended in where `mask` is set: `(1 - alpha) base + alpha over`,
/// on the encoded values (a picture for eyes, not a light computation). All three
/// images must have the same size.
pub fn overlay(base: &RgbImage, over: &RgbImage, mask: &Mask, alpha: f32) -> RgbImage {
    assert!(
        base.width == over.width
            && base.height == over.height
            && base.width == mask.width
            && base.height == mask.height,
        "overlay: image sizes differ"
    );
    let pixels = base
        .pixels
        .iter()
        .zip(&over.pixels)
        .zip(&mask.pixels)
        .map(|((b, o), &m)| {
            if m {
                std::array::from_fn(|j| (1.0 - alpha) * b[j] + alpha * o[j])
            } else {
                *b
            }
        })
        .collect();
    RgbImage {
        width: base.width,
        height: base.height,
        pixels,
    }
}
