//! A perceptual colour ramp (viridis, from `vinecs_capture::image`) and a tiny 5×7
//! bitmap font for legends.

use vinecs_capture::image::RgbImage;
/// The error ramp and luminance live with the image type, so reports use the same ramp.
pub use vinecs_capture::image::{luminance, viridis};

/// Glyph width and height of the font, pixels (before scaling).
pub const GLYPH_W: u32 = 5;
/// See [`GLYPH_W`].
pub const GLYPH_H: u32 = 7;

/// 5×7 glyphs, one row per byte, bit 4 the leftmost pixel.
fn glyph(c: char) -> Option<[u8; 7]> {
    Some(match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '>' => [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08],
        'c' => [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E],
        'm' => [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11],
        ' ' => [0x00; 7],
        _ => return None,
    })
}

/// Width in pixels of `text` drawn at `scale` (one blank column between glyphs).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 {
        0
    } else {
        (n * (GLYPH_W + 1) - 1) * scale
    }
}

/// Draws `text` with its top-left corner at `(x, y)`, each font pixel a
/// `scale × scale` block; pixels outside the image are clipped, and characters the
/// font lacks (anything but digits, `. - + >`, `c`, `m` and space) are drawn as blanks.
pub fn draw_text(image: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, color: [f32; 3]) {
    let s = scale.max(1) as i64;
    for (k, c) in text.chars().enumerate() {
        let Some(rows) = glyph(c) else { continue };
        let gx = x + k as i64 * (GLYPH_W as i64 + 1) * s;
        for (r, bits) in rows.iter().enumerate() {
            for col in 0..GLYPH_W as i64 {
                if bits & (0x10 >> col) == 0 {
                    continue;
                }
                for dy in 0..s {
                    for dx in 0..s {
                        let (px, py) = (gx + col * s + dx, y + r as i64 * s + dy);
                        if px >= 0 && py >= 0 && px < image.width as i64 && py < image.height as i64
                        {
                            image.set(px as u32, py as u32, color);
                        }
                    }
                }
            }
        }
    }
}
