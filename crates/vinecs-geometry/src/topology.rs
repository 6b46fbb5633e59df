//! Connectivity: vertex one-rings, the undirected edge graph with each edge's
//! triangles, and a report of what keeps a mesh from being a closed manifold.

use crate::Mesh;

/// The sorted, deduplicated neighbours of each vertex (its one-ring) over the
/// triangles' edges. Indices at or beyond `vertex_count` are ignored.
pub fn vertex_neighbors(vertex_count: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut rings = vec![Vec::new(); vertex_count];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a == b || a as usize >= vertex_count || b as usize >= vertex_count {
                continue;
            }
            rings[a as usize].push(b);
            rings[b as usize].push(a);
        }
    }
    for ring in &mut rings {
        ring.sort_unstable();
        ring.dedup();
    }
    rings
}

/// The triangles incident to each vertex, in increasing order.
pub fn vertex_triangles(vertex_count: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut lists = vec![Vec::new(); vertex_count];
    for (t, tri) in triangles.iter().enumerate() {
        for (k, &v) in tri.iter().enumerate() {
            // A corner repeated within a degenerate triangle is listed once.
            if tri[..k].contains(&v) {
                continue;
            }
            if let Some(list) = lists.get_mut(v as usize) {
                list.push(t as u32);
            }
        }
    }
    lists
}

/// Undirected edges (`[low, high]`, sorted) with the triangles that use each.
#[derive(Clone, Debug, Default)]
pub struct EdgeGraph {
    /// Every distinct edge, `low < high`, sorted lexicographically.
    pub edges: Vec<[u32; 2]>,
    /// Triangles of edge `e` are `edge_triangles[offsets[e]..offsets[e + 1]]`.
    offsets: Vec<usize>,
    edge_triangles: Vec<u32>,
}

impl EdgeGraph {
    /// Builds the edge graph; edges of repeated corners (`a == b`) are skipped.
    pub fn new(triangles: &[[u32; 3]]) -> Self {
        let mut corner_edges: Vec<([u32; 2], u32)> = Vec::with_capacity(3 * triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if a != b {
                    corner_edges.push(([a.min(b), a.max(b)], t as u32));
                }
            }
        }
        corner_edges.sort_unstable();
        let mut graph = EdgeGraph {
            edges: Vec::new(),
            offsets: vec![0],
            edge_triangles: Vec::with_capacity(corner_edges.len()),
        };
        for (i, &(edge, t)) in corner_edges.iter().enumerate() {
            if i > 0 && corner_edges[i - 1].0 != edge {
                graph.offsets.push(graph.edge_triangles.len());
            }
            if i == 0 || corner_edges[i - 1].0 != edge {
                graph.edges.push(edge);
            }
            graph.edge_triangles.push(t);
        }
        if !graph.edges.is_empty() {
            graph.offsets.push(graph.edge_triangles.len());
        }
        graph
    }

    /// Number of distinct edges.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// True when there are no edges.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// The triangles using edge `e` (a triangle using it twice is listed twice).
    pub fn triangles_of(&self, e: usize) -> &[u32] {
        &self.edge_triangles[self.offsets[e]..self.offsets[e + 1]]
    }

    /// The index of edge `{a, b}`, if present.
    pub fn find(&self, a: u32, b: u32) -> Option<usize> {
        self.edges.binary_search(&[a.min(b), a.max(b)]).ok()
    }
}

/// Union-find with path halving, over `n` items.
struct DisjointSets(Vec<u32>);

impl DisjointSets {
    fn new(n: usize) -> Self {
        DisjointSets((0..n as u32).collect())
    }
    fn root(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            let parent = self.0[self.0[i as usize] as usize];
            self.0[i as usize] = parent;
            i = parent;
        }
        i
    }
    fn join(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.root(a), self.root(b));
        if ra != rb {
            self.0[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// The number of connected components and a label per triangle (0, 1, ...,
/// numbered by first appearance; `u32::MAX` for an out-of-range triangle).
/// Triangles sharing only a vertex count as connected, as the vertex graph does.
pub fn triangle_components(vertex_count: usize, triangles: &[[u32; 3]]) -> (usize, Vec<u32>) {
    let mut sets = DisjointSets::new(vertex_count);
    let valid = |t: &[u32; 3]| t.iter().all(|&i| (i as usize) < vertex_count);
    for t in triangles.iter().filter(|t| valid(t)) {
        sets.join(t[0], t[1]);
        sets.join(t[0], t[2]);
    }
    let mut label_of_root = vec![u32::MAX; vertex_count];
    let mut count = 0u32;
    let labels = triangles
        .iter()
        .map(|t| {
            if !valid(t) {
                return u32::MAX;
            }
            let root = sets.root(t[0]) as usize;
            if label_of_root[root] == u32::MAX {
                label_of_root[root] = count;
                count += 1;
            }
            label_of_root[root]
        })
        .collect();
    (count as usize, labels)
}

/// What stands between a mesh and a closed 2-manifold, counted.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MeshTopology {
    /// Edges used by exactly one triangle.
    pub boundary_edges: usize,
    /// Connected chains of boundary edges: the holes.
    pub boundary_loops: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Vertices whose incident triangles do not form one fan (disc or half-disc).
    pub non_manifold_vertices: usize,
    /// Connected components of the triangles.
    pub components: usize,
    /// Triangles that repeat a vertex index.
    pub degenerate_triangles: usize,
    /// Triangles with the same three vertices as an earlier one, in any order.
    pub duplicate_triangles: usize,
    /// Triangles whose area is zero (collinear corners), repeated indices excluded.
    pub zero_area_triangles: usize,
    /// Vertices that no triangle uses.
    pub unreferenced_vertices: usize,
    /// Triangles referring to a vertex index beyond the vertex list.
    pub out_of_range_triangles: usize,
}

impl MeshTopology {
    /// Analyses the connectivity (and, for zero areas, the geometry) of `mesh`.
    pub fn of(mesh: &Mesh) -> Self {
        let n = mesh.positions.len();
        let valid: Vec<[u32; 3]> = mesh
            .triangles
            .iter()
            .copied()
            .filter(|t| t.iter().all(|&i| (i as usize) < n))
            .collect();
        let mut report = MeshTopology {
            out_of_range_triangles: mesh.triangles.len() - valid.len(),
            ..Default::default()
        };
        report.degenerate_triangles = valid
            .iter()
            .filter(|t| t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
            .count();
        let areas = crate::normals::triangle_areas(&mesh.positions, &valid);
        report.zero_area_triangles = valid
            .iter()
            .zip(&areas)
            .filter(|(t, a)| **a == 0.0 && t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .count();
        let mut sorted: Vec<[u32; 3]> = valid
            .iter()
            .map(|t| {
                let mut s = *t;
                s.sort_unstable();
                s
            })
            .collect();
        sorted.sort_unstable();
        report.duplicate_triangles = sorted.windows(2).filter(|w| w[0] == w[1]).count();

        let graph = EdgeGraph::new(&valid);
        let mut boundary_sets = DisjointSets::new(n);
        let mut boundary_vertices = Vec::new();
        for e in 0..graph.len() {
            match graph.triangles_of(e).len() {
                1 => {
                    report.boundary_edges += 1;
                    let [a, b] = graph.edges[e];
                    boundary_sets.join(a, b);
                    boundary_vertices.extend([a, b]);
                }
                2 => {}
                _ => report.non_manifold_edges += 1,
            }
        }
        let mut roots: Vec<u32> = boundary_vertices
            .iter()
            .map(|&v| boundary_sets.root(v))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        report.boundary_loops = roots.len();

        report.components = triangle_components(n, &valid).0;
        let incident = vertex_triangles(n, &valid);
        report.unreferenced_vertices = incident.iter().filter(|l| l.is_empty()).count();
        report.non_manifold_vertices = (0..n)
            .filter(|&v| fan_count(v as u32, &incident[v], &valid) > 1)
            .count();
        report
    }

    /// True for a closed 2-manifold: no boundary, no non-manifold edge or vertex,
    /// no degenerate, duplicate or dangling triangle.
    pub fn is_closed_manifold(&self) -> bool {
        self.boundary_edges == 0
            && self.non_manifold_edges == 0
            && self.non_manifold_vertices == 0
            && self.degenerate_triangles == 0
            && self.duplicate_triangles == 0
            && self.out_of_range_triangles == 0
    }

    /// A human sentence listing the problems, e.g. "3 holes (boundary loops),
    /// 2 non-manifold edges, 4 components"; "no problems" when there are none.
    pub fn describe_problems(&self) -> String {
        let mut parts = Vec::new();
        let mut add = |count: usize, one: &str, many: &str| {
            if count > 0 {
                parts.push(format!("{count} {}", if count == 1 { one } else { many }));
            }
        };
        add(
            self.boundary_loops,
            "hole (boundary loop)",
            "holes (boundary loops)",
        );
        add(
            self.non_manifold_edges,
            "non-manifold edge",
            "non-manifold edges",
        );
        add(
            self.non_manifold_vertices,
            "non-manifold vertex",
            "non-manifold vertices",
        );
        add(
            self.degenerate_triangles,
            "degenerate triangle (repeated vertex)",
            "degenerate triangles (repeated vertex)",
        );
        add(
            self.duplicate_triangles,
            "duplicate triangle",
            "duplicate triangles",
        );
        add(
            self.zero_area_triangles,
            "zero-area triangle",
            "zero-area triangles",
        );
        add(
            self.out_of_range_triangles,
            "triangle with an out-of-range index",
            "triangles with out-of-range indices",
        );
        add(
            self.unreferenced_vertices,
            "unused vertex",
            "unused vertices",
        );
        if self.components > 1 {
            parts.push(format!("{} components", self.components));
        }
        if parts.is_empty() {
            "no problems".into()
        } else {
            parts.join(", ")
        }
    }
}

/// Number of fans around `v`: groups of its triangles connected through edges at `v`.
fn fan_count(v: u32, incident: &[u32], triangles: &[[u32; 3]]) -> usize {
    if incident.len() <= 1 {
        return incident.len();
    }
    // (other endpoint of an edge at v, local triangle index)
    let mut spokes: Vec<(u32, u32)> = Vec::with_capacity(2 * incident.len());
    for (local, &t) in incident.iter().enumerate() {
        for &w in &triangles[t as usize] {
            if w != v {
                spokes.push((w, local as u32));
            }
        }
    }
    spokes.sort_unstable();
    let mut sets = DisjointSets::new(incident.len());
    for pair in spokes.windows(2) {
        if pair[0].0 == pair[1].0 {
            sets.join(pair[0].1, pair[1].1);
        }
    }
    let mut roots: Vec<u32> = (0..incident.len() as u32).map(|i| sets.root(i)).collect();
    roots.sort_unstable();
    roots.dedup();
    roots.len()
}

impl Mesh {
    /// The topology report of this mesh.
    pub fn topology(&self) -> MeshTopology {
        MeshTopology::of(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::shapes::cube;

    #[test]
    fn cube_is_a_closed_manifold() {
        let topo = cube().topology();
        assert!(topo.is_closed_manifold(), "{}", topo.describe_problems());
        assert_eq!(topo.components, 1);
        assert_eq!(topo.describe_problems(), "no problems");
        let rings = vertex_neighbors(8, &cube().triangles);
        assert!(rings.iter().all(|r| r.len() >= 3));
        assert_eq!(EdgeGraph::new(&cube().triangles).len(), 18);
    }

    #[test]
    fn problems_are_counted_and_described() {
        let mut mesh = cube();
        // Two holes: drop one triangle on each of two opposite faces.
        mesh.triangles.remove(0);
        mesh.triangles.remove(1);
        // A second component, a non-manifold edge (three triangles on one edge),
        // a duplicate and a degenerate triangle.
        let base = mesh.positions.len() as u32;
        mesh.positions.extend([
            [5.0, 0.0, 0.0],
            [6.0, 0.0, 0.0],
            [5.0, 1.0, 0.0],
            [5.0, -1.0, 0.0],
            [5.0, 0.0, 1.0],
        ]);
        mesh.triangles.extend([
            [base, base + 1, base + 2],
            [base, base + 3, base + 1],
            [base, base + 1, base + 4],
            [base + 2, base + 1, base],
            [base, base, base + 1],
        ]);
        let topo = mesh.topology();
        assert_eq!(topo.boundary_loops, 2 + 1);
        assert_eq!(topo.non_manifold_edges, 1);
        assert_eq!(topo.components, 2);
        assert_eq!(topo.duplicate_triangles, 1);
        assert_eq!(topo.degenerate_triangles, 1);
        assert!(!topo.is_closed_manifold());
        let text = topo.describe_problems();
        assert!(text.contains("3 holes (boundary loops)"), "{text}");
        assert!(text.contains("1 non-manifold edge"), "{text}");
        assert!(text.contains("2 components"), "{text}");
    }

    #[test]
    fn two_cubes_touching_at_a_vertex_make_a_non_manifold_vertex() {
        let a = cube();
        let mut mesh = a.clone();
        let offset = mesh.positions.len() as u32;
        // The second cube's vertex 0 is the first cube's vertex 7.
        mesh.positions.extend(
            a.positions
                .iter()
                .map(|p| [p[0] + 1.0, p[1] + 1.0, p[2] + 1.0]),
        );
        mesh.triangles.extend(
            a.triangles
                .iter()
                .map(|t| t.map(|i| if i == 0 { 7 } else { i + offset })),
        );
        let topo = mesh.topology();
        assert_eq!(topo.non_manifold_vertices, 1);
        assert_eq!(topo.non_manifold_edges, 0);
        assert_eq!(topo.boundary_edges, 0);
        assert_eq!(topo.components, 1);
        assert_eq!(topo.unreferenced_vertices, 1);
        assert!(!topo.is_closed_manifold());
    }

    #[test]
    fn components_are_labelled() {
        let (count, labels) = triangle_components(6, &[[0, 1, 2], [3, 4, 5], [2, 1, 0]]);
        assert_eq!(count, 2);
        assert_eq!(labels, vec![0, 1, 0]);
    }
}
