//! Approximate geodesic distances: shortest paths along mesh edges.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

#[derive(PartialEq)]
struct Entry(f64, u32);

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        // Reversed, so the max-heap pops the nearest vertex first.
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Distance from each vertex to the nearest of `sources` along mesh edges
/// (multi-source Dijkstra, Euclidean edge lengths); infinity where no source
/// is reachable. Sources out of range are ignored.
pub fn edge_distances(positions: &[[f32; 3]], triangles: &[[u32; 3]], sources: &[u32]) -> Vec<f32> {
    let n = positions.len();
    let rings = crate::topology::vertex_neighbors(n, triangles);
    let mut distance = vec![f64::INFINITY; n];
    let mut heap = BinaryHeap::new();
    for &s in sources.iter().filter(|&&s| (s as usize) < n) {
        distance[s as usize] = 0.0;
        heap.push(Entry(0.0, s));
    }
    let position = |i: u32| glam::DVec3::from(positions[i as usize].map(f64::from));
    while let Some(Entry(d, v)) = heap.pop() {
        if d > distance[v as usize] {
            continue;
        }
        for &w in &rings[v as usize] {
            let candidate = d + position(v).distance(position(w));
            if candidate < distance[w as usize] {
                distance[w as usize] = candidate;
                heap.push(Entry(candidate, w));
            }
        }
    }
    distance.into_iter().map(|d| d as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::grid;

    #[test]
    fn grid_distances_follow_axis_and_diagonal_edges() {
        let mut mesh = grid(5);
        mesh.positions.push([9.0, 9.0, 9.0]); // unreachable
        let d = edge_distances(&mesh.positions, &mesh.triangles, &[0, 99]);
        assert_eq!(d[0], 0.0);
        assert!((d[5 + 3] - (2.0 + 2f32.sqrt())).abs() < 1e-6);
        assert!((d[24] - 4.0 * 2f32.sqrt()).abs() < 1e-5);
        assert_eq!(d[25], f32::INFINITY);
        // A second source halves the far side.
        let d = edge_distances(&mesh.positions, &mesh.triangles, &[0, 24]);
        assert!((d[4] - 4.0).abs() < 1e-6);
        assert!((d[12] - 2.0 * 2f32.sqrt()).abs() < 1e-5);
    }
}
