//! Foreground masks for captures that ship none: background subtraction against a
//! clean background plate per camera, and chroma keying for green-screen studios.
//! Both end with the same cleanup (opening, closing, largest component, hole filling)
//! and both can draw a debug overlay. [`soft_edges`] turns any binary mask into an
//! anti-aliased one (coverage) from its image and the background behind it.

use serde::{Deserialize, Serialize};
use vinecs_capture::image::{
    Coverage, Image, Mask, RgbImage, contour, dilate, erode, srgb_to_linear,
};

/// Background subtraction settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackgroundOptions {
    /// Colour distance (RGB in [0, 1], Euclidean) above which a pixel differs from the
    /// plate. The distance is the minimum over the plate's 3×3 neighbourhood, which
    /// tolerates sub-pixel jitter and sensor noise.
    pub threshold: f32,
    /// Suppress cast shadows: darker than the plate by a brightness ratio within
    /// `shadow_ratio` and with nearly the same chromaticity.
    pub shadows: bool,
    /// Brightness ratio range (image / plate) counted as shadow.
    pub shadow_ratio: [f32; 2],
    /// Largest chromaticity difference of a shadow pixel.
    pub shadow_chroma: f32,
    pub cleanup: Cleanup,
}

impl Default for BackgroundOptions {
    fn default() -> Self {
        BackgroundOptions {
            threshold: 0.15,
            shadows: true,
            shadow_ratio: [0.35, 0.97],
            shadow_chroma: 0.04,
            cleanup: Cleanup::default(),
        }
    }
}

/// Chroma key settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChromaOptions {
    /// The screen colour, RGB in [0, 1]; `None` estimates it from the image border.
    pub key: Option<[f32; 3]>,
    /// Largest chroma (Cb, Cr) distance from the key counted as screen.
    pub tolerance: f32,
    pub cleanup: Cleanup,
}

impl Default for ChromaOptions {
    fn default() -> Self {
        ChromaOptions {
            key: None,
            tolerance: 0.12,
            cleanup: Cleanup::default(),
        }
    }
}

/// Morphological cleanup shared by both methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Cleanup {
    /// Radius (pixels) of the opening that removes specks; 0 disables it.
    pub open_radius: f32,
    /// Radius (pixels) of the closing that bridges small gaps; 0 disables it.
    pub close_radius: f32,
    /// Keep only the largest 8-connected foreground component.
    pub largest_component: bool,
    /// Fill background holes that do not touch the image border.
    pub fill_holes: bool,
}

impl Default for Cleanup {
    fn default() -> Self {
        Cleanup {
            open_radius: 1.0,
            close_radius: 2.0,
            largest_component: true,
            fill_holes: true,
        }
    }
}

/// Which method makes the masks.
#[derive(Clone, Debug, PartialEq)]
pub enum ForegroundMethod {
    Background(BackgroundOptions),
    Chroma(ChromaOptions),
}

fn chroma(c: [f32; 3]) -> [f32; 2] {
    let s = c[0] + c[1] + c[2] + 1e-3;
    [c[0] / s, c[1] / s]
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Background subtraction: `image` against the clean `plate` of the same camera.
/// Returns `None` when the sizes differ.
pub fn subtract_background(
    image: &RgbImage,
    plate: &RgbImage,
    options: &BackgroundOptions,
) -> Option<Mask> {
    if image.width != plate.width || image.height != plate.height {
        return None;
    }
    let (w, h) = (image.width as i64, image.height as i64);
    let raw = Mask::from_fn(image.width, image.height, |x, y| {
        let c = image.get(x, y);
        let mut best = f32::INFINITY;
        let mut best_b = plate.get(x, y);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (px, py) = (x as i64 + dx, y as i64 + dy);
                if px < 0 || py < 0 || px >= w || py >= h {
                    continue;
                }
                let b = plate.get(px as u32, py as u32);
                let d = dist(c, b);
                if d < best {
                    best = d;
                    best_b = b;
                }
            }
        }
        if best <= options.threshold {
            return false;
        }
        if options.shadows {
            let (ic, bc) = (c[0] + c[1] + c[2], best_b[0] + best_b[1] + best_b[2]);
            let ratio = ic / bc.max(1e-3);
            let (a, b) = (chroma(c), chroma(best_b));
            let dc = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            if ratio >= options.shadow_ratio[0]
                && ratio <= options.shadow_ratio[1]
                && dc <= options.shadow_chroma
            {
                return false;
            }
        }
        true
    });
    Some(clean(&raw, &options.cleanup))
}

fn cbcr(c: [f32; 3]) -> [f32; 2] {
    let y = 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
    [0.564 * (c[2] - y), 0.713 * (c[0] - y)]
}

/// The median colour of the image border (the key estimate when none is given).
pub fn border_colour(image: &RgbImage) -> [f32; 3] {
    let (w, h) = (image.width, image.height);
    let mut border: Vec<[f32; 3]> = Vec::new();
    for x in 0..w {
        border.push(image.get(x, 0));
        border.push(image.get(x, h - 1));
    }
    for y in 0..h {
        border.push(image.get(0, y));
        border.push(image.get(w - 1, y));
    }
    std::array::from_fn(|k| {
        let mut v: Vec<f32> = border.iter().map(|c| c[k]).collect();
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    })
}

/// Chroma keying: pixels whose chroma is within the tolerance of the key are screen.
pub fn chroma_key(image: &RgbImage, options: &ChromaOptions) -> Mask {
    let key = options.key.unwrap_or_else(|| border_colour(image));
    let k = cbcr(key);
    let raw = image.map(|c| {
        let q = cbcr(c);
        ((q[0] - k[0]).powi(2) + (q[1] - k[1]).powi(2)).sqrt() > options.tolerance
    });
    clean(&raw, &options.cleanup)
}

/// Runs one method; `plate` is needed for background subtraction.
pub fn extract(
    image: &RgbImage,
    plate: Option<&RgbImage>,
    method: &ForegroundMethod,
) -> Result<Mask, String> {
    match method {
        ForegroundMethod::Background(o) => {
            let plate = plate.ok_or("background subtraction needs a background plate")?;
            subtract_background(image, plate, o).ok_or_else(|| {
                format!(
                    "the background plate is {}x{}, the image {}x{}",
                    plate.width, plate.height, image.width, image.height
                )
            })
        }
        ForegroundMethod::Chroma(o) => Ok(chroma_key(image, o)),
    }
}

/// 8-connected component labels of `mask` (0 = not in the mask), and their sizes.
fn components(mask: &Mask) -> (Image<u32>, Vec<usize>) {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let mut labels = Image::new(mask.width, mask.height, 0u32);
    let mut sizes = vec![0usize];
    let mut stack = Vec::new();
    for start in 0..mask.pixels.len() {
        if !mask.pixels[start] || labels.pixels[start] != 0 {
            continue;
        }
        let id = sizes.len() as u32;
        sizes.push(0);
        labels.pixels[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            sizes[id as usize] += 1;
            let (x, y) = ((i as i64) % w, (i as i64) / w);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    let j = (ny * w + nx) as usize;
                    if mask.pixels[j] && labels.pixels[j] == 0 {
                        labels.pixels[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
    }
    (labels, sizes)
}

/// Keeps the largest 8-connected component (empty stays empty).
pub fn largest_component(mask: &Mask) -> Mask {
    let (labels, sizes) = components(mask);
    let Some((best, _)) = sizes.iter().enumerate().skip(1).max_by_key(|(_, s)| **s) else {
        return mask.clone();
    };
    labels.map(|l| l == best as u32)
}

/// Fills background regions that do not touch the border.
pub fn fill_holes(mask: &Mask) -> Mask {
    let inverse = mask.map(|m| !m);
    let (labels, sizes) = components(&inverse);
    let mut touches = vec![false; sizes.len()];
    let (w, h) = (mask.width, mask.height);
    for x in 0..w {
        touches[labels.get(x, 0) as usize] = true;
        touches[labels.get(x, h - 1) as usize] = true;
    }
    for y in 0..h {
        touches[labels.get(0, y) as usize] = true;
        touches[labels.get(w - 1, y) as usize] = true;
    }
    Mask::from_fn(w, h, |x, y| {
        mask.get(x, y) || !touches[labels.get(x, y) as usize]
    })
}

/// Opening, closing, largest component and hole filling as configured.
pub fn clean(mask: &Mask, cleanup: &Cleanup) -> Mask {
    let mut m = mask.clone();
    if cleanup.open_radius > 0.0 {
        m = dilate(&erode(&m, cleanup.open_radius), cleanup.open_radius);
    }
    if cleanup.close_radius > 0.0 {
        m = erode(&dilate(&m, cleanup.close_radius), cleanup.close_radius);
    }
    if cleanup.largest_component {
        m = largest_component(&m);
    }
    if cleanup.fill_holes {
        m = fill_holes(&m);
    }
    m
}

/// A debug picture: the image darkened outside the mask, foreground tinted red, the
/// mask contour in yellow.
pub fn overlay(image: &RgbImage, mask: &Mask) -> RgbImage {
    let edge = contour(mask);
    RgbImage::from_fn(image.width, image.height, |x, y| {
        let c = image.get(x, y);
        if edge.get(x, y) {
            [1.0, 1.0, 0.0]
        } else if mask.get(x, y) {
            [0.5 * c[0] + 0.5, 0.5 * c[1], 0.5 * c[2]]
        } else {
            [0.35 * c[0], 0.35 * c[1], 0.35 * c[2]]
        }
    })
}

/// Pixels around an edge pixel whose inner colours give its foreground colour.
const SOFT_EDGE_RADIUS: i64 = 2;
/// Below this linear-RGB distance between foreground and background colour an edge
/// pixel's mix says nothing (dark clothes on a dark background): it stays binary.
const SOFT_EDGE_CONTRAST: f32 = 0.02;

/// Where an image mixes foreground and background at its edges.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MixSpace {
    /// In linear light: a camera's sensor, a renderer's own film.
    Linear,
    /// On the stored sRGB values: an 8-bit render composited over a backdrop afterwards
    /// (`anny_cmu0101`'s images, `docs/import.md`).
    Srgb,
}

/// The coverage of a binary `mask`'s edge pixels, read from `image` as a mix of the
/// foreground's colour and the background's `plate` (same size; a uniform colour for a
/// backdrop): `I = α F + (1 − α) B` in `space`. `F` is the mean of the inner
/// foreground pixels within two pixels, `α` the projection of `I − B` onto `F − B`. The
/// mask keeps the last word on which side a pixel is: `α` is clamped to [½, 1] on its
/// foreground and below ½ on its background, so the mask above one half is `mask`
/// again. Pixels away from the edge, and edge pixels without contrast, are 0 or 1.
/// Anti-aliased renders and camera images both carry this mix; binary masks lose it.
pub fn soft_edges(mask: &Mask, image: &RgbImage, plate: &RgbImage, space: MixSpace) -> Coverage {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let lin = |c: [f32; 3]| match space {
        MixSpace::Linear => c.map(srgb_to_linear),
        MixSpace::Srgb => c,
    };
    let at = |x: i64, y: i64| mask.get(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32);
    let on_edge = |x: i64, y: i64| {
        let m = at(x, y);
        (-1..=1).any(|dy| (-1..=1).any(|dx| at(x + dx, y + dy) != m))
    };
    Image::from_fn(mask.width, mask.height, |x, y| {
        let (xi, yi) = (x as i64, y as i64);
        let inside = mask.get(x, y);
        let binary = if inside { 1.0 } else { 0.0 };
        if !on_edge(xi, yi) {
            return binary;
        }
        let (mut sum, mut n) = ([0f32; 3], 0);
        for yy in (yi - SOFT_EDGE_RADIUS).max(0)..=(yi + SOFT_EDGE_RADIUS).min(h - 1) {
            for xx in (xi - SOFT_EDGE_RADIUS).max(0)..=(xi + SOFT_EDGE_RADIUS).min(w - 1) {
                if at(xx, yy) && !on_edge(xx, yy) {
                    let c = lin(image.get(xx as u32, yy as u32));
                    for k in 0..3 {
                        sum[k] += c[k];
                    }
                    n += 1;
                }
            }
        }
        if n == 0 {
            return binary;
        }
        let b = lin(plate.get(x, y));
        let i = lin(image.get(x, y));
        let f: [f32; 3] = std::array::from_fn(|k| sum[k] / n as f32 - b[k]);
        let ff = f[0] * f[0] + f[1] * f[1] + f[2] * f[2];
        if ff < SOFT_EDGE_CONTRAST * SOFT_EDGE_CONTRAST {
            return binary;
        }
        let alpha = (0..3).map(|k| (i[k] - b[k]) * f[k]).sum::<f32>() / ff;
        if inside {
            alpha.clamp(0.5, 1.0)
        } else {
            // Below the 8-bit level that reads as foreground (128 / 255).
            alpha.clamp(0.0, 127.0 / 255.0)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use vinecs_capture::image::linear_to_srgb;

    #[test]
    fn soft_edges_read_the_coverage_back_from_the_mix() {
        // A disc of radius 6.3 px, coverage by 16×16 samples, a textured foreground
        // mixed with a grey backdrop in linear light, as a renderer or a lens does.
        let (w, h) = (24u32, 20u32);
        let truth = Image::from_fn(w, h, |x, y| {
            let mut n = 0;
            for j in 0..16 {
                for i in 0..16 {
                    let u = x as f32 + (i as f32 + 0.5) / 16.0 - 12.0;
                    let v = y as f32 + (j as f32 + 0.5) / 16.0 - 10.0;
                    n += (u * u + v * v < 6.3 * 6.3) as u32;
                }
            }
            n as f32 / 256.0
        });
        let back = [0.2f32, 0.25, 0.3];
        let fore = |x: u32, y: u32| {
            [
                0.8,
                0.3 + 0.01 * (x % 3) as f32,
                0.1 + 0.01 * (y % 2) as f32,
            ]
        };
        let image = Image::from_fn(w, h, |x, y| {
            let a = truth.get(x, y);
            let (f, b) = (fore(x, y), back);
            std::array::from_fn(|k| {
                linear_to_srgb(a * srgb_to_linear(f[k]) + (1.0 - a) * srgb_to_linear(b[k]))
            })
        });
        let mask = truth.map(|a| a > 0.5);
        let plate = Image::new(w, h, back);
        let soft = soft_edges(&mask, &image, &plate, MixSpace::Linear);
        assert_eq!(soft.map(|a| a > 0.5), mask, "the mask keeps its sides");
        let (mut err_soft, mut err_binary, mut n) = (0f32, 0f32, 0);
        for (i, &t) in truth.pixels.iter().enumerate() {
            if t > 0.02 && t < 0.98 {
                err_soft += (soft.pixels[i] - t).abs();
                err_binary += (mask.pixels[i] as u8 as f32 - t).abs();
                n += 1;
            }
        }
        let (err_soft, err_binary) = (err_soft / n as f32, err_binary / n as f32);
        assert!(
            err_soft < 0.05,
            "{err_soft} (binary {err_binary}) over {n} pixels"
        );
        assert!(err_binary > 0.15, "{err_binary}");
        // Without contrast the mix says nothing: the mask stays binary.
        let dark = soft_edges(&mask, &plate, &plate, MixSpace::Linear);
        assert_eq!(dark, mask.map(|m| m as u8 as f32));
    }
}
