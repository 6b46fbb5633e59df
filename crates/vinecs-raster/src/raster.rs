//! The visibility rasterizer: per pixel, the front triangle, its perspective-correct
//! barycentric coordinates and the camera depth.
//!
//! Pipeline: vertices go to camera space (f64); triangles that cross the near plane or
//! leave a wide guard band around the image are clipped there; the rest are snapped to a
//! fixed-point grid of 1/256 pixel, binned into horizontal strips of rows and rasterized in
//! parallel, one strip per task. Edge functions are evaluated exactly in `i64` with a
//! top-left fill rule, so triangles sharing an edge neither leave cracks nor cover a pixel
//! twice. Barycentrics and depth are resolved once per covered pixel after the depth test.

use glam::DVec3;
use rayon::prelude::*;
use vinecs_capture::Camera;
use vinecs_capture::image::{Coverage, Mask};

/// The triangle id of a pixel no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// The default near plane, metres of camera depth.
pub const DEFAULT_NEAR: f64 = 1e-3;

/// Fixed-point fraction bits of snapped vertex coordinates (1/256 pixel, as GPUs use).
const SUBPIXEL_BITS: u32 = 8;
const SUBPIXEL: i64 = 1 << SUBPIXEL_BITS;
const HALF_PIXEL: i64 = SUBPIXEL / 2;
/// Vertices are kept within this many pixels of the image (clipping beyond it), so that
/// snapped coordinates stay below 2^27 units and every edge-function product fits `i64`.
const GUARD_BAND: f64 = (1u64 << 18) as f64;
/// Rows per parallel task: small enough to balance two to sixteen cores, large enough
/// that a typical triangle lands in one or two strips.
const STRIP_ROWS: usize = 16;

/// Options of [`rasterize_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RasterOptions {
    /// Near clipping plane, metres of camera depth (> 0).
    pub near: f64,
    /// Skip triangles whose counter-clockwise (outward) side faces away from the camera.
    pub cull_back_faces: bool,
}

impl Default for RasterOptions {
    fn default() -> Self {
        RasterOptions {
            near: DEFAULT_NEAR,
            cull_back_faces: false,
        }
    }
}

/// Per-pixel visibility of a mesh in one view, row-major, `width × height` entries each.
#[derive(Clone, Debug, PartialEq)]
pub struct Rasterization {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Front triangle per pixel, or [`NO_TRIANGLE`].
    pub triangle: Vec<u32>,
    /// Perspective-correct weights of the front triangle's three corners, in order
    /// (zero where uncovered).
    pub barycentric: Vec<[f32; 3]>,
    /// Camera depth `z` of the front surface (`f32::INFINITY` where uncovered).
    pub depth: Vec<f32>,
}

/// What covers one pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fragment {
    /// Index of the covering triangle.
    pub triangle: u32,
    /// Weights of its corners at the pixel centre.
    pub barycentric: [f32; 3],
    /// Camera depth at the pixel centre.
    pub depth: f32,
}

impl Rasterization {
    /// An empty (all uncovered) rasterization.
    pub fn empty(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Rasterization {
            width,
            height,
            triangle: vec![NO_TRIANGLE; n],
            barycentric: vec![[0.0; 3]; n],
            depth: vec![f32::INFINITY; n],
        }
    }

    /// Buffers of the right size with unspecified (zero) content; `raster_screen`
    /// writes every entry. Zeroed memory comes from the allocator without a fill pass.
    fn zeroed(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Rasterization {
            width,
            height,
            triangle: vec![0; n],
            barycentric: vec![[0.0; 3]; n],
            depth: vec![0.0; n],
        }
    }

    /// The mask of covered pixels.
    pub fn coverage(&self) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            pixels: self.triangle.iter().map(|&t| t != NO_TRIANGLE).collect(),
        }
    }

    /// Number of covered pixels.
    pub fn covered_count(&self) -> usize {
        self.triangle.iter().filter(|&&t| t != NO_TRIANGLE).count()
    }

    /// The fragment at pixel `(x, y)`; `None` when uncovered or outside the image.
    pub fn at(&self, x: u32, y: u32) -> Option<Fragment> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = y as usize * self.width as usize + x as usize;
        let triangle = self.triangle[i];
        (triangle != NO_TRIANGLE).then(|| Fragment {
            triangle,
            barycentric: self.barycentric[i],
            depth: self.depth[i],
        })
    }
}

/// Rasterizes a triangle mesh (world positions, metres) into `camera`'s image with
/// the default options: near plane [`DEFAULT_NEAR`], both windings drawn.
///
/// The camera is used as a pinhole (distortion is removed at import, DESIGN.md §3).
/// Pixel `(x, y)` is sampled at its centre `(x + 0.5, y + 0.5)`; the nearest surface
/// wins, equal depths go to the lower triangle index. Panics if a triangle indexes
/// past `positions`.
pub fn rasterize(camera: &Camera, positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Rasterization {
    rasterize_with(camera, positions, triangles, &RasterOptions::default())
}

/// [`rasterize`] with explicit options.
pub fn rasterize_with(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    options: &RasterOptions,
) -> Rasterization {
    let mut raster = Rasterization::zeroed(camera.width, camera.height);
    rasterize_into(&mut raster, camera, positions, triangles, options);
    raster
}

/// Each pixel's coverage by the mesh, from `samples × samples` sample points spread
/// evenly over it (the mesh rasterized that many times finer): an anti-aliased mask, as
/// a matting step gives. One sample a pixel is [`Rasterization::coverage`].
pub fn coverage(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    samples: u32,
) -> Coverage {
    let s = samples.max(1);
    let (w, h) = (camera.width, camera.height);
    let fine = rasterize(&camera.resized(w * s, h * s), positions, triangles);
    let fw = (w * s) as usize;
    let weight = 1.0 / (s * s) as f32;
    let mut pixels = vec![0f32; w as usize * h as usize];
    for (fy, row) in fine.triangle.chunks_exact(fw).enumerate() {
        let out = &mut pixels[(fy / s as usize) * w as usize..][..w as usize];
        for (fx, &t) in row.iter().enumerate() {
            if t != NO_TRIANGLE {
                out[fx / s as usize] += weight;
            }
        }
    }
    Coverage {
        width: w,
        height: h,
        pixels: pixels.into_iter().map(|c| c.min(1.0)).collect(),
    }
}

/// [`rasterize_with`] into an existing rasterization, reusing its buffers (resized to
/// the camera's image): saves the page faults of fresh allocations in loops.
pub fn rasterize_into(
    raster: &mut Rasterization,
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    options: &RasterOptions,
) {
    let mesh = perspective_setup(camera, positions, triangles, options);
    raster_screen(camera.width, camera.height, &mesh, raster);
}

/// How depth varies over the screen: `1/z` is affine for a pinhole, `z` for an
/// orthographic projection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Projection {
    Perspective,
    Orthographic,
}

/// A vertex in screen space: continuous pixel coordinates, depth, and its weights
/// with respect to the source triangle's corners (not unit vectors after clipping).
#[derive(Clone, Copy, Debug)]
pub(crate) struct ScreenVertex {
    pub uv: [f64; 2],
    pub z: f64,
    pub bary: [f32; 3],
}

/// A triangle ready to rasterize: the data the depth test reads, kept small so
/// the per-strip loops stay in cache.
#[derive(Clone, Debug)]
pub(crate) struct ScreenTri {
    /// Snapped corners, fixed point, oriented so the edge functions are positive inside.
    fixed: [[i32; 2]; 3],
    /// Inclusive pixel bounds, clipped to the image: x0, y0, x1, y1.
    bbox: [i32; 4],
    /// Depth-test key (larger is nearer), affine in pixel indices: value at (x0, y0) and
    /// steps per pixel in x and y.
    key: [f64; 3],
    /// Index of the source triangle.
    source: u32,
    /// Bit i set when edge i (opposite corner i) is a top-left edge: samples exactly on
    /// it are inside, so a sample on a shared edge belongs to exactly one triangle.
    top_left: u8,
}

/// What the resolve pass needs of a triangle, read once per covered pixel.
#[derive(Clone, Debug)]
pub(crate) struct Resolve {
    /// Per corner, the perspective weight `l_i / w_i` as an affine function of the pixel
    /// offset from the box corner: coefficients of dx, dy and the constant.
    weight: [[f64; 3]; 3],
    /// Per-corner depth.
    z: [f64; 3],
    /// How the corners relate to the source triangle's corners.
    corners: Corners,
}

/// The source-triangle weights of a screen triangle's corners: its own corners in order
/// or with the last two swapped (orientation fix), or clipped vertices whose weights
/// live in [`ScreenMesh::clipped`].
#[derive(Clone, Copy, Debug)]
pub(crate) enum Corners {
    Identity,
    Swapped,
    Clipped(u32),
}

/// The exact edge function of edge a→b at point p, all in fixed point.
#[inline]
fn edge(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Round half away from zero without a libm call (baseline x86-64 has no `roundsd`).
#[inline]
fn snap(x: f64) -> i64 {
    let v = x * SUBPIXEL as f64;
    (v + if v >= 0.0 { 0.5 } else { -0.5 }) as i64
}

/// Builds a triangle for the rasterizer; `None` for triangles degenerate after
/// snapping or missing every pixel centre of the image.
pub(crate) fn screen_triangle(
    mut v: [ScreenVertex; 3],
    source: u32,
    width: u32,
    height: u32,
    projection: Projection,
) -> Option<(ScreenTri, Resolve, [[f32; 3]; 3])> {
    let mut fixed = v.map(|p| [snap(p.uv[0]), snap(p.uv[1])]);
    let area = edge(fixed[1], fixed[2], fixed[0]);
    if area == 0 {
        return None;
    }
    let swapped = area < 0;
    if swapped {
        // Both windings are drawn: flip to the orientation the edge tests expect.
        fixed.swap(1, 2);
        v.swap(1, 2);
    }
    let area = area.abs();
    // Pixel x is sampled at x*256 + 128: the first and last samples inside [m0, m1].
    let lo = |m: i64| (m - HALF_PIXEL + SUBPIXEL - 1) >> SUBPIXEL_BITS;
    let hi = |m: i64| (m - HALF_PIXEL) >> SUBPIXEL_BITS;
    let min_x = fixed[0][0].min(fixed[1][0]).min(fixed[2][0]);
    let max_x = fixed[0][0].max(fixed[1][0]).max(fixed[2][0]);
    let min_y = fixed[0][1].min(fixed[1][1]).min(fixed[2][1]);
    let max_y = fixed[0][1].max(fixed[1][1]).max(fixed[2][1]);
    let x0 = lo(min_x).max(0);
    let y0 = lo(min_y).max(0);
    let x1 = hi(max_x).min(width as i64 - 1);
    let y1 = hi(max_y).min(height as i64 - 1);
    if x0 > x1 || y0 > y1 {
        return None;
    }
    let mut top_left = 0u8;
    for i in 0..3 {
        let (a, c) = (fixed[(i + 1) % 3], fixed[(i + 2) % 3]);
        let (dx, dy) = (c[0] - a[0], c[1] - a[1]);
        // y points down: with positive-inside edge functions the top edge runs +x and
        // left edges run -y. Exactly one of an edge and its reverse passes this test.
        if dy < 0 || (dy == 0 && dx > 0) {
            top_left |= 1 << i;
        }
    }
    let (inv_w, keys) = match projection {
        Projection::Perspective => {
            let inv = v.map(|p| 1.0 / p.z);
            (inv, inv)
        }
        Projection::Orthographic => ([1.0; 3], v.map(|p| -p.z)),
    };
    // The key plane is evaluated relative to the box corner, so its value stays exact
    // enough for tiny triangles far from the image origin.
    let origin = [x0 * SUBPIXEL + HALF_PIXEL, y0 * SUBPIXEL + HALF_PIXEL];
    let inv_area = 1.0 / area as f64;
    let mut key = [0.0f64; 3];
    for i in 0..3 {
        let (a, b) = (fixed[(i + 1) % 3], fixed[(i + 2) % 3]);
        let e0 = edge(a, b, origin) as f64;
        let ex = -((b[1] - a[1]) * SUBPIXEL) as f64;
        let ey = ((b[0] - a[0]) * SUBPIXEL) as f64;
        key[0] += keys[i] * e0 * inv_area;
        key[1] += keys[i] * ex * inv_area;
        key[2] += keys[i] * ey * inv_area;
    }
    // Resolve weights from the unsnapped corners: snapping moves vertices by up to
    // 1/512 pixel, which would bias depth on steep triangles. Degenerate before
    // snapping (but not after): use the snapped corners.
    let mut uv = v.map(|p| p.uv);
    let unsnapped = edge_f(uv[1], uv[2], uv[0]);
    let snapped_area = area as f64 / (SUBPIXEL * SUBPIXEL) as f64;
    let unsnapped_usable = unsnapped > 1e-6 * snapped_area; // false for NaN too
    if !unsnapped_usable {
        uv = fixed.map(|p| [p[0] as f64 / SUBPIXEL as f64, p[1] as f64 / SUBPIXEL as f64]);
    }
    let sum = edge_f(uv[1], uv[2], uv[0]);
    let p0 = [x0 as f64 + 0.5, y0 as f64 + 0.5];
    let weight: [[f64; 3]; 3] = std::array::from_fn(|i| {
        let (a, b) = (uv[(i + 1) % 3], uv[(i + 2) % 3]);
        let s = inv_w[i] / sum;
        [-(b[1] - a[1]) * s, (b[0] - a[0]) * s, edge_f(a, b, p0) * s]
    });
    Some((
        ScreenTri {
            fixed: fixed.map(|p| [p[0] as i32, p[1] as i32]),
            bbox: [x0 as i32, y0 as i32, x1 as i32, y1 as i32],
            key,
            source,
            top_left,
        },
        Resolve {
            weight,
            z: v.map(|p| p.z),
            corners: if swapped {
                Corners::Swapped
            } else {
                Corners::Identity
            },
        },
        v.map(|p| p.bary),
    ))
}

/// The edge function in floating point (unsnapped coordinates).
#[inline]
fn edge_f(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// A clip plane in camera space: inside where `normal · c + offset >= 0`.
#[derive(Clone, Copy)]
struct Plane {
    normal: DVec3,
    offset: f64,
}

impl Plane {
    fn distance(&self, c: DVec3) -> f64 {
        self.normal.dot(c) + self.offset
    }
}

/// The near plane and the four guard-band planes `u >= -G`, `u <= W + G`, etc.
fn clip_planes(camera: &Camera, near: f64) -> [Plane; 5] {
    let (w, h, g) = (camera.width as f64, camera.height as f64, GUARD_BAND);
    let plane = |x: f64, y: f64, z: f64| Plane {
        normal: DVec3::new(x, y, z),
        offset: 0.0,
    };
    [
        Plane {
            normal: DVec3::Z,
            offset: -near,
        },
        plane(camera.fx, 0.0, camera.cx + g),
        plane(-camera.fx, 0.0, w + g - camera.cx),
        plane(0.0, camera.fy, camera.cy + g),
        plane(0.0, -camera.fy, h + g - camera.cy),
    ]
}

/// A polygon vertex during clipping: camera-space point and source weights.
#[derive(Clone, Copy)]
struct ClipVertex {
    c: DVec3,
    bary: [f64; 3],
}

/// Orders two clip vertices by their coordinates, so the intersection of a shared edge
/// with a plane is computed from the same endpoint by both triangles: bit-identical
/// clipped vertices keep shared edges crack-free.
fn canonical(a: ClipVertex, b: ClipVertex) -> (ClipVertex, ClipVertex) {
    let key = |v: &ClipVertex| [v.c.x, v.c.y, v.c.z];
    let (ka, kb) = (key(&a), key(&b));
    let less = ka
        .iter()
        .zip(kb.iter())
        .map(|(x, y)| x.total_cmp(y))
        .find(|o| o.is_ne())
        .is_some_and(|o| o.is_lt());
    if less { (a, b) } else { (b, a) }
}

/// Sutherland–Hodgman clipping of a convex polygon against one plane.
fn clip_polygon(polygon: &[ClipVertex], plane: &Plane) -> Vec<ClipVertex> {
    let mut out = Vec::with_capacity(polygon.len() + 1);
    for i in 0..polygon.len() {
        let p = polygon[i];
        let q = polygon[(i + 1) % polygon.len()];
        let (dp, dq) = (plane.distance(p.c), plane.distance(q.c));
        if dp >= 0.0 {
            out.push(p);
        }
        if (dp >= 0.0) != (dq >= 0.0) {
            let (a, b) = canonical(p, q);
            let (da, db) = (plane.distance(a.c), plane.distance(b.c));
            let t = da / (da - db);
            out.push(ClipVertex {
                c: a.c + (b.c - a.c) * t,
                bary: std::array::from_fn(|k| a.bary[k] + (b.bary[k] - a.bary[k]) * t),
            });
        }
    }
    out
}

fn project(camera: &Camera, c: DVec3) -> [f64; 2] {
    [
        camera.fx * c.x / c.z + camera.cx,
        camera.fy * c.y / c.z + camera.cy,
    ]
}

/// Camera-space transform, culling, clipping and snapping of a mesh for a pinhole view.
fn perspective_setup(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    options: &RasterOptions,
) -> ScreenMesh {
    let planes = clip_planes(camera, options.near);
    let (width, height) = (camera.width, camera.height);
    // Camera-space position, projection, and whether all clip planes keep the vertex.
    let verts: Vec<(DVec3, [f64; 2], bool)> = positions
        .par_iter()
        .with_min_len(1024)
        .map(|p| {
            let c = camera.world_to_camera(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            let inside = planes.iter().all(|pl| pl.distance(c) >= 0.0);
            let uv = if inside { project(camera, c) } else { [0.0; 2] };
            (c, uv, inside)
        })
        .collect();
    let facing_kept = |tri: &[u32; 3]| {
        if !options.cull_back_faces {
            return true;
        }
        let [a, b, c] = tri.map(|i| verts[i as usize].0);
        // Counter-clockwise triangles face outward; front when the normal points at the
        // camera centre (the camera-space origin).
        (b - a).cross(c - a).dot(a) < 0.0
    };
    const UNIT: [[f32; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    // Fast path: triangles entirely inside the clip volume (almost all of them), in
    // chunks so each task writes its own arrays once; chunk order keeps the result
    // independent of the thread count.
    let parts: Vec<(ScreenMesh, Vec<u32>)> = triangles
        .par_chunks(2048)
        .enumerate()
        .map(|(chunk, tris)| {
            let mut part = ScreenMesh::with_capacity(tris.len());
            let mut clipped = Vec::new();
            for (k, tri) in tris.iter().enumerate() {
                let t = (chunk * 2048 + k) as u32;
                if !facing_kept(tri) {
                    continue;
                }
                let vs = tri.map(|i| verts[i as usize]);
                if !(vs[0].2 && vs[1].2 && vs[2].2) {
                    if !all_outside_one_plane(&planes, &vs) {
                        clipped.push(t);
                    }
                    continue;
                }
                let sv: [ScreenVertex; 3] = std::array::from_fn(|k| ScreenVertex {
                    uv: vs[k].1,
                    z: vs[k].0.z,
                    bary: UNIT[k],
                });
                if let Some(st) = screen_triangle(sv, t, width, height, Projection::Perspective) {
                    part.push(st, true);
                }
            }
            (part, clipped)
        })
        .collect();
    let total = parts.iter().map(|p| p.0.hot.len()).sum();
    let mut out = ScreenMesh::with_capacity(total);
    let mut clipped = Vec::new();
    for (part, c) in parts {
        // Fast-path triangles have no clipped corners, so `part.clipped` is empty.
        out.hot.extend(part.hot);
        out.cold.extend(part.cold);
        clipped.extend(c);
    }
    // Slow path: clip in camera space, then fan-triangulate the convex remainder.
    for t in clipped {
        let tri = triangles[t as usize];
        let mut poly: Vec<ClipVertex> = (0..3)
            .map(|k| ClipVertex {
                c: verts[tri[k] as usize].0,
                bary: std::array::from_fn(|j| (j == k) as u8 as f64),
            })
            .collect();
        for plane in &planes {
            if poly.len() < 3 {
                break;
            }
            poly = clip_polygon(&poly, plane);
        }
        if poly.len() < 3 {
            continue;
        }
        let sv: Vec<ScreenVertex> = poly
            .iter()
            .map(|p| ScreenVertex {
                uv: project(camera, p.c),
                z: p.c.z,
                bary: p.bary.map(|b| b as f32),
            })
            .collect();
        for k in 1..sv.len() - 1 {
            if let Some(st) = screen_triangle(
                [sv[0], sv[k], sv[k + 1]],
                t,
                width,
                height,
                Projection::Perspective,
            ) {
                out.push(st, false);
            }
        }
    }
    out
}

/// Triangles ready to rasterize, in two parallel arrays (hot: depth test, cold: resolve).
#[derive(Default)]
pub(crate) struct ScreenMesh {
    pub hot: Vec<ScreenTri>,
    pub cold: Vec<Resolve>,
    /// Per-corner source weights of clipped triangles.
    pub clipped: Vec<[[f32; 3]; 3]>,
}

impl ScreenMesh {
    pub fn with_capacity(n: usize) -> Self {
        ScreenMesh {
            hot: Vec::with_capacity(n),
            cold: Vec::with_capacity(n),
            clipped: Vec::new(),
        }
    }

    /// Adds a triangle; `unit_corners` says its corners are the source triangle's own
    /// (possibly swapped), else their weights are kept in `clipped`.
    pub fn push(
        &mut self,
        (hot, mut cold, bary): (ScreenTri, Resolve, [[f32; 3]; 3]),
        unit_corners: bool,
    ) {
        if !unit_corners {
            cold.corners = Corners::Clipped(self.clipped.len() as u32);
            self.clipped.push(bary);
        }
        self.hot.push(hot);
        self.cold.push(cold);
    }
}

fn all_outside_one_plane(planes: &[Plane; 5], vs: &[(DVec3, [f64; 2], bool); 3]) -> bool {
    planes
        .iter()
        .any(|pl| vs.iter().all(|v| pl.distance(v.0) < 0.0))
}

/// Bins screen triangles into strips of rows, rasterizes each strip in parallel and
/// resolves the front fragment of every covered pixel.
pub(crate) fn raster_screen(
    width: u32,
    height: u32,
    mesh: &ScreenMesh,
    raster: &mut Rasterization,
) {
    let (w, h) = (width as usize, height as usize);
    raster.width = width;
    raster.height = height;
    raster.triangle.resize(w * h, NO_TRIANGLE);
    raster.barycentric.resize(w * h, [0.0; 3]);
    raster.depth.resize(w * h, f32::INFINITY);
    let tris = &mesh.hot;
    if w == 0 || h == 0 {
        return;
    }
    let strips = h.div_ceil(STRIP_ROWS);
    // Compressed bins: counts, prefix sums, fill. Triangle order within a bin is the
    // setup order, but the result does not depend on it (ties go to the lower index).
    let mut start = vec![0u32; strips + 1];
    for t in tris {
        let (s0, s1) = (
            t.bbox[1] as usize / STRIP_ROWS,
            t.bbox[3] as usize / STRIP_ROWS,
        );
        for s in s0..=s1 {
            start[s + 1] += 1;
        }
    }
    for s in 0..strips {
        start[s + 1] += start[s];
    }
    let mut fill = start.clone();
    let mut bins = vec![0u32; start[strips] as usize];
    for (i, t) in tris.iter().enumerate() {
        let (s0, s1) = (
            t.bbox[1] as usize / STRIP_ROWS,
            t.bbox[3] as usize / STRIP_ROWS,
        );
        for f in &mut fill[s0..=s1] {
            bins[*f as usize] = i as u32;
            *f += 1;
        }
    }
    let chunk = STRIP_ROWS * w;
    raster
        .triangle
        .par_chunks_mut(chunk)
        .zip(raster.barycentric.par_chunks_mut(chunk))
        .zip(raster.depth.par_chunks_mut(chunk))
        .enumerate()
        .for_each(|(s, ((ids, bary), depth))| {
            let bin = &bins[start[s] as usize..start[s + 1] as usize];
            let y_begin = (s * STRIP_ROWS) as i32;
            let y_end = y_begin + (ids.len() / w) as i32;
            // During the depth test `depth` holds the key (larger is nearer) and `ids`
            // the screen-triangle index; both are resolved in place afterwards.
            ids.fill(NO_TRIANGLE);
            depth.fill(f32::NEG_INFINITY);
            for &i in bin {
                raster_triangle(&tris[i as usize], i, tris, w, y_begin, y_end, ids, depth);
            }
            resolve_strip(mesh, w, y_begin, ids, bary, depth);
        });
}

/// Depth-tests every sample of one triangle inside rows `[y_begin, y_end)`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn raster_triangle(
    t: &ScreenTri,
    index: u32,
    tris: &[ScreenTri],
    w: usize,
    y_begin: i32,
    y_end: i32,
    ids: &mut [u32],
    keys: &mut [f32],
) {
    let [x0, by0, x1, by1] = t.bbox;
    let y0 = by0.max(y_begin);
    let y1 = by1.min(y_end - 1);
    if y0 > y1 {
        return;
    }
    // E_i(p) = a_i px + b_i py + c_i for the edge opposite corner i, less one off
    // top-left edges so that `>= 0` means inside.
    let mut a = [0i64; 3];
    let mut b = [0i64; 3];
    let mut c = [0i64; 3];
    for i in 0..3 {
        let (p, q) = (t.fixed[(i + 1) % 3], t.fixed[(i + 2) % 3]);
        let (p, q) = ([p[0] as i64, p[1] as i64], [q[0] as i64, q[1] as i64]);
        a[i] = -(q[1] - p[1]);
        b[i] = q[0] - p[0];
        let bias = if t.top_left & (1 << i) != 0 { 0 } else { -1 };
        c[i] = -(a[i] * p[0] + b[i] * p[1]) + bias;
    }
    let step = [a[0] * SUBPIXEL, a[1] * SUBPIXEL, a[2] * SUBPIXEL];
    let px0 = x0 as i64 * SUBPIXEL + HALF_PIXEL;
    let source = t.source;
    for y in y0..=y1 {
        let py = y as i64 * SUBPIXEL + HALF_PIXEL;
        let mut e0 = a[0] * px0 + b[0] * py + c[0];
        let mut e1 = a[1] * px0 + b[1] * py + c[1];
        let mut e2 = a[2] * px0 + b[2] * py + c[2];
        let key_row = t.key[0] + t.key[2] * (y - by0) as f64;
        let row = (y - y_begin) as usize * w;
        let mut entered = false;
        for x in x0..=x1 {
            if (e0 | e1 | e2) >= 0 {
                entered = true;
                let k = (key_row + t.key[1] * (x - x0) as f64) as f32;
                let j = row + x as usize;
                let cur = keys[j];
                if k > cur || (k == cur && source < tris[ids[j] as usize].source) {
                    keys[j] = k;
                    ids[j] = index;
                }
            } else if entered {
                // Triangles are convex: once a row's span is left it does not resume.
                break;
            }
            e0 += step[0];
            e1 += step[1];
            e2 += step[2];
        }
    }
}

/// Turns per-pixel screen-triangle indices into source ids, barycentrics and depth.
fn resolve_strip(
    mesh: &ScreenMesh,
    w: usize,
    y_begin: i32,
    ids: &mut [u32],
    bary: &mut [[f32; 3]],
    depth: &mut [f32],
) {
    for (r, ((ids, bary), depth)) in ids
        .chunks_mut(w)
        .zip(bary.chunks_mut(w))
        .zip(depth.chunks_mut(w))
        .enumerate()
    {
        let y = y_begin + r as i32;
        for x in 0..w {
            let id = ids[x];
            if id == NO_TRIANGLE {
                depth[x] = f32::INFINITY;
                bary[x] = [0.0; 3];
                continue;
            }
            let (hot, res) = (&mesh.hot[id as usize], &mesh.cold[id as usize]);
            let dx = (x as i32 - hot.bbox[0]) as f64;
            let dy = (y - hot.bbox[1]) as f64;
            // Perspective-correct weights l_i / w_i, clamped to the triangle (the sample
            // is inside the snapped triangle, possibly a hair outside the unsnapped one).
            let c = &res.weight;
            let mut wt = [
                (c[0][0] * dx + c[0][1] * dy + c[0][2]).max(0.0),
                (c[1][0] * dx + c[1][1] * dy + c[1][2]).max(0.0),
                (c[2][0] * dx + c[2][1] * dy + c[2][2]).max(0.0),
            ];
            let sum = wt[0] + wt[1] + wt[2];
            if sum > 0.0 {
                let inv = 1.0 / sum;
                wt = wt.map(|v| v * inv);
            } else {
                wt = [1.0 / 3.0; 3];
            }
            let z = wt[0] * res.z[0] + wt[1] * res.z[1] + wt[2] * res.z[2];
            ids[x] = hot.source;
            depth[x] = z as f32;
            bary[x] = match res.corners {
                Corners::Identity => wt.map(|v| v as f32),
                Corners::Swapped => [wt[0] as f32, wt[2] as f32, wt[1] as f32],
                Corners::Clipped(m) => {
                    let m = &mesh.clipped[m as usize];
                    std::array::from_fn(|k| {
                        (wt[0] * m[0][k] as f64 + wt[1] * m[1][k] as f64 + wt[2] * m[2][k] as f64)
                            as f32
                    })
                }
            };
        }
    }
}
