//! Error maps: per-vertex M2S coloured on the posed mesh, rendered from a capture
//! camera, with a colour bar and tick labels in centimetres drawn into the image.

use crate::colormap::{GLYPH_H, draw_text, text_width, viridis};
use glam::DVec3;
use vinecs_capture::Camera;
use vinecs_capture::image::RgbImage;
use vinecs_geometry::Mesh;
use vinecs_geometry::normals::vertex_normals;
use vinecs_raster::{Albedo, Background, DirectionalLight, Shading, render};

/// How an error map looks.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorMapStyle {
    /// The error (cm) shown at the top of the ramp; larger errors are clamped to it.
    pub max_cm: f32,
    /// Views smaller than this many pixels high are rendered at an integer multiple
    /// of their size that reaches it, so the legend stays legible.
    pub min_height: u32,
    /// sRGB background of the render and the legend panel.
    pub background: [f32; 3],
    /// sRGB colour of the legend text, ticks and bar outline.
    pub ink: [f32; 3],
    /// Number of labelled ticks on the bar, bottom (0) and top included (at least 2).
    pub ticks: u32,
}

impl Default for ErrorMapStyle {
    /// 0–2 cm, at least 480 px high, white background, black ink, 5 ticks.
    fn default() -> Self {
        ErrorMapStyle {
            max_cm: 2.0,
            min_height: 480,
            background: [1.0; 3],
            ink: [0.0; 3],
            ticks: 5,
        }
    }
}

/// The smallest of 1, 2, 2.5, 5 × 10^k that is at least `v` (1 for non-positive or
/// non-finite `v`): a round top for the colour scale.
pub fn nice_max(v: f32) -> f32 {
    if !v.is_finite() || v <= 0.0 {
        return 1.0;
    }
    let mut p = 10f32.powf(v.log10().floor());
    loop {
        for m in [1.0, 2.0, 2.5, 5.0] {
            if m * p >= v * (1.0 - 1e-6) {
                return m * p;
            }
        }
        p *= 10.0;
    }
}

/// The ramp colour (sRGB) of each error: 0 → dark violet, `max_cm` and above →
/// yellow; non-finite errors get the top colour.
pub fn error_colors(errors_cm: &[f32], max_cm: f32) -> Vec<[f32; 3]> {
    let max = if max_cm.is_finite() && max_cm > 0.0 {
        max_cm
    } else {
        1.0
    };
    errors_cm
        .iter()
        .map(|&e| viridis(if e.is_finite() { e / max } else { 1.0 }))
        .collect()
}

/// Decimals that show every multiple of `step` exactly (at most 3).
fn tick_decimals(step: f32) -> usize {
    (0..3)
        .find(|&d| {
            let x = step as f64 * 10f64.powi(d as i32);
            (x - x.round()).abs() < 1e-3 * x.abs().max(1.0)
        })
        .unwrap_or(3)
}

/// Renders `mesh` from `camera` with each vertex coloured by its error (cm), softly
/// lit from the camera, and a colour bar with tick labels (cm) in a panel on the right.
/// `errors_cm` holds one value per vertex (missing values count as non-finite).
pub fn render_error_map(
    camera: &Camera,
    mesh: &Mesh,
    errors_cm: &[f32],
    style: &ErrorMapStyle,
) -> RgbImage {
    let k = if camera.height == 0 {
        1
    } else {
        style.min_height.div_ceil(camera.height).max(1)
    };
    let cam = if k > 1 {
        camera.resized(camera.width * k, camera.height * k)
    } else {
        camera.clone()
    };
    let mut errors = errors_cm.to_vec();
    errors.resize(mesh.positions.len(), f32::INFINITY);
    let colors = error_colors(&errors, style.max_cm);
    let normals = vertex_normals(mesh);
    let towards_camera = cam.rotation.transpose() * DVec3::new(0.0, -0.3, -1.0);
    let shading = Shading {
        ambient: [0.55; 3],
        lights: vec![DirectionalLight {
            direction: towards_camera.as_vec3().to_array(),
            color: [0.5; 3],
        }],
        shadows: false,
        shadow_map_size: 256,
    };
    let view = render(
        &cam,
        &mesh.positions,
        &mesh.triangles,
        &normals,
        Albedo::Vertex(&colors),
        &shading,
        &Background::Color(style.background),
    )
    .color;
    let (w, h) = (view.width, view.height);
    let fs = (h / 200).max(1);
    let ticks = style.ticks.max(2);
    let max = if style.max_cm.is_finite() && style.max_cm > 0.0 {
        style.max_cm
    } else {
        1.0
    };
    let step = max / (ticks - 1) as f32;
    let decimals = tick_decimals(step);
    let labels: Vec<String> = (0..ticks)
        .map(|i| format!("{:.decimals$}", step * i as f32))
        .collect();
    let label_w = labels
        .iter()
        .map(|l| text_width(l, fs))
        .chain([text_width("cm", fs)])
        .max()
        .unwrap_or(0);
    let margin = 6 * fs;
    let bar_w = 8 * fs;
    let panel = margin + bar_w + margin + label_w + margin;
    let mut out = RgbImage::new(w + panel, h, style.background);
    for y in 0..h {
        for x in 0..w {
            out.set(x, y, view.get(x, y));
        }
    }
    // The bar, bottom = 0, top = max, outlined.
    let x0 = w + margin;
    let top = (h / 8).max((GLYPH_H + 6) * fs);
    let bottom = h.saturating_sub(h / 8).max(top + 1);
    for y in top..=bottom {
        let t = (bottom - y) as f32 / (bottom - top) as f32;
        let c = viridis(t);
        for x in x0..x0 + bar_w {
            out.set(x, y, c);
        }
    }
    for x in x0.saturating_sub(1)..=x0 + bar_w {
        out.set(x, top.saturating_sub(1), style.ink);
        out.set(x, (bottom + 1).min(h - 1), style.ink);
    }
    for y in top.saturating_sub(1)..=(bottom + 1).min(h - 1) {
        out.set(x0.saturating_sub(1), y, style.ink);
        out.set(x0 + bar_w, y, style.ink);
    }
    // Ticks and labels.
    let text_x = (x0 + bar_w + margin) as i64;
    for (i, label) in labels.iter().enumerate() {
        let y = bottom as f32 - (bottom - top) as f32 * i as f32 / (ticks - 1) as f32;
        let y = y.round() as u32;
        for x in x0 + bar_w..(x0 + bar_w + margin / 2).min(out.width) {
            for dy in 0..fs.div_ceil(2) {
                out.set(x, (y + dy).min(h - 1), style.ink);
            }
        }
        let ty = y as i64 - (GLYPH_H * fs / 2) as i64;
        draw_text(&mut out, text_x, ty, label, fs, style.ink);
    }
    let unit_y = top as i64 - ((GLYPH_H + 4) * fs) as i64;
    draw_text(&mut out, x0 as i64, unit_y.max(0), "cm", fs, style.ink);
    out
}
