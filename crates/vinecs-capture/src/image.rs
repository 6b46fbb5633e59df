//! Images for captures: a plain row-major image type, PNG and JPEG files (JPEG through
//! the `image` crate; headers checked against [`MAX_IMAGE_PIXELS`] and the file size
//! before decoding), the exact Euclidean
//! distance transform of a mask, contours, morphology and resizing, and the viridis
//! colour ramp error maps and reports share.
//!
//! Colour images hold the stored (sRGB-encoded) values scaled to [0, 1]; convert with
//! [`srgb_to_linear`] / [`linear_to_srgb`] where lighting needs linear values.

use std::io::BufReader;
use std::path::Path;
use vinecs_geometry::FileError;
use vinecs_geometry::io::write_atomic;

/// A row-major image: pixel `(x, y)` is `pixels[y * width + x]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Image<T> {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<T>,
}

/// Colour image, RGB in [0, 1].
pub type RgbImage = Image<[f32; 3]>;
/// Foreground mask.
pub type Mask = Image<bool>;
/// Per-pixel class ids (human-parsing labels).
pub type LabelImage = Image<u8>;
/// Per-pixel foreground coverage in [0, 1]: a mask's alpha matte (a binary mask is 0 or 1).
pub type Coverage = Image<f32>;

impl<T: Copy> Image<T> {
    /// A `width × height` image filled with `value`.
    pub fn new(width: u32, height: u32, value: T) -> Self {
        Image {
            width,
            height,
            pixels: vec![value; width as usize * height as usize],
        }
    }

    /// Builds an image from a function of the pixel coordinates.
    pub fn from_fn(width: u32, height: u32, f: impl Fn(u32, u32) -> T) -> Self {
        let pixels = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Image {
            width,
            height,
            pixels,
        }
    }

    /// Index of pixel `(x, y)` in `pixels`.
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// Pixel `(x, y)`; panics outside the image like slice indexing.
    pub fn get(&self, x: u32, y: u32) -> T {
        self.pixels[self.index(x, y)]
    }

    /// Sets pixel `(x, y)`.
    pub fn set(&mut self, x: u32, y: u32, value: T) {
        let i = self.index(x, y);
        self.pixels[i] = value;
    }

    /// The same image with every pixel mapped by `f`.
    pub fn map<U>(&self, f: impl Fn(T) -> U) -> Image<U> {
        Image {
            width: self.width,
            height: self.height,
            pixels: self.pixels.iter().map(|&p| f(p)).collect(),
        }
    }
}

impl Mask {
    /// Number of foreground pixels.
    pub fn count(&self) -> usize {
        self.pixels.iter().filter(|&&p| p).count()
    }

    /// Intersection over union with another mask of the same size (1 when both are empty).
    pub fn iou(&self, other: &Mask) -> f64 {
        let (mut inter, mut union) = (0usize, 0usize);
        for (&a, &b) in self.pixels.iter().zip(&other.pixels) {
            inter += (a && b) as usize;
            union += (a || b) as usize;
        }
        if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        }
    }
}

/// sRGB transfer function, encoded → linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB transfer function, linear → encoded.
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Viridis (matplotlib) at ten evenly spaced points, sRGB 8-bit.
const VIRIDIS: [[u8; 3]; 10] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x28, 0x78],
    [0x3E, 0x4A, 0x89],
    [0x31, 0x68, 0x8E],
    [0x26, 0x82, 0x8E],
    [0x1F, 0x9E, 0x89],
    [0x35, 0xB7, 0x79],
    [0x6D, 0xCD, 0x59],
    [0xB4, 0xDE, 0x2C],
    [0xFD, 0xE7, 0x25],
];

/// The ramp at `t` in [0, 1] (clamped; NaN maps to the top), sRGB in [0, 1]: dark
/// violet for small errors, yellow for large ones. Interpolated in linear light
/// between the stops, so luminance rises strictly with `t`.
pub fn viridis(t: f32) -> [f32; 3] {
    let t = if t.is_nan() { 1.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f32;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f32;
    let lin = |c: [u8; 3]| c.map(|v| srgb_to_linear(v as f32 / 255.0));
    let (a, b) = (lin(VIRIDIS[i]), lin(VIRIDIS[i + 1]));
    [0, 1, 2].map(|k| linear_to_srgb(a[k] + (b[k] - a[k]) * f))
}

/// Relative luminance (Rec. 709) of an sRGB colour.
pub fn luminance(c: [f32; 3]) -> f32 {
    let l = c.map(srgb_to_linear);
    0.2126 * l[0] + 0.7152 * l[1] + 0.0722 * l[2]
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// The largest image side accepted by the readers, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 1 << 15;
/// The most pixels an image may have (2²⁶ ≈ 67 M: an 8K frame is 33 M). Headers are
/// checked against this, and against the file's size, before any pixel buffer is
/// allocated, so a small file claiming a huge image is refused instead of exhausting
/// memory.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 26;
/// Deflate cannot expand a stream by more than about 1032:1, so a PNG's uncompressed
/// scanlines are at most this many times its file size (plus [`RATIO_SLACK`]).
const PNG_MAX_RATIO: u64 = 1040;
/// A JPEG needs at least one Huffman-coded bit per 8×8 block and component, so with the
/// strongest chroma subsampling its decoded RGB is well under this ratio to its size.
const JPEG_MAX_RATIO: u64 = 2048;
const RATIO_SLACK: u64 = 1 << 16;

/// The still-image formats read in-process.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Jpeg,
}

impl ImageFormat {
    /// The format of a file by its first bytes (`None` for anything else).
    pub fn sniff(path: &Path) -> Result<Option<ImageFormat>, FileError> {
        use std::io::Read;
        let mut head = [0u8; 8];
        let mut f = std::fs::File::open(path).map_err(|e| FileError::io(path, e))?;
        let mut n = 0;
        while n < head.len() {
            match f.read(&mut head[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(FileError::io(path, e)),
            }
        }
        Ok(if n >= 8 && head == *b"\x89PNG\r\n\x1a\n" {
            Some(ImageFormat::Png)
        } else if n >= 3 && head[..3] == [0xFF, 0xD8, 0xFF] {
            Some(ImageFormat::Jpeg)
        } else {
            None
        })
    }
}

fn file_len(path: &Path) -> Result<u64, FileError> {
    std::fs::metadata(path)
        .map(|m| m.len())
        .map_err(|e| FileError::io(path, e))
}

/// Refuses image headers beyond [`MAX_IMAGE_SIDE`] / [`MAX_IMAGE_PIXELS`], or whose data
/// could not fit in a file of `file_len` bytes (`stream_bytes` is what the header says
/// the compressed stream decodes to).
fn check_dimensions(
    path: &Path,
    what: &str,
    width: u32,
    height: u32,
    stream_bytes: u64,
    file_len: u64,
    max_ratio: u64,
) -> Result<(), FileError> {
    if width == 0 || height == 0 {
        return Err(FileError::invalid(
            path,
            format!("{what} header gives an empty {width}x{height} image"),
        ));
    }
    let pixels = width as u64 * height as u64;
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE || pixels > MAX_IMAGE_PIXELS {
        return Err(FileError::invalid(
            path,
            format!(
                "{what} header claims {width}x{height} pixels, over the limit of {MAX_IMAGE_SIDE} per side and {MAX_IMAGE_PIXELS} in all"
            ),
        ));
    }
    if stream_bytes
        > max_ratio
            .saturating_mul(file_len)
            .saturating_add(RATIO_SLACK)
    {
        return Err(FileError::invalid(
            path,
            format!(
                "{what} header claims {width}x{height} pixels ({stream_bytes} bytes of image data), which a {file_len}-byte file cannot hold: truncated or corrupt"
            ),
        ));
    }
    Ok(())
}

struct Decoded {
    width: u32,
    height: u32,
    channels: usize,
    bytes: Vec<u8>,
}

fn png_reader(path: &Path) -> Result<png::Reader<BufReader<std::fs::File>>, FileError> {
    let len = file_len(path)?;
    let file = std::fs::File::open(path).map_err(|e| FileError::io(path, e))?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let bad = |e: png::DecodingError| FileError::invalid(path, format!("not a readable PNG: {e}"));
    let reader = decoder.read_info().map_err(bad)?;
    let info = reader.info();
    let bits = info.color_type.samples() as u64 * info.bit_depth as u8 as u64;
    let row = (info.width as u64 * bits).div_ceil(8) + 1;
    check_dimensions(
        path,
        "PNG",
        info.width,
        info.height,
        row * info.height as u64,
        len,
        PNG_MAX_RATIO,
    )?;
    Ok(reader)
}

fn decode_png(path: &Path) -> Result<Decoded, FileError> {
    let mut reader = png_reader(path)?;
    let bad = |e: png::DecodingError| FileError::invalid(path, format!("not a readable PNG: {e}"));
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| FileError::invalid(path, "PNG too large"))?;
    let mut bytes = vec![0; size];
    let info = reader.next_frame(&mut bytes).map_err(bad)?;
    bytes.truncate(info.buffer_size());
    let channels = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(FileError::invalid(path, "indexed PNG was not expanded"));
        }
    };
    Ok(Decoded {
        width: info.width,
        height: info.height,
        channels,
        bytes,
    })
}

fn jpeg_limits() -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_IMAGE_PIXELS * 4 + (64 << 20));
    limits
}

fn jpeg_reader(path: &Path) -> Result<image::ImageReader<BufReader<std::fs::File>>, FileError> {
    let file = std::fs::File::open(path).map_err(|e| FileError::io(path, e))?;
    let mut reader =
        image::ImageReader::with_format(BufReader::new(file), image::ImageFormat::Jpeg);
    reader.limits(jpeg_limits());
    Ok(reader)
}

fn jpeg_size(path: &Path) -> Result<(u32, u32), FileError> {
    let bad = |e: image::ImageError| FileError::invalid(path, format!("not a readable JPEG: {e}"));
    let (w, h) = jpeg_reader(path)?.into_dimensions().map_err(bad)?;
    check_dimensions(
        path,
        "JPEG",
        w,
        h,
        w as u64 * h as u64 * 3,
        file_len(path)?,
        JPEG_MAX_RATIO,
    )?;
    Ok((w, h))
}

fn decode_jpeg(path: &Path) -> Result<Decoded, FileError> {
    jpeg_size(path)?;
    let bad = |e: image::ImageError| FileError::invalid(path, format!("not a readable JPEG: {e}"));
    let img = jpeg_reader(path)?.decode().map_err(bad)?;
    let (width, height) = (img.width(), img.height());
    let (channels, bytes) = match img {
        image::DynamicImage::ImageLuma8(b) => (1, b.into_raw()),
        image::DynamicImage::ImageRgb8(b) => (3, b.into_raw()),
        other => (3, other.to_rgb8().into_raw()),
    };
    Ok(Decoded {
        width,
        height,
        channels,
        bytes,
    })
}

fn decode(path: &Path) -> Result<(Decoded, ImageFormat), FileError> {
    match ImageFormat::sniff(path)? {
        Some(ImageFormat::Png) => Ok((decode_png(path)?, ImageFormat::Png)),
        Some(ImageFormat::Jpeg) => Ok((decode_jpeg(path)?, ImageFormat::Jpeg)),
        None => Err(FileError::invalid(
            path,
            "not a PNG or JPEG image (other formats: convert them, or import the folder with ffmpeg installed)",
        )),
    }
}

/// The size of a PNG or JPEG image from its header alone (checked against the limits
/// of [`MAX_IMAGE_PIXELS`] and the file's size).
pub fn image_size(path: &Path) -> Result<(u32, u32), FileError> {
    if !path.is_file() {
        return Err(FileError::invalid(path, "image file does not exist"));
    }
    match ImageFormat::sniff(path)? {
        Some(ImageFormat::Png) => {
            let reader = png_reader(path)?;
            let info = reader.info();
            Ok((info.width, info.height))
        }
        Some(ImageFormat::Jpeg) => jpeg_size(path),
        None => Err(FileError::invalid(path, "not a PNG or JPEG image")),
    }
}

/// Reads a PNG or JPEG as RGB in [0, 1] (grey is replicated, alpha dropped).
pub fn read_rgb(path: &Path) -> Result<RgbImage, FileError> {
    let (d, _) = decode(path)?;
    let px = d.bytes.chunks_exact(d.channels).map(|c| {
        let f = |v: u8| v as f32 / 255.0;
        if d.channels >= 3 {
            [f(c[0]), f(c[1]), f(c[2])]
        } else {
            [f(c[0]); 3]
        }
    });
    Ok(Image {
        width: d.width,
        height: d.height,
        pixels: px.collect(),
    })
}

/// Reads a PNG or JPEG mask: a pixel is foreground when its first channel is above 127
/// (or, with an alpha channel, when alpha is above 127).
pub fn read_mask(path: &Path) -> Result<Mask, FileError> {
    Ok(read_coverage(path)?.map(|c| c > 0.5))
}

/// Reads a mask's grey levels (or, with an alpha channel, its alpha) as coverage in
/// [0, 1]. [`read_mask`] is this coverage above one half.
pub fn read_coverage(path: &Path) -> Result<Coverage, FileError> {
    let (d, _) = decode(path)?;
    let at = if matches!(d.channels, 2 | 4) {
        d.channels - 1
    } else {
        0
    };
    Ok(Image {
        width: d.width,
        height: d.height,
        pixels: d
            .bytes
            .chunks_exact(d.channels)
            .map(|c| c[at] as f32 / 255.0)
            .collect(),
    })
}

/// True when some pixel is partly covered: the mask places its edges within pixels.
pub fn has_partial_coverage(coverage: &Coverage) -> bool {
    coverage.pixels.iter().any(|&c| c > 0.0 && c < 1.0)
}

/// Writes coverage as an 8-bit grey PNG, atomically.
pub fn write_coverage(path: &Path, coverage: &Coverage) -> Result<(), FileError> {
    let bytes: Vec<u8> = coverage
        .pixels
        .iter()
        .map(|&c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    encode_png(
        path,
        coverage.width,
        coverage.height,
        png::ColorType::Grayscale,
        &bytes,
    )
}

/// Pixels from a coverage's edge within which [`coverage_signed_distance`] is exact; it
/// blends into the binary mask's distance over the next two pixels.
pub const SUBPIXEL_BAND: f32 = 3.0;

/// A coverage's one-half iso-line as line segments: marching squares on the coverage
/// interpolated bilinearly between pixel centres, which puts a partly covered pixel's
/// edge within it (within 0.09 pixel of a straight edge's true place). Points are in
/// image coordinates (pixel centres at integer + ½).
pub struct CoverageEdge {
    /// Cells per row: the squares between four neighbouring pixel centres.
    cells_wide: usize,
    /// Rows of cells.
    cells_high: usize,
    /// Cell `k`'s segments are `segments[start[k]..start[k + 1]]`.
    start: Vec<u32>,
    segments: Vec<[[f32; 2]; 2]>,
}

impl CoverageEdge {
    /// The iso-line of `coverage` (a binary one's lies half-way between foreground and
    /// background centres, cutting the staircase's corners).
    pub fn of(coverage: &Coverage) -> Self {
        let (w, h) = (coverage.width as usize, coverage.height as usize);
        let (cw, ch) = (w.saturating_sub(1), h.saturating_sub(1));
        let at = |x: usize, y: usize| coverage.pixels[y * w + x];
        let mut start = Vec::with_capacity(cw * ch + 1);
        let mut segments = Vec::new();
        for y in 0..ch {
            for x in 0..cw {
                start.push(segments.len() as u32);
                // Corners clockwise from the top left; side k joins corner k and k + 1.
                let corner = [(x, y), (x + 1, y), (x + 1, y + 1), (x, y + 1)];
                let v = corner.map(|(i, j)| at(i, j));
                let inside = v.map(|c| c > 0.5);
                if inside.iter().all(|&b| b == inside[0]) {
                    continue;
                }
                let crossing = |k: usize| {
                    let (a, b) = (k, (k + 1) % 4);
                    let t = ((0.5 - v[a]) / (v[b] - v[a])).clamp(0.0, 1.0);
                    let (pa, pb) = (corner[a], corner[b]);
                    [
                        pa.0 as f32 + 0.5 + t * (pb.0 as f32 - pa.0 as f32),
                        pa.1 as f32 + 0.5 + t * (pb.1 as f32 - pa.1 as f32),
                    ]
                };
                let cut: Vec<usize> = (0..4)
                    .filter(|&k| inside[k] != inside[(k + 1) % 4])
                    .collect();
                if cut.len() == 2 {
                    segments.push([crossing(cut[0]), crossing(cut[1])]);
                } else {
                    // A saddle: the centre's value decides which corners it joins.
                    let centre = v.iter().sum::<f32>() / 4.0 > 0.5;
                    let pairs = if centre == inside[0] {
                        [(0, 1), (2, 3)]
                    } else {
                        [(3, 0), (1, 2)]
                    };
                    for (a, b) in pairs {
                        segments.push([crossing(a), crossing(b)]);
                    }
                }
            }
        }
        start.push(segments.len() as u32);
        CoverageEdge {
            cells_wide: cw,
            cells_high: ch,
            start,
            segments,
        }
    }

    /// The iso-line's point nearest to `p` (image coordinates) among the segments of the
    /// cells within `radius` pixels of it, with its distance.
    pub fn nearest(&self, p: [f32; 2], radius: f32) -> Option<([f32; 2], f32)> {
        let span = |c: f32, n: usize| {
            let lo = (c - 0.5 - radius).floor().max(0.0) as usize;
            let hi = ((c - 0.5 + radius).floor() as i64).clamp(-1, n as i64 - 1);
            lo..(hi + 1).max(0) as usize
        };
        let mut best: Option<([f32; 2], f32)> = None;
        for y in span(p[1], self.cells_high) {
            for x in span(p[0], self.cells_wide) {
                let k = y * self.cells_wide + x;
                for &[a, b] in &self.segments[self.start[k] as usize..self.start[k + 1] as usize] {
                    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                    let len2 = dx * dx + dy * dy;
                    let t = if len2 > 0.0 {
                        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let q = [a[0] + t * dx, a[1] + t * dy];
                    let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                    if best.is_none_or(|(_, bd)| d < bd) {
                        best = Some((q, d));
                    }
                }
            }
        }
        best
    }

    /// [`coverage_signed_distance`] of the `coverage` this edge was made of.
    pub fn signed_distance(&self, coverage: &Coverage) -> Image<f32> {
        let mask = coverage.map(|c| c > 0.5);
        let binary = signed_edge_distance(&mask);
        let outer = SUBPIXEL_BAND + 2.0;
        let pixels = binary
            .pixels
            .iter()
            .zip(&mask.pixels)
            .enumerate()
            .map(|(i, (&b, &inside))| {
                if b.abs() >= outer {
                    return b;
                }
                let (x, y) = (i % coverage.width as usize, i / coverage.width as usize);
                let p = [x as f32 + 0.5, y as f32 + 0.5];
                let Some((_, d)) = self.nearest(p, outer + 1.5) else {
                    return b;
                };
                let exact = if inside { -d } else { d };
                let w = ((outer - b.abs()) / 2.0).clamp(0.0, 1.0);
                w * exact + (1.0 - w) * b
            })
            .collect();
        Image {
            width: coverage.width,
            height: coverage.height,
            pixels,
        }
    }
}

/// Signed distance (pixels, positive outside) from each pixel centre to the coverage's
/// one-half iso-line ([`CoverageEdge`]), exact within [`SUBPIXEL_BAND`] of it and
/// blended into [`signed_edge_distance`] of the mask above one half over the next two
/// pixels (farther out the half pixel a binary edge may be off matters little).
pub fn coverage_signed_distance(coverage: &Coverage) -> Image<f32> {
    CoverageEdge::of(coverage).signed_distance(coverage)
}

/// Reads a single-channel PNG of class ids (JPEG is refused: its compression changes
/// the ids along every boundary).
pub fn read_labels(path: &Path) -> Result<LabelImage, FileError> {
    let (d, format) = decode(path)?;
    if format == ImageFormat::Jpeg {
        return Err(FileError::invalid(
            path,
            "label images must be PNG: JPEG compression changes class ids",
        ));
    }
    if d.channels != 1 {
        return Err(FileError::invalid(
            path,
            format!(
                "label images must be single-channel, found {} channels",
                d.channels
            ),
        ));
    }
    Ok(Image {
        width: d.width,
        height: d.height,
        pixels: d.bytes,
    })
}

fn encode_png_to(
    w: &mut dyn std::io::Write,
    width: u32,
    height: u32,
    color: png::ColorType,
    bytes: &[u8],
) -> std::io::Result<()> {
    let mut enc = png::Encoder::new(w, width, height);
    enc.set_color(color);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(std::io::Error::other)?;
    writer
        .write_image_data(bytes)
        .map_err(std::io::Error::other)?;
    writer.finish().map_err(std::io::Error::other)
}

fn encode_png(
    path: &Path,
    width: u32,
    height: u32,
    color: png::ColorType,
    bytes: &[u8],
) -> Result<(), FileError> {
    write_atomic(path, |w| encode_png_to(w, width, height, color, bytes))
}

fn rgb_bytes(image: &RgbImage) -> Vec<u8> {
    image.pixels.iter().flat_map(|p| p.map(to_u8)).collect()
}

/// Encodes an RGB image (values in [0, 1], clamped) as 8-bit PNG bytes in memory, the
/// same bytes [`write_rgb`] writes.
pub fn png_bytes(image: &RgbImage) -> Vec<u8> {
    let mut out = Vec::new();
    encode_png_to(
        &mut out,
        image.width,
        image.height,
        png::ColorType::Rgb,
        &rgb_bytes(image),
    )
    .expect("PNG encoding into memory cannot fail");
    out
}

/// Writes an RGB image (values in [0, 1], clamped) as an 8-bit PNG, atomically.
pub fn write_rgb(path: &Path, image: &RgbImage) -> Result<(), FileError> {
    encode_png(
        path,
        image.width,
        image.height,
        png::ColorType::Rgb,
        &rgb_bytes(image),
    )
}

/// Writes a mask as an 8-bit grey PNG (0 or 255), atomically.
pub fn write_mask(path: &Path, mask: &Mask) -> Result<(), FileError> {
    let bytes: Vec<u8> = mask
        .pixels
        .iter()
        .map(|&m| if m { 255 } else { 0 })
        .collect();
    encode_png(
        path,
        mask.width,
        mask.height,
        png::ColorType::Grayscale,
        &bytes,
    )
}

/// Writes class ids as an 8-bit grey PNG, atomically.
pub fn write_labels(path: &Path, labels: &LabelImage) -> Result<(), FileError> {
    encode_png(
        path,
        labels.width,
        labels.height,
        png::ColorType::Grayscale,
        &labels.pixels,
    )
}

/// Squared distances of the 1-D lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012):
/// `out[q] = min_p (q - p)² + f[p]`, with `f` infinite where there is no source.
fn dt_1d(f: &[f32], out: &mut [f32], v: &mut [usize], z: &mut [f32]) {
    let n = f.len();
    let mut k = 0usize;
    let first = f.iter().position(|x| x.is_finite());
    let Some(first) = first else {
        out.fill(f32::INFINITY);
        return;
    };
    v[0] = first;
    z[0] = f32::NEG_INFINITY;
    z[1] = f32::INFINITY;
    for q in first + 1..n {
        if !f[q].is_finite() {
            continue;
        }
        loop {
            let p = v[k];
            let s =
                ((f[q] + (q * q) as f32) - (f[p] + (p * p) as f32)) / (2.0 * (q as f32 - p as f32));
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola dominates the whole envelope.
                v[0] = q;
                z[1] = f32::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f32::INFINITY;
            break;
        }
    }
    let mut k = 0usize;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f32 {
            k += 1;
        }
        let p = v[k];
        let d = q as f32 - p as f32;
        *o = d * d + f[p];
    }
}

/// Exact Euclidean distance (in pixels, between pixel centres) from every pixel to the
/// nearest `true` pixel of `sources`; infinite everywhere when there is none.
pub fn distance_transform(sources: &Mask) -> Image<f32> {
    let (w, h) = (sources.width as usize, sources.height as usize);
    let mut grid: Vec<f32> = sources
        .pixels
        .iter()
        .map(|&s| if s { 0.0 } else { f32::INFINITY })
        .collect();
    let n = w.max(h);
    let (mut f, mut out, mut v, mut z) = (
        vec![0f32; n],
        vec![0f32; n],
        vec![0usize; n],
        vec![0f32; n + 1],
    );
    for x in 0..w {
        for y in 0..h {
            f[y] = grid[y * w + x];
        }
        dt_1d(&f[..h], &mut out[..h], &mut v, &mut z);
        for y in 0..h {
            grid[y * w + x] = out[y];
        }
    }
    for y in 0..h {
        let row = &mut grid[y * w..(y + 1) * w];
        f[..w].copy_from_slice(row);
        dt_1d(&f[..w], &mut out[..w], &mut v, &mut z);
        for (r, o) in row.iter_mut().zip(&out[..w]) {
            *r = o.sqrt();
        }
    }
    Image {
        width: sources.width,
        height: sources.height,
        pixels: grid,
    }
}

/// Signed distance (pixels) from each pixel centre to the mask's edge, which lies half-way
/// between a foreground and a background pixel centre: the distance to the nearest pixel
/// of the other kind less half a pixel, positive outside, negative inside; infinite where
/// the other kind is absent (an empty or full mask).
pub fn signed_edge_distance(mask: &Mask) -> Image<f32> {
    let to_fg = distance_transform(mask);
    let to_bg = distance_transform(&mask.map(|m| !m));
    Image {
        width: mask.width,
        height: mask.height,
        pixels: mask
            .pixels
            .iter()
            .zip(to_fg.pixels.iter().zip(&to_bg.pixels))
            .map(|(&inside, (&dfg, &dbg))| if inside { -(dbg - 0.5) } else { dfg - 0.5 })
            .collect(),
    }
}

/// Foreground pixels with a 4-connected background neighbour or on the image border.
pub fn contour(mask: &Mask) -> Mask {
    let (w, h) = (mask.width, mask.height);
    Image::from_fn(w, h, |x, y| {
        mask.get(x, y)
            && (x == 0
                || y == 0
                || x + 1 == w
                || y + 1 == h
                || !mask.get(x - 1, y)
                || !mask.get(x + 1, y)
                || !mask.get(x, y - 1)
                || !mask.get(x, y + 1))
    })
}

/// The pixel coordinates `(x, y)` of every `true` pixel.
pub fn true_pixels(mask: &Mask) -> Vec<(u32, u32)> {
    (0..mask.height)
        .flat_map(|y| (0..mask.width).map(move |x| (x, y)))
        .filter(|&(x, y)| mask.get(x, y))
        .collect()
}

/// Erosion by a Euclidean disc of `radius` pixels: keeps pixels farther than `radius`
/// from every background pixel (pixels outside the image do not count as background).
pub fn erode(mask: &Mask, radius: f32) -> Mask {
    let background = mask.map(|m| !m);
    let d = distance_transform(&background);
    Image {
        width: mask.width,
        height: mask.height,
        pixels: d.pixels.iter().map(|&d| d > radius).collect(),
    }
}

/// Dilation by a Euclidean disc of `radius` pixels.
pub fn dilate(mask: &Mask, radius: f32) -> Mask {
    let d = distance_transform(mask);
    Image {
        width: mask.width,
        height: mask.height,
        pixels: d.pixels.iter().map(|&d| d <= radius).collect(),
    }
}

/// Bilinear sample at continuous pixel coordinates (pixel centres at integer + 0.5),
/// clamped at the border.
pub fn sample_bilinear<const N: usize>(image: &Image<[f32; N]>, u: f32, v: f32) -> [f32; N] {
    let (w, h) = (image.width as i64, image.height as i64);
    let (fx, fy) = (u - 0.5, v - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - x0, fy - y0);
    let at = |x: i64, y: i64| image.pixels[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
    let (x0, y0) = (x0 as i64, y0 as i64);
    let (a, b, c, d) = (
        at(x0, y0),
        at(x0 + 1, y0),
        at(x0, y0 + 1),
        at(x0 + 1, y0 + 1),
    );
    std::array::from_fn(|k| {
        (a[k] * (1.0 - tx) + b[k] * tx) * (1.0 - ty) + (c[k] * (1.0 - tx) + d[k] * tx) * ty
    })
}

/// Resizes a colour image by area averaging (downscale) or bilinear interpolation (upscale).
pub fn resize_rgb(image: &RgbImage, width: u32, height: u32) -> RgbImage {
    let sx = image.width as f32 / width as f32;
    let sy = image.height as f32 / height as f32;
    if sx <= 1.0 && sy <= 1.0 {
        return Image::from_fn(width, height, |x, y| {
            sample_bilinear(image, (x as f32 + 0.5) * sx, (y as f32 + 0.5) * sy)
        });
    }
    Image::from_fn(width, height, |x, y| {
        let (x0, x1) = (
            (x as f32 * sx) as u32,
            (((x + 1) as f32 * sx).ceil() as u32).min(image.width),
        );
        let (y0, y1) = (
            (y as f32 * sy) as u32,
            (((y + 1) as f32 * sy).ceil() as u32).min(image.height),
        );
        let mut acc = [0f32; 3];
        let mut n = 0f32;
        for yy in y0..y1.max(y0 + 1) {
            for xx in x0..x1.max(x0 + 1) {
                let p = image.get(xx.min(image.width - 1), yy.min(image.height - 1));
                (0..3).for_each(|k| acc[k] += p[k]);
                n += 1.0;
            }
        }
        acc.map(|a| a / n)
    })
}

/// Resizes a mask: a target pixel is foreground when the source pixel under its
/// centre is (nearest neighbour, so masks stay binary and aligned with their camera).
pub fn resize_nearest<T: Copy>(image: &Image<T>, width: u32, height: u32) -> Image<T> {
    let sx = image.width as f32 / width as f32;
    let sy = image.height as f32 / height as f32;
    Image::from_fn(width, height, |x, y| {
        let xs = (((x as f32 + 0.5) * sx) as u32).min(image.width - 1);
        let ys = (((y as f32 + 0.5) * sy) as u32).min(image.height - 1);
        image.get(xs, ys)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_mask(w: u32, h: u32, seed: u64, density: f64) -> Mask {
        Image::from_fn(w, h, |x, y| {
            let mut s = seed ^ ((y as u64) << 32 | x as u64);
            for _ in 0..3 {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
            }
            ((s >> 33) as f64 / (1u64 << 31) as f64) < density
        })
    }

    #[test]
    fn distance_transform_equals_brute_force() {
        for (seed, density) in [(1, 0.02), (2, 0.2), (3, 0.6), (4, 0.001)] {
            let m = random_mask(37, 23, seed, density);
            let dt = distance_transform(&m);
            let sources = true_pixels(&m);
            for y in 0..m.height {
                for x in 0..m.width {
                    let brute = sources
                        .iter()
                        .map(|&(sx, sy)| {
                            ((sx as f32 - x as f32).powi(2) + (sy as f32 - y as f32).powi(2)).sqrt()
                        })
                        .fold(f32::INFINITY, f32::min);
                    let got = dt.get(x, y);
                    assert!(
                        got == brute || (got - brute).abs() < 1e-4,
                        "({x},{y}) {got} vs {brute} seed {seed}"
                    );
                }
            }
        }
        assert!(
            distance_transform(&Image::new(4, 3, false))
                .pixels
                .iter()
                .all(|d| d.is_infinite())
        );
    }

    #[test]
    fn morphology_and_contour_of_a_disc() {
        let disc = Image::from_fn(41, 41, |x, y| {
            ((x as f32 - 20.0).powi(2) + (y as f32 - 20.0).powi(2)).sqrt() <= 10.0
        });
        let eroded = erode(&disc, 3.0);
        let dilated = dilate(&disc, 3.0);
        let radius = |m: &Mask| (m.count() as f64 / std::f64::consts::PI).sqrt();
        assert!((radius(&eroded) - 7.0).abs() < 0.5, "{}", radius(&eroded));
        assert!(
            (radius(&dilated) - 13.0).abs() < 0.5,
            "{}",
            radius(&dilated)
        );
        let c = contour(&disc);
        for (x, y) in true_pixels(&c) {
            let r = ((x as f32 - 20.0).powi(2) + (y as f32 - 20.0).powi(2)).sqrt();
            assert!((9.0..=10.0).contains(&r), "contour pixel at radius {r}");
        }
        assert!(
            (c.count() as f64) > 50.0 && (c.count() as f64) < 90.0,
            "{}",
            c.count()
        );
        // The disc lies inside its dilation, so IoU is the ratio of their areas.
        assert!((disc.iou(&dilated) - disc.count() as f64 / dilated.count() as f64).abs() < 1e-12);
    }

    #[test]
    fn png_round_trips() {
        let dir = std::env::temp_dir().join(format!("vinecs-img-{}", std::process::id()));
        let rgb = Image::from_fn(7, 5, |x, y| [x as f32 / 6.0, y as f32 / 4.0, 0.5]);
        write_rgb(&dir.join("a.png"), &rgb).unwrap();
        let back = read_rgb(&dir.join("a.png")).unwrap();
        assert!(
            rgb.pixels
                .iter()
                .zip(&back.pixels)
                .all(|(a, b)| (0..3).all(|k| (a[k] - b[k]).abs() <= 0.5 / 255.0 + 1e-6))
        );
        let mask = random_mask(9, 4, 5, 0.5);
        write_mask(&dir.join("m.png"), &mask).unwrap();
        assert_eq!(read_mask(&dir.join("m.png")).unwrap(), mask);
        let labels = Image::from_fn(6, 6, |x, y| (x * 3 + y) as u8);
        write_labels(&dir.join("l.png"), &labels).unwrap();
        assert_eq!(read_labels(&dir.join("l.png")).unwrap(), labels);
        assert!(
            read_labels(&dir.join("a.png"))
                .unwrap_err()
                .to_string()
                .contains("single-channel")
        );
        std::fs::write(dir.join("bad.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let err = read_rgb(&dir.join("bad.png")).unwrap_err().to_string();
        assert!(
            err.contains("bad.png") && err.contains("not a readable PNG"),
            "{err}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// A PNG of `signature + IHDR(width, height, 8-bit RGB) + IDAT(idat) + IEND`.
    fn tiny_png(width: u32, height: u32, idat: &[u8]) -> Vec<u8> {
        let chunk = |kind: &[u8], data: &[u8]| {
            let mut c = (data.len() as u32).to_be_bytes().to_vec();
            let mut body = kind.to_vec();
            body.extend_from_slice(data);
            c.extend_from_slice(&body);
            c.extend_from_slice(&crc32fast::hash(&body).to_be_bytes());
            c
        };
        let mut ihdr = width.to_be_bytes().to_vec();
        ihdr.extend_from_slice(&height.to_be_bytes());
        ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
        let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
        out.extend(chunk(b"IHDR", &ihdr));
        out.extend(chunk(b"IDAT", idat));
        out.extend(chunk(b"IEND", &[]));
        out
    }

    /// Found by fuzzing: a 69-byte PNG whose header claims 65536² or 1048576² pixels made
    /// the decoder allocate the whole image up front and abort.
    #[test]
    fn huge_png_headers_are_refused_before_allocating() {
        let dir = std::env::temp_dir().join(format!("vinecs-img-huge-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let idat = [
            0x78, 0x9c, 0x63, 0x60, 0x00, 0x00, 0x00, 0x02, 0x00, 0x01, 0, 0,
        ];
        for (side, expected) in [
            (65536u32, "over the limit"),
            (1 << 20, "over the limit"),
            (4000, "cannot hold"),
        ] {
            let bytes = tiny_png(side, side, &idat);
            assert_eq!(bytes.len(), 69);
            let p = dir.join(format!("huge-{side}.png"));
            std::fs::write(&p, &bytes).unwrap();
            for err in [
                read_rgb(&p).unwrap_err(),
                read_mask(&p).unwrap_err(),
                image_size(&p).unwrap_err(),
            ] {
                let msg = err.to_string();
                assert!(
                    msg.contains(&format!("huge-{side}.png")) && msg.contains(expected),
                    "{msg}"
                );
            }
        }
        // A real, highly compressible image passes the size-ratio test.
        let black = Image::new(4000, 3000, false);
        write_mask(&dir.join("black.png"), &black).unwrap();
        assert_eq!(image_size(&dir.join("black.png")).unwrap(), (4000, 3000));
        assert_eq!(read_mask(&dir.join("black.png")).unwrap().count(), 0);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn jpeg_reads_within_compression_tolerance() {
        let dir = std::env::temp_dir().join(format!("vinecs-img-jpeg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A smooth colour image and a blocky mask, written by the image crate's encoder.
        let (w, h) = (48u32, 32u32);
        let rgb: Vec<u8> = (0..h)
            .flat_map(|y| (0..w).flat_map(move |x| [(x * 5) as u8, (y * 7) as u8, 128]))
            .collect();
        let path = dir.join("frame.jpg");
        let mut file = std::fs::File::create(&path).unwrap();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut file, 95)
            .encode(&rgb, w, h, image::ExtendedColorType::Rgb8)
            .unwrap();
        drop(file);
        assert_eq!(image_size(&path).unwrap(), (w, h));
        let img = read_rgb(&path).unwrap();
        assert_eq!((img.width, img.height), (w, h));
        let worst = img
            .pixels
            .iter()
            .zip(rgb.chunks_exact(3))
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k] as f32 / 255.0).abs()))
            .fold(0f32, f32::max);
        assert!(worst < 8.0 / 255.0, "worst channel error {}", worst * 255.0);
        let grey: Vec<u8> = (0..h)
            .flat_map(|y| {
                (0..w).map(move |x| {
                    if (8..24).contains(&x) && y >= 8 {
                        255
                    } else {
                        0
                    }
                })
            })
            .collect();
        let mpath = dir.join("mask.jpeg");
        let mut file = std::fs::File::create(&mpath).unwrap();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut file, 90)
            .encode(&grey, w, h, image::ExtendedColorType::L8)
            .unwrap();
        drop(file);
        let mask = read_mask(&mpath).unwrap();
        let expected = Image::from_fn(w, h, |x, y| (8..24).contains(&x) && y >= 8);
        assert_eq!(mask, expected);
        let err = read_labels(&mpath).unwrap_err().to_string();
        assert!(
            err.contains("mask.jpeg") && err.contains("must be PNG"),
            "{err}"
        );
        // A JPEG cut short after its header still decodes or fails cleanly, never panics.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(dir.join("cut.jpg"), &bytes[..bytes.len() / 3]).unwrap();
        let _ = read_rgb(&dir.join("cut.jpg"));
        std::fs::write(dir.join("text.png"), "hello").unwrap();
        let err = read_rgb(&dir.join("text.png")).unwrap_err().to_string();
        assert!(err.contains("not a PNG or JPEG"), "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]
        #[test]
        fn mutated_images_never_panic(at in 0usize..400, byte in proptest::prelude::any::<u8>(), cut in 0usize..500, jpeg in proptest::prelude::any::<bool>()) {
            let dir = std::env::temp_dir().join(format!("vinecs-img-fuzz-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let img = Image::from_fn(9, 7, |x, y| [x as f32 / 9.0, y as f32 / 7.0, 0.3]);
            let path = dir.join(format!("f-{at}-{byte}-{cut}.img"));
            let mut bytes = if jpeg {
                let raw: Vec<u8> = img.pixels.iter().flat_map(|p| p.map(to_u8)).collect();
                let mut v = Vec::new();
                image::codecs::jpeg::JpegEncoder::new(&mut v).encode(&raw, 9, 7, image::ExtendedColorType::Rgb8).unwrap();
                v
            } else {
                write_rgb(&path, &img).unwrap();
                std::fs::read(&path).unwrap()
            };
            let at = at.min(bytes.len() - 1);
            bytes[at] = byte;
            bytes.truncate(cut.max(1).min(bytes.len()));
            std::fs::write(&path, &bytes).unwrap();
            let _ = read_rgb(&path);
            let _ = read_mask(&path);
            let _ = image_size(&path);
            let _ = std::fs::remove_file(&path);
        }
    }

    #[test]
    fn resizing_keeps_means_and_alignment() {
        let img = Image::from_fn(8, 6, |x, _| [x as f32, 0.0, 1.0]);
        let half = resize_rgb(&img, 4, 3);
        assert_eq!(half.get(0, 0), [0.5, 0.0, 1.0]);
        assert_eq!(half.get(3, 2), [6.5, 0.0, 1.0]);
        let up = resize_rgb(&img, 16, 12);
        assert!((up.get(5, 0)[0] - 2.25).abs() < 1e-6, "{:?}", up.get(5, 0));
        let m = Image::from_fn(8, 8, |x, y| x >= 4 && y < 2);
        let n = resize_nearest(&m, 4, 4);
        assert_eq!(n.count(), 2);
        assert!(n.get(2, 0) && n.get(3, 0));
    }

    /// Coverage of the half-plane `n · p < c` (pixel coordinates) by 16×16 samples a pixel.
    fn half_plane_coverage(w: u32, h: u32, n: [f32; 2], c: f32) -> Coverage {
        Image::from_fn(w, h, |x, y| {
            let mut inside = 0;
            for i in 0..16 {
                for j in 0..16 {
                    let (u, v) = (
                        x as f32 + (i as f32 + 0.5) / 16.0,
                        y as f32 + (j as f32 + 0.5) / 16.0,
                    );
                    inside += (n[0] * u + n[1] * v < c) as u32;
                }
            }
            inside as f32 / 256.0
        })
    }

    #[test]
    fn coverage_places_edges_within_pixels() {
        let len = (1.0f32 + 0.3 * 0.3).sqrt();
        for (n, c) in [
            ([1.0, 0.0], 10.3),
            ([1.0, 0.0], 10.75),
            ([1.0 / len, 0.3 / len], 11.1),
        ] {
            let cov = half_plane_coverage(24, 16, n, c);
            assert!(has_partial_coverage(&cov));
            let binary = cov.map(|a| if a > 0.5 { 1.0 } else { 0.0 });
            assert!(!has_partial_coverage(&binary));
            let worst = |cov: &Coverage| {
                let d = coverage_signed_distance(cov);
                let mut worst = 0f32;
                for y in 2..14 {
                    for x in 0..24 {
                        let (u, v) = (x as f32 + 0.5, y as f32 + 0.5);
                        let truth = n[0] * u + n[1] * v - c;
                        if truth.abs() < SUBPIXEL_BAND {
                            worst = worst.max((d.get(x, y) - truth).abs());
                        }
                    }
                }
                worst
            };
            let (soft, hard) = (worst(&cov), worst(&binary));
            assert!(soft < 0.1, "edge {n:?} {c}: coverage error {soft} px");
            assert!(hard > 0.2, "edge {n:?} {c}: binary error {hard} px");
            // The nearest iso-line point lies on the true edge.
            let (q, _) = CoverageEdge::of(&cov).nearest([6.5, 8.5], 8.0).unwrap();
            assert!((n[0] * q[0] + n[1] * q[1] - c).abs() < 0.1, "{q:?}");
        }
        // A binary mask's straight edge is half-way between foreground and background
        // centres, as `signed_edge_distance` puts it, and far from the edge they agree.
        let m = Image::from_fn(20, 6, |x, _| x < 5);
        let d = coverage_signed_distance(&m.map(|b| b as u8 as f32));
        let plain = signed_edge_distance(&m);
        for x in 0..20 {
            assert!((d.get(x, 2) - (x as f32 + 0.5 - 5.0)).abs() < 1e-5, "{x}");
            assert!((plain.get(x, 2) - d.get(x, 2)).abs() < 1e-5);
        }
        // Nothing to find: an empty coverage has no edge.
        assert!(
            CoverageEdge::of(&Image::new(5, 4, 0.0))
                .nearest([2.0, 2.0], 9.0)
                .is_none()
        );
    }

    #[test]
    fn coverage_survives_a_png() {
        let dir = std::env::temp_dir().join(format!("vinecs-coverage-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.png");
        let cov = half_plane_coverage(9, 7, [0.6, 0.8], 5.2);
        write_coverage(&path, &cov).unwrap();
        let back = read_coverage(&path).unwrap();
        for (a, b) in cov.pixels.iter().zip(&back.pixels) {
            assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6, "{a} {b}");
        }
        assert_eq!(read_mask(&path).unwrap(), back.map(|c| c > 0.5));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
