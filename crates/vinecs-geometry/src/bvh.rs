//! A bounding volume hierarchy over triangles: first-hit ray casts, closest
//! points, unsigned and signed distances and inside tests, alone or in batches.
//!
//! The tree is built with a binned surface-area heuristic (16 bins on the
//! longest centroid axis, leaves of at most 4 triangles). Signs come from the
//! **angle-weighted pseudo-normal** (Bærentzen & Aanæs 2005) of the closest
//! feature (face, edge or vertex): exact for closed, consistently oriented
//! manifolds, and cheap (one closest-point query). On open or self-intersecting
//! meshes the sign is only a local "in front of / behind the surface".

use glam::Vec3A;
use rayon::prelude::*;

/// The first triangle a ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Index of the triangle hit (in the caller's triangle list).
    pub triangle: u32,
    /// Ray parameter of the hit: `origin + t * dir`.
    pub t: f32,
    /// Weights of the triangle's corners at the hit point.
    pub barycentric: [f32; 3],
}

/// The point of the surface nearest to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// Index of the triangle holding the point.
    pub triangle: u32,
    /// The nearest surface point.
    pub point: [f32; 3],
    /// Weights of the triangle's corners at that point.
    pub barycentric: [f32; 3],
    /// Euclidean distance from the query to `point`.
    pub distance: f32,
}

/// Which part of a triangle a closest point lies on: decides the pseudo-normal.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Feature {
    Face,
    /// Edge from corner k to corner k + 1.
    Edge(u8),
    Vertex(u8),
}

#[derive(Clone, Copy, Debug)]
struct Node {
    min: Vec3A,
    max: Vec3A,
    /// Leaf: first triangle slot; inner: index of the right child (the left is next).
    first_or_right: u32,
    /// Triangles in a leaf, 0 for an inner node.
    count: u32,
}

#[derive(Clone, Copy, Debug)]
struct Tri {
    a: Vec3A,
    b: Vec3A,
    c: Vec3A,
}

const LEAF_SIZE: usize = 4;
const BINS: usize = 16;
/// Beyond this depth splits fall back to halving, bounding the traversal stack.
const MAX_SAH_DEPTH: usize = 40;
const STACK: usize = 128;

/// A BVH over a triangle mesh, holding its own copy of the geometry.
#[derive(Clone, Debug)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    /// Triangles in leaf order, and their indices in the caller's list.
    tris: Vec<Tri>,
    ids: Vec<u32>,
    triangles: Vec<[u32; 3]>,
    face_normals: Vec<Vec3A>,
    vertex_normals: Vec<Vec3A>,
    /// Per caller triangle, the pseudo-normal of each edge (corner k to k + 1).
    edge_normals: Vec<[Vec3A; 3]>,
}

impl TriangleBvh {
    /// Builds the tree. Triangles with an out-of-range index or a non-finite
    /// corner are left out: no query ever returns them.
    pub fn new(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Self {
        let n = positions.len();
        let corner = |i: u32| Vec3A::from(positions[i as usize]);
        let usable: Vec<u32> = (0..triangles.len() as u32)
            .filter(|&t| {
                let tri = triangles[t as usize];
                tri.iter().all(|&i| {
                    (i as usize) < n && positions[i as usize].iter().all(|c| c.is_finite())
                })
            })
            .collect();
        let mut items: Vec<BuildItem> = usable
            .iter()
            .map(|&t| {
                let [a, b, c] = triangles[t as usize].map(corner);
                let min = a.min(b).min(c);
                let max = a.max(b).max(c);
                BuildItem {
                    id: t,
                    min,
                    max,
                    centroid: (min + max) * 0.5,
                }
            })
            .collect();
        let mut nodes = Vec::with_capacity(2 * items.len() / LEAF_SIZE + 1);
        if !items.is_empty() {
            build(&mut nodes, &mut items, 0, 0);
        }
        let ids: Vec<u32> = items.iter().map(|i| i.id).collect();
        let tris = ids
            .iter()
            .map(|&t| {
                let [a, b, c] = triangles[t as usize].map(corner);
                Tri { a, b, c }
            })
            .collect();

        let mut bvh = TriangleBvh {
            nodes,
            tris,
            ids,
            triangles: triangles.to_vec(),
            face_normals: Vec::new(),
            vertex_normals: Vec::new(),
            edge_normals: Vec::new(),
        };
        bvh.compute_pseudo_normals(positions, &usable);
        bvh
    }

    fn compute_pseudo_normals(&mut self, positions: &[[f32; 3]], usable: &[u32]) {
        let tri_count = self.triangles.len();
        self.face_normals = vec![Vec3A::ZERO; tri_count];
        self.vertex_normals = vec![Vec3A::ZERO; positions.len()];
        self.edge_normals = vec![[Vec3A::ZERO; 3]; tri_count];
        let used: Vec<[u32; 3]> = usable.iter().map(|&t| self.triangles[t as usize]).collect();
        for (&t, tri) in usable.iter().zip(&used) {
            let p = tri.map(|i| Vec3A::from(positions[i as usize]));
            let normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            self.face_normals[t as usize] = normal;
            for k in 0..3 {
                let u = (p[(k + 1) % 3] - p[k]).normalize_or_zero();
                let v = (p[(k + 2) % 3] - p[k]).normalize_or_zero();
                let angle = u.dot(v).clamp(-1.0, 1.0).acos();
                self.vertex_normals[tri[k] as usize] += angle * normal;
            }
        }
        let graph = crate::topology::EdgeGraph::new(&used);
        let mut edge_sum = vec![Vec3A::ZERO; graph.len()];
        for (e, sum) in edge_sum.iter_mut().enumerate() {
            for &local in graph.triangles_of(e) {
                *sum += self.face_normals[usable[local as usize] as usize];
            }
        }
        for (&t, tri) in usable.iter().zip(&used) {
            for k in 0..3 {
                if let Some(e) = graph.find(tri[k], tri[(k + 1) % 3]) {
                    self.edge_normals[t as usize][k] = edge_sum[e];
                }
            }
        }
    }

    /// Number of triangles in the tree.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True when no triangle could be used.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The first hit of the ray `origin + t * dir` with `0 < t <= max_t`, among
    /// triangles for which `filter(triangle)` is true (use `|_| true` for all).
    /// Both sides of a triangle are hit.
    pub fn ray_cast(
        &self,
        origin: [f32; 3],
        dir: [f32; 3],
        max_t: f32,
        filter: impl Fn(u32) -> bool,
    ) -> Option<RayHit> {
        self.trace(origin, dir, max_t, &filter, false)
    }

    /// True when the ray meets any accepted triangle within `(0, max_t]`; faster
    /// than `ray_cast` for visibility, as it stops at the first hit found.
    pub fn occluded(
        &self,
        origin: [f32; 3],
        dir: [f32; 3],
        max_t: f32,
        filter: impl Fn(u32) -> bool,
    ) -> bool {
        self.trace(origin, dir, max_t, &filter, true).is_some()
    }

    fn trace(
        &self,
        origin: [f32; 3],
        dir: [f32; 3],
        max_t: f32,
        filter: &dyn Fn(u32) -> bool,
        any: bool,
    ) -> Option<RayHit> {
        // NaN max_t is refused along with non-positive ones.
        if self.nodes.is_empty() || max_t.is_nan() || max_t <= 0.0 {
            return None;
        }
        let o = Vec3A::from(origin);
        let d = Vec3A::from(dir);
        if !o.is_finite() || !d.is_finite() || d == Vec3A::ZERO {
            return None;
        }
        let inv = d.recip();
        let mut best_t = max_t;
        let mut best: Option<RayHit> = None;
        let mut stack = [0u32; STACK];
        let mut top = 0;
        let mut node = 0u32;
        loop {
            let n = &self.nodes[node as usize];
            if n.count > 0 {
                let first = n.first_or_right as usize;
                for slot in first..first + n.count as usize {
                    let id = self.ids[slot];
                    if let Some((t, u, v)) = intersect(&self.tris[slot], o, d, best_t)
                        && filter(id)
                    {
                        best_t = t;
                        best = Some(RayHit {
                            triangle: id,
                            t,
                            barycentric: [1.0 - u - v, u, v],
                        });
                        if any {
                            return best;
                        }
                    }
                }
            } else {
                let left = node + 1;
                let right = n.first_or_right;
                let tl = slab(&self.nodes[left as usize], o, inv, best_t);
                let tr = slab(&self.nodes[right as usize], o, inv, best_t);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far) = if a <= b { (left, right) } else { (right, left) };
                        stack[top] = far;
                        top += 1;
                        node = near;
                        continue;
                    }
                    (Some(_), None) => {
                        node = left;
                        continue;
                    }
                    (None, Some(_)) => {
                        node = right;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the next subtree that may still hold a nearer hit.
            loop {
                if top == 0 {
                    return best;
                }
                top -= 1;
                node = stack[top];
                if slab(&self.nodes[node as usize], o, inv, best_t).is_some() {
                    break;
                }
            }
        }
    }

    /// The nearest point of the surface to `p`; `None` for an empty tree.
    pub fn closest_point(&self, p: [f32; 3]) -> Option<ClosestPoint> {
        self.nearest(Vec3A::from(p)).map(|n| ClosestPoint {
            triangle: self.ids[n.slot],
            point: n.point.into(),
            barycentric: n.barycentric,
            distance: n.dist2.sqrt(),
        })
    }

    /// Distance from `p` to the surface; infinity for an empty tree.
    pub fn distance(&self, p: [f32; 3]) -> f32 {
        self.nearest(Vec3A::from(p))
            .map_or(f32::INFINITY, |n| n.dist2.sqrt())
    }

    /// Distance from `p` to the surface, negative inside (behind the
    /// angle-weighted pseudo-normal of the closest feature); infinity when empty.
    pub fn signed_distance(&self, p: [f32; 3]) -> f32 {
        let q = Vec3A::from(p);
        let Some(n) = self.nearest(q) else {
            return f32::INFINITY;
        };
        let id = self.ids[n.slot] as usize;
        let tri = self.triangles[id];
        let normal = match snap(n.feature, n.barycentric) {
            Feature::Face => self.face_normals[id],
            Feature::Edge(k) => self.edge_normals[id][k as usize],
            Feature::Vertex(k) => self.vertex_normals[tri[k as usize] as usize],
        };
        let distance = n.dist2.sqrt();
        if (q - n.point).dot(normal) < 0.0 {
            -distance
        } else {
            distance
        }
    }

    /// True when `p` is strictly inside the (closed) surface.
    pub fn contains(&self, p: [f32; 3]) -> bool {
        self.signed_distance(p) < 0.0
    }

    /// `distance` for many points, in parallel.
    pub fn distances(&self, points: &[[f32; 3]]) -> Vec<f32> {
        points
            .par_iter()
            .with_min_len(256)
            .map(|&p| self.distance(p))
            .collect()
    }

    /// `signed_distance` for many points, in parallel.
    pub fn signed_distances(&self, points: &[[f32; 3]]) -> Vec<f32> {
        points
            .par_iter()
            .with_min_len(256)
            .map(|&p| self.signed_distance(p))
            .collect()
    }

    /// `closest_point` for many points, in parallel.
    pub fn closest_points(&self, points: &[[f32; 3]]) -> Vec<Option<ClosestPoint>> {
        points
            .par_iter()
            .with_min_len(256)
            .map(|&p| self.closest_point(p))
            .collect()
    }

    fn nearest(&self, p: Vec3A) -> Option<Nearest> {
        if self.nodes.is_empty() || !p.is_finite() {
            return None;
        }
        let mut best: Option<Nearest> = None;
        let mut best_d2 = f32::INFINITY;
        let mut stack = [(0u32, 0f32); STACK];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let (node, bound) = stack[top];
            if bound >= best_d2 {
                continue;
            }
            let n = &self.nodes[node as usize];
            if n.count > 0 {
                let first = n.first_or_right as usize;
                for slot in first..first + n.count as usize {
                    let (point, barycentric, feature) = closest_on_triangle(&self.tris[slot], p);
                    let d2 = (point - p).length_squared();
                    if d2 < best_d2 {
                        best_d2 = d2;
                        best = Some(Nearest {
                            slot,
                            point,
                            barycentric,
                            feature,
                            dist2: d2,
                        });
                    }
                }
            } else {
                let left = node + 1;
                let right = n.first_or_right;
                let dl = box_distance2(&self.nodes[left as usize], p);
                let dr = box_distance2(&self.nodes[right as usize], p);
                // The nearer child goes on top, so it is searched first.
                let (near, dn, far, df) = if dl <= dr {
                    (left, dl, right, dr)
                } else {
                    (right, dr, left, dl)
                };
                if df < best_d2 {
                    stack[top] = (far, df);
                    top += 1;
                }
                if dn < best_d2 {
                    stack[top] = (near, dn);
                    top += 1;
                }
            }
        }
        best
    }
}

struct Nearest {
    slot: usize,
    point: Vec3A,
    barycentric: [f32; 3],
    feature: Feature,
    dist2: f32,
}

/// Promotes a face or edge point lying (numerically) on an edge or a corner to
/// that feature, so near-ties between neighbouring triangles pick the same
/// pseudo-normal.
fn snap(feature: Feature, b: [f32; 3]) -> Feature {
    const EPS: f32 = 1e-5;
    let small = b.map(|x| x < EPS);
    let count = small.iter().filter(|&&s| s).count();
    match (feature, count) {
        (Feature::Vertex(_), _) => feature,
        (_, 2) => Feature::Vertex(small.iter().position(|&s| !s).unwrap_or(0) as u8),
        (Feature::Face, 1) => {
            // The edge opposite the vanishing corner k runs from k + 1 to k + 2.
            let k = small.iter().position(|&s| s).unwrap_or(0);
            Feature::Edge(((k + 1) % 3) as u8)
        }
        _ => feature,
    }
}

struct BuildItem {
    id: u32,
    min: Vec3A,
    max: Vec3A,
    centroid: Vec3A,
}

fn half_area(min: Vec3A, max: Vec3A) -> f32 {
    let e = (max - min).max(Vec3A::ZERO);
    e.x * e.y + e.y * e.z + e.z * e.x
}

/// Builds the subtree of `items` (whose first triangle slot is `offset`),
/// reordering `items` into leaf order; returns the node index.
fn build(nodes: &mut Vec<Node>, items: &mut [BuildItem], offset: usize, depth: usize) -> u32 {
    let mut min = Vec3A::splat(f32::INFINITY);
    let mut max = Vec3A::splat(f32::NEG_INFINITY);
    let mut cmin = min;
    let mut cmax = max;
    for it in items.iter() {
        min = min.min(it.min);
        max = max.max(it.max);
        cmin = cmin.min(it.centroid);
        cmax = cmax.max(it.centroid);
    }
    let index = nodes.len() as u32;
    nodes.push(Node {
        min,
        max,
        first_or_right: offset as u32,
        count: items.len() as u32,
    });
    if items.len() <= LEAF_SIZE {
        return index;
    }
    let extent = cmax - cmin;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mid = if depth < MAX_SAH_DEPTH && extent[axis] > 0.0 {
        sah_split(items, axis, cmin[axis], extent[axis])
    } else {
        None
    };
    let mid = mid.unwrap_or_else(|| {
        // Halving by centroid order always makes progress, even for equal centroids.
        let half = items.len() / 2;
        items.select_nth_unstable_by(half, |a, b| a.centroid[axis].total_cmp(&b.centroid[axis]));
        half
    });
    let (left, right) = items.split_at_mut(mid);
    build(nodes, left, offset, depth + 1);
    let right_index = build(nodes, right, offset + mid, depth + 1);
    let node = &mut nodes[index as usize];
    node.first_or_right = right_index;
    node.count = 0;
    index
}

/// Partitions `items` at the cheapest of the binned SAH planes; `None` when no
/// plane separates them.
fn sah_split(items: &mut [BuildItem], axis: usize, start: f32, extent: f32) -> Option<usize> {
    #[derive(Clone, Copy)]
    struct Bin {
        min: Vec3A,
        max: Vec3A,
        count: usize,
    }
    let empty = Bin {
        min: Vec3A::splat(f32::INFINITY),
        max: Vec3A::splat(f32::NEG_INFINITY),
        count: 0,
    };
    let mut bins = [empty; BINS];
    let scale = BINS as f32 / extent;
    let bin_of = |c: f32| (((c - start) * scale) as usize).min(BINS - 1);
    for it in items.iter() {
        let b = &mut bins[bin_of(it.centroid[axis])];
        b.min = b.min.min(it.min);
        b.max = b.max.max(it.max);
        b.count += 1;
    }
    // Sweep from the right to get the cost of every right-hand side.
    let mut right_cost = [0.0f32; BINS];
    let mut acc = empty;
    for i in (1..BINS).rev() {
        acc.min = acc.min.min(bins[i].min);
        acc.max = acc.max.max(bins[i].max);
        acc.count += bins[i].count;
        right_cost[i] = if acc.count > 0 {
            half_area(acc.min, acc.max) * acc.count as f32
        } else {
            0.0
        };
    }
    let mut acc = empty;
    let mut best = (f32::INFINITY, 0usize);
    for i in 0..BINS - 1 {
        acc.min = acc.min.min(bins[i].min);
        acc.max = acc.max.max(bins[i].max);
        acc.count += bins[i].count;
        if acc.count == 0 || acc.count == items.len() {
            continue;
        }
        let cost = half_area(acc.min, acc.max) * acc.count as f32 + right_cost[i + 1];
        if cost < best.0 {
            best = (cost, i + 1);
        }
    }
    if !best.0.is_finite() {
        return None;
    }
    // Stable-enough in-place partition by bin.
    let split_bin = best.1;
    let mut i = 0;
    let mut j = items.len();
    while i < j {
        if bin_of(items[i].centroid[axis]) < split_bin {
            i += 1;
        } else {
            j -= 1;
            items.swap(i, j);
        }
    }
    (i > 0 && i < items.len()).then_some(i)
}

/// Entry parameter of the ray into the node's box, if it enters within `max_t`.
#[inline]
fn slab(node: &Node, o: Vec3A, inv: Vec3A, max_t: f32) -> Option<f32> {
    let t0 = (node.min - o) * inv;
    let t1 = (node.max - o) * inv;
    // min/max ignore the NaN of 0 * inf (origin on a slab plane, axis-parallel ray).
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element().min(max_t);
    (near <= far).then_some(near)
}

#[inline]
fn box_distance2(node: &Node, p: Vec3A) -> f32 {
    let d = (node.min - p).max(p - node.max).max(Vec3A::ZERO);
    d.length_squared()
}

/// Möller–Trumbore, two-sided; `(t, u, v)` with `0 < t < max_t`. A small
/// tolerance on the barycentric tests closes the cracks between neighbours.
#[inline]
fn intersect(tri: &Tri, o: Vec3A, d: Vec3A, max_t: f32) -> Option<(f32, f32, f32)> {
    const TOL: f32 = 1e-6;
    let e1 = tri.b - tri.a;
    let e2 = tri.c - tri.a;
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv_det = 1.0 / det;
    let tv = o - tri.a;
    let u = tv.dot(pv) * inv_det;
    if !(-TOL..=1.0 + TOL).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv_det;
    if v < -TOL || u + v > 1.0 + TOL {
        return None;
    }
    let t = e2.dot(qv) * inv_det;
    (t > 0.0 && t < max_t).then_some((t, u, v))
}

/// Ericson's closest point on a triangle (Real-Time Collision Detection 5.1.5),
/// with the Voronoi feature it falls in. Degenerate triangles fall back to
/// their edges.
fn closest_on_triangle(tri: &Tri, p: Vec3A) -> (Vec3A, [f32; 3], Feature) {
    let (a, b, c) = (tri.a, tri.b, tri.c);
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0], Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0], Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 && d1 - d3 > 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, [1.0 - v, v, 0.0], Feature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0], Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 && d2 - d6 > 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, [1.0 - w, 0.0, w], Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    let (e, f) = (d4 - d3, d5 - d6);
    if va <= 0.0 && e >= 0.0 && f >= 0.0 && e + f > 0.0 {
        let w = e / (e + f);
        return (b + (c - b) * w, [0.0, 1.0 - w, w], Feature::Edge(1));
    }
    let sum = va + vb + vc;
    if sum > 0.0 && sum.is_finite() {
        let v = vb / sum;
        let w = vc / sum;
        return (a + ab * v + ac * w, [1.0 - v - w, v, w], Feature::Face);
    }
    degenerate_closest(tri, p)
}

/// Closest point on the three edges, for triangles without a usable plane.
fn degenerate_closest(tri: &Tri, p: Vec3A) -> (Vec3A, [f32; 3], Feature) {
    let corners = [tri.a, tri.b, tri.c];
    let mut best = (
        f32::INFINITY,
        corners[0],
        [1.0, 0.0, 0.0],
        Feature::Vertex(0),
    );
    for k in 0..3 {
        let (s, e) = (corners[k], corners[(k + 1) % 3]);
        let dir = e - s;
        let len2 = dir.length_squared();
        let t = if len2 > 0.0 {
            ((p - s).dot(dir) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = s + dir * t;
        let d2 = (q - p).length_squared();
        if d2 < best.0 {
            let mut bary = [0.0; 3];
            bary[k] = 1.0 - t;
            bary[(k + 1) % 3] += t;
            best = (d2, q, bary, Feature::Edge(k as u8));
        }
    }
    (best.1, best.2, best.3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::SplitMix64;
    use crate::shapes::{cube, icosphere};

    fn brute_closest(bvh: &TriangleBvh, p: Vec3A) -> f32 {
        bvh.tris
            .iter()
            .map(|t| (closest_on_triangle(t, p).0 - p).length())
            .fold(f32::INFINITY, f32::min)
    }

    fn noisy_sphere(seed: u64) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mesh = icosphere(3);
        let mut rng = SplitMix64::new(seed);
        let positions = mesh
            .positions
            .iter()
            .map(|p| {
                let s = 1.0 + 0.1 * (rng.next_f32() - 0.5);
                [p[0] * s, p[1] * s, p[2] * s]
            })
            .collect();
        (positions, mesh.triangles)
    }

    fn random_point(rng: &mut SplitMix64, r: f32) -> [f32; 3] {
        [0; 3].map(|_| r * (2.0 * rng.next_f32() - 1.0))
    }

    #[test]
    fn distances_to_one_triangle_match_analytic_cases() {
        let bvh = TriangleBvh::new(
            &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[[0, 1, 2]],
        );
        // Above the interior.
        let c = bvh.closest_point([0.25, 0.25, 2.0]).unwrap();
        assert_eq!(c.point, [0.25, 0.25, 0.0]);
        assert!((c.distance - 2.0).abs() < 1e-6);
        assert!((c.barycentric[0] - 0.5).abs() < 1e-6);
        // Beside the edge y = 0.
        let c = bvh.closest_point([0.5, -1.0, 1.0]).unwrap();
        assert!((Vec3A::from(c.point) - Vec3A::new(0.5, 0.0, 0.0)).length() < 1e-6);
        assert!((c.distance - 2f32.sqrt()).abs() < 1e-6);
        // Beyond the vertex (1, 0, 0).
        let d = bvh.distance([3.0, -1.0, 0.0]);
        assert!((d - 5f32.sqrt()).abs() < 1e-6);
        // Beside the hypotenuse.
        let d = bvh.distance([1.0, 1.0, 0.0]);
        assert!((d - 0.5f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn unit_cube_distances_and_inside_test() {
        let mesh = cube();
        let bvh = TriangleBvh::new(&mesh.positions, &mesh.triangles);
        let cases: [([f32; 3], f32); 6] = [
            ([0.5, 0.5, 0.5], -0.5),
            ([0.2, 0.5, 0.5], -0.2),
            ([0.9, 0.3, 0.6], -0.1),
            ([1.5, 0.5, 0.5], 0.5),
            ([2.0, 2.0, 0.5], 2f32.sqrt()),
            ([-1.0, -1.0, -1.0], 3f32.sqrt()),
        ];
        for (p, expected) in cases {
            let s = bvh.signed_distance(p);
            assert!((s - expected).abs() < 1e-5, "{p:?}: {s} vs {expected}");
            assert_eq!(bvh.contains(p), expected < 0.0, "{p:?}");
            assert!((bvh.distance(p) - expected.abs()).abs() < 1e-5);
        }
        let mut rng = SplitMix64::new(1);
        for _ in 0..2000 {
            let p = random_point(&mut rng, 1.0).map(|c| c + 0.5);
            let inside = p.iter().all(|&c| c > 0.0 && c < 1.0);
            assert_eq!(bvh.contains(p), inside, "{p:?}");
        }
    }

    #[test]
    fn closest_point_and_sign_agree_with_brute_force_on_a_noisy_sphere() {
        let (positions, triangles) = noisy_sphere(5);
        let bvh = TriangleBvh::new(&positions, &triangles);
        let mut rng = SplitMix64::new(9);
        for _ in 0..1000 {
            let p = random_point(&mut rng, 1.5);
            let c = bvh.closest_point(p).unwrap();
            let brute = brute_closest(&bvh, Vec3A::from(p));
            assert!((c.distance - brute).abs() <= 1e-6 * (1.0 + brute), "{p:?}");
            let tri = triangles[c.triangle as usize].map(|i| Vec3A::from(positions[i as usize]));
            let from_bary =
                tri[0] * c.barycentric[0] + tri[1] * c.barycentric[1] + tri[2] * c.barycentric[2];
            assert!((from_bary - Vec3A::from(c.point)).length() < 1e-5);
            let r = Vec3A::from(p).length();
            // Vertices lie within 0.95..1.05 of the centre; the mesh is star-shaped.
            if !(0.9..=1.1).contains(&r) {
                assert_eq!(bvh.contains(p), r < 0.9, "{p:?}");
            }
        }
        let points: Vec<[f32; 3]> = (0..500).map(|_| random_point(&mut rng, 2.0)).collect();
        let batch = bvh.distances(&points);
        for (p, d) in points.iter().zip(&batch) {
            assert_eq!(*d, bvh.distance(*p));
        }
    }

    #[test]
    fn ray_casts_agree_with_brute_force_and_respect_the_filter() {
        let (positions, triangles) = noisy_sphere(6);
        let bvh = TriangleBvh::new(&positions, &triangles);
        let mut rng = SplitMix64::new(10);
        let mut hits = 0;
        for i in 0..1000 {
            let o = random_point(&mut rng, 2.0);
            let d = random_point(&mut rng, 1.0);
            let max_t = if i % 2 == 0 { f32::INFINITY } else { 1.5 };
            let brute = (0..bvh.tris.len())
                .filter_map(|s| {
                    intersect(&bvh.tris[s], o.into(), d.into(), max_t).map(|h| (h.0, s))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let hit = bvh.ray_cast(o, d, max_t, |_| true);
            match (hit, brute) {
                (None, None) => {}
                (Some(h), Some((t, _))) => {
                    hits += 1;
                    assert!((h.t - t).abs() <= 1e-6 * t.max(1.0), "ray {i}");
                    assert!(bvh.occluded(o, d, max_t, |_| true));
                    // Ignoring the first triangle hit finds something strictly farther (or nothing).
                    let first = h.triangle;
                    if let Some(next) = bvh.ray_cast(o, d, max_t, |t| t != first) {
                        assert!(next.t >= h.t);
                        assert_ne!(next.triangle, first);
                    }
                }
                other => panic!("ray {i}: {other:?}"),
            }
        }
        assert!(hits > 100, "{hits}");
        // Rays aimed exactly at vertices and edge midpoints do not slip through the cracks.
        for tri in &triangles {
            for k in 0..3 {
                let a = Vec3A::from(positions[tri[k] as usize]);
                let b = Vec3A::from(positions[tri[(k + 1) % 3] as usize]);
                for target in [a, (a + b) * 0.5] {
                    let hit = bvh.ray_cast([0.0; 3], target.into(), 2.0, |_| true);
                    assert!(hit.is_some_and(|h| (h.t - 1.0).abs() < 1e-3), "{target}");
                }
            }
        }
        // From the centre every direction hits the sphere once, at about radius 1.
        let h = bvh
            .ray_cast([0.0; 3], [0.0, 0.0, 1.0], f32::INFINITY, |_| true)
            .unwrap();
        assert!((h.t - 1.0).abs() < 0.06);
        assert!(
            bvh.ray_cast([0.0; 3], [0.0, 0.0, 1.0], 0.5, |_| true)
                .is_none()
        );
        assert!(
            bvh.ray_cast([0.0; 3], [0.0, 0.0, 1.0], 5.0, |_| false)
                .is_none()
        );
    }

    #[test]
    fn bad_triangles_are_skipped_and_empty_trees_answer() {
        let bvh = TriangleBvh::new(&[[0.0; 3], [f32::NAN, 0.0, 0.0]], &[[0, 1, 5], [0, 1, 0]]);
        assert!(bvh.is_empty());
        assert_eq!(bvh.distance([1.0, 2.0, 3.0]), f32::INFINITY);
        assert!(bvh.closest_point([0.0; 3]).is_none());
        assert!(
            bvh.ray_cast([0.0; 3], [1.0, 0.0, 0.0], 1.0, |_| true)
                .is_none()
        );
        assert!(!bvh.contains([0.0; 3]));
        // A degenerate (collinear) triangle still answers distances.
        let bvh = TriangleBvh::new(&[[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], &[[0, 1, 2]]);
        assert!((bvh.distance([1.0, 1.0, 0.0]) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn queries_near_a_ten_thousand_triangle_surface_with_holes_match_brute_force() {
        // 10240 triangles: every other triangle of a 20480-triangle sphere, so
        // the surface has holes and queries cannot shortcut through symmetry.
        // (Speed is `vinecs bench`'s business; this checks the answers.)
        let mesh = icosphere(5);
        let half: Vec<[u32; 3]> = mesh.triangles.iter().step_by(2).copied().collect();
        let bvh = TriangleBvh::new(&mesh.positions, &half);
        assert_eq!(bvh.len(), half.len());
        let mut rng = SplitMix64::new(2);
        // Points within 10% of the radius of the surface, as evaluation queries are,
        // and some near the centre, equidistant to everything (the slow worst case).
        let points: Vec<[f32; 3]> = (0..3000)
            .map(|i| {
                let p = Vec3A::from(random_point(&mut rng, 1.0)).normalize_or(Vec3A::X);
                let r = if i % 10 == 0 {
                    0.05 * rng.next_f32()
                } else {
                    0.9 + 0.2 * rng.next_f32()
                };
                (p * r).into()
            })
            .collect();
        let d = bvh.distances(&points);
        let closest = bvh.closest_points(&points);
        for (i, p) in points.iter().enumerate() {
            let q = Vec3A::from(*p);
            // Brute force over the caller's triangles, straight from the positions.
            let brute = half
                .iter()
                .map(|t| {
                    let tri = Tri {
                        a: Vec3A::from(mesh.positions[t[0] as usize]),
                        b: Vec3A::from(mesh.positions[t[1] as usize]),
                        c: Vec3A::from(mesh.positions[t[2] as usize]),
                    };
                    (closest_on_triangle(&tri, q).0 - q).length()
                })
                .fold(f32::INFINITY, f32::min);
            assert!(
                (d[i] - brute).abs() <= 1e-6 * (1.0 + brute),
                "{p:?}: {} vs {brute}",
                d[i]
            );
            let c = closest[i].unwrap();
            assert_eq!(c.distance, d[i]);
            // The named triangle (in the caller's numbering) holds the closest point.
            let t = half[c.triangle as usize].map(|k| Vec3A::from(mesh.positions[k as usize]));
            let on = t[0] * c.barycentric[0] + t[1] * c.barycentric[1] + t[2] * c.barycentric[2];
            assert!((on - Vec3A::from(c.point)).length() < 1e-5, "{p:?}");
            assert!(
                ((Vec3A::from(c.point) - q).length() - brute).abs() <= 1e-5,
                "{p:?}"
            );
        }
    }
}
