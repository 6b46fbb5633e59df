//! Tests on the real DynaCap character (`ddc`) and fuzzing of every reader.

use proptest::prelude::*;
use std::path::{Path, PathBuf};
use vinecs_geometry::{
    Mesh, PlyFormat, TriangleBvh, decimate, parse_obj, parse_ply, read_obj, sample_surface,
    write_obj, write_ply,
};

/// The shared test data folder holding `ddc/`; `None` after a visible skip
/// (`vinecs_testkit::shared_data`, a failure under CI) when it is missing.
fn test_data() -> Option<PathBuf> {
    vinecs_testkit::shared_data("ddc/ddc.obj")?;
    Some(vinecs_testkit::shared_data_root())
}

fn ddc() -> Option<(PathBuf, Mesh)> {
    let dir = test_data()?;
    let path = dir.join("ddc/ddc.obj");
    let mesh = read_obj(&path).unwrap();
    Some((dir, mesh))
}

#[test]
fn ddc_obj_reads_whole() {
    let Some((dir, mesh)) = ddc() else { return };
    assert_eq!(mesh.vertex_count(), 5514);
    assert_eq!(mesh.triangle_count(), 11024);
    mesh.validate().unwrap();
    let colors = mesh.colors.as_ref().unwrap();
    assert!(colors.iter().flatten().all(|c| (0.0..=1.0).contains(c)));
    assert_eq!(mesh.normals.as_ref().unwrap().len(), 5514);
    let uv = mesh.uvs.as_ref().unwrap();
    assert_eq!(uv.coords.len(), 5964);
    assert_eq!(
        mesh.texture.as_deref(),
        Some(dir.join("ddc/ddc.png").as_path())
    );
    assert!(mesh.texture.as_ref().unwrap().is_file());
    // Millimetres, y up: a standing person about 1.7 m tall.
    let (lo, hi) = mesh.bounds().unwrap();
    let height = hi[1] - lo[1];
    assert!((1400.0..2100.0).contains(&height), "{height}");
    let topology = mesh.topology();
    eprintln!(
        "ddc topology: {topology:?}: {}",
        topology.describe_problems()
    );
    assert!(
        topology.is_closed_manifold(),
        "{}",
        topology.describe_problems()
    );
    assert_eq!(topology.components, 1);
}

#[test]
fn ddc_decimates_to_2500_vertices_and_stays_closed() {
    let Some((_, mesh)) = ddc() else { return };
    let start = std::time::Instant::now();
    let out = decimate(&mesh, 2500).unwrap();
    eprintln!(
        "ddc decimation 5514 -> {} vertices, {} triangles in {:?}",
        out.vertex_count(),
        out.triangle_count(),
        start.elapsed()
    );
    assert!(
        out.vertex_count().abs_diff(2500) <= 50,
        "{}",
        out.vertex_count()
    );
    out.validate().unwrap();
    let topology = out.topology();
    assert!(
        topology.is_closed_manifold(),
        "{}",
        topology.describe_problems()
    );
    assert_eq!(topology.components, 1);
    // Every kept vertex is an original one and keeps its colour.
    let original: std::collections::HashMap<[u32; 3], [f32; 3]> = mesh
        .positions
        .iter()
        .zip(mesh.colors.as_ref().unwrap())
        .map(|(p, c)| (p.map(f32::to_bits), *c))
        .collect();
    for (p, c) in out.positions.iter().zip(out.colors.as_ref().unwrap()) {
        assert_eq!(original.get(&p.map(f32::to_bits)), Some(c));
    }
    assert!(out.uvs.is_some() && out.normals.is_some());
    assert_eq!(out.texture, mesh.texture);
    // meshoptimizer keeps ddc closed down to about 700 vertices (at 500 one pinched
    // edge remains and `decimate` reports it rather than return a broken mesh).
    for target in [700, 1000, 4000] {
        let out = decimate(&mesh, target).unwrap();
        assert!(
            out.vertex_count().abs_diff(target) * 50 <= target,
            "{target}: {}",
            out.vertex_count()
        );
        let topology = out.topology();
        assert!(
            topology.is_closed_manifold(),
            "{target}: {}",
            topology.describe_problems()
        );
    }
}

type V = [f64; 3];

fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: V) -> f64 {
    dot(a, a).sqrt()
}

fn f64s(p: [f32; 3]) -> V {
    p.map(f64::from)
}

/// Distance from `p` to triangle `abc` in f64 (Ericson, Real-Time Collision Detection
/// 5.1.5): the reference the BVH is checked against.
fn point_triangle_distance(p: V, a: V, b: V, c: V) -> f64 {
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let at = |u: f64, v: f64| {
        let q = [0, 1, 2].map(|k| a[k] + u * ab[k] + v * ac[k]);
        norm(sub(p, q))
    };
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return norm(ap);
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return norm(bp);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return at(d1 / (d1 - d3), 0.0);
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return norm(cp);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return at(0.0, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return at(1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    at(vb * denom, vc * denom)
}

/// Generalized winding number of a closed mesh about `p` (solid angles, Van Oosterom and
/// Strackee): about 1 inside, 0 outside.
fn winding_number(mesh: &Mesh, p: V) -> f64 {
    let mut total = 0.0;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| sub(f64s(mesh.positions[i as usize]), p));
        let (la, lb, lc) = (norm(a), norm(b), norm(c));
        let num = dot(a, cross(b, c));
        let den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
        total += 2.0 * num.atan2(den);
    }
    total / (4.0 * std::f64::consts::PI)
}

/// First hit of the ray `o + t d` (`t > 0`) with the mesh by Möller–Trumbore over every
/// triangle, in f64.
fn brute_ray(mesh: &Mesh, o: V, d: V) -> Option<f64> {
    let mut best: Option<f64> = None;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| f64s(mesh.positions[i as usize]));
        let (e1, e2) = (sub(b, a), sub(c, a));
        let pv = cross(d, e2);
        let det = dot(e1, pv);
        if det.abs() < 1e-18 {
            continue;
        }
        let tv = sub(o, a);
        let u = dot(tv, pv) / det;
        let qv = cross(tv, e1);
        let v = dot(d, qv) / det;
        let s = dot(e2, qv) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && s > 0.0 && best.is_none_or(|b| s < b) {
            best = Some(s);
        }
    }
    best
}

/// The BVH's answers on the real character (in metres) equal brute force over all of its
/// triangles: distances, closest points, inside/outside against winding numbers, and ray
/// hits. (Speed is measured by `vinecs bench`, not here.)
#[test]
fn ddc_bvh_queries_match_brute_force() {
    let Some((_, mut mesh)) = ddc() else { return };
    for p in &mut mesh.positions {
        *p = p.map(|c| c / 1000.0);
    }
    let bvh = TriangleBvh::new(&mesh.positions, &mesh.triangles);
    assert_eq!(bvh.len(), mesh.triangle_count());
    let (lo, hi) = mesh.bounds().unwrap();
    // Points near the surface (within 3 cm), anywhere in the box grown by 10 %, and far away.
    let mut points: Vec<[f32; 3]> = sample_surface(&mesh, 600, 1)
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let h = (i as u32).wrapping_mul(2654435761);
            let jitter = |k: u32| ((h >> (8 * k)) & 255) as f32 / 255.0 * 0.06 - 0.03;
            [0, 1, 2].map(|k| s.point[k] + jitter(k as u32))
        })
        .collect();
    points.extend(sample_surface(&mesh, 600, 2).iter().map(|s| {
        let b = s.barycentric;
        [0, 1, 2].map(|k| {
            let pad = 0.1 * (hi[k] - lo[k]);
            lo[k] - pad + (hi[k] - lo[k] + 2.0 * pad) * b[(k + 1) % 3]
        })
    }));
    points.extend([[5.0, 0.0, 0.0], [0.0, -4.0, 3.0], [-2.0, 7.0, -1.0]]);
    let brute: Vec<f64> = points
        .iter()
        .map(|&p| {
            mesh.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| f64s(mesh.positions[i as usize]));
                    point_triangle_distance(f64s(p), a, b, c)
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let distances = bvh.distances(&points);
    let closest = bvh.closest_points(&points);
    let signed = bvh.signed_distances(&points);
    let (mut inside, mut outside) = (0, 0);
    for (i, &p) in points.iter().enumerate() {
        let want = brute[i];
        let d = distances[i] as f64;
        assert!(
            (d - want).abs() <= 2e-6 + 1e-5 * want,
            "{p:?}: BVH {d}, brute force {want}"
        );
        let c = closest[i].unwrap();
        assert_eq!(c.distance, distances[i], "{p:?}");
        // The closest point lies on the triangle it names, at the reported distance.
        let [a, b, t] =
            mesh.triangles[c.triangle as usize].map(|k| f64s(mesh.positions[k as usize]));
        assert!(
            point_triangle_distance(f64s(c.point), a, b, t) < 1e-6,
            "{p:?}"
        );
        assert!((norm(sub(f64s(p), f64s(c.point))) - want).abs() <= 2e-6 + 1e-5 * want);
        assert_eq!(signed[i].abs(), distances[i], "{p:?}");
        // Inside/outside: the pseudo-normal sign against the winding number, away from
        // the surface (1 mm) where both are well defined.
        if want > 1e-3 {
            let w = winding_number(&mesh, f64s(p));
            assert!((w - w.round()).abs() < 0.05, "{p:?}: winding number {w}");
            let is_inside = w > 0.5;
            assert_eq!(
                signed[i] < 0.0,
                is_inside,
                "{p:?}: signed {} winding {w}",
                signed[i]
            );
            assert_eq!(bvh.contains(p), is_inside, "{p:?}");
            if is_inside {
                inside += 1;
            } else {
                outside += 1;
            }
        }
    }
    assert!(
        inside > 50 && outside > 50,
        "{inside} inside, {outside} outside"
    );
    // Rays from the body centre and from outside: the first hit equals brute force.
    let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let mut hits = 0;
    for (i, s) in sample_surface(&mesh, 150, 3).iter().enumerate() {
        let origin = if i % 2 == 0 {
            centre
        } else {
            [
                centre[0] + 2.0,
                centre[1] + 0.1 * (i % 7) as f32,
                centre[2] - 1.5,
            ]
        };
        let dir = [0, 1, 2].map(|k| s.point[k] - origin[k]);
        let want = brute_ray(&mesh, f64s(origin), f64s(dir));
        let got = bvh.ray_cast(origin, dir, f32::INFINITY, |_| true);
        match (got, want) {
            (Some(h), Some(t)) => {
                hits += 1;
                assert!(
                    (h.t as f64 - t).abs() <= 1e-5 * t.max(1.0),
                    "ray {i}: {} vs {t}",
                    h.t
                );
                // Aimed at a surface point, the ray hits at or before it (t <= 1).
                assert!(h.t <= 1.0 + 1e-4, "ray {i}: {}", h.t);
            }
            other => panic!("ray {i}: BVH and brute force disagree: {other:?}"),
        }
    }
    assert_eq!(hits, 150);
}

/// A small excerpt of ddc (its first ~300 vertices and the faces among them)
/// as OBJ text and PLY bytes, or a synthetic stand-in without the test data.
fn fuzz_inputs() -> (String, Vec<u8>, Vec<u8>) {
    // Outside CI a missing ddc is no skip here: a synthetic stand-in is fuzzed instead.
    let have_ddc = vinecs_testkit::in_ci()
        || vinecs_testkit::shared_data_root()
            .join("ddc/ddc.obj")
            .is_file();
    let mesh = match have_ddc.then(ddc).flatten() {
        Some((_, mesh)) => {
            let keep = 300u32;
            let mut sub = Mesh::new(
                mesh.positions[..keep as usize].to_vec(),
                mesh.triangles
                    .iter()
                    .copied()
                    .filter(|t| t.iter().all(|&i| i < keep))
                    .collect(),
            );
            sub.colors = mesh.colors.as_ref().map(|c| c[..keep as usize].to_vec());
            sub.normals = mesh.normals.as_ref().map(|c| c[..keep as usize].to_vec());
            sub
        }
        None => {
            let positions = (0..100)
                .map(|i| [(i % 10) as f32, (i / 10) as f32, 0.5])
                .collect();
            let triangles = (0..81)
                .filter(|i| i % 10 != 9)
                .flat_map(|i| [[i, i + 1, i + 11], [i, i + 11, i + 10]])
                .collect();
            let mut m = Mesh::new(positions, triangles);
            m.colors = Some(vec![[0.2, 0.4, 0.6]; 100]);
            m.recompute_normals();
            m
        }
    };
    let mut mesh = mesh;
    // Per-vertex UVs with one seam, so every OBJ index form is present.
    let mut coords: Vec<[f32; 2]> = mesh.positions.iter().map(|p| [p[0], p[1]]).collect();
    coords.push([0.5, 0.5]);
    let mut uv_triangles = mesh.triangles.clone();
    if let Some(t) = uv_triangles.first_mut() {
        t[0] = coords.len() as u32 - 1;
    }
    mesh.uvs = Some(vinecs_geometry::TexCoords {
        coords,
        triangles: uv_triangles,
    });
    let dir = vinecs_testkit::scratch("geometry-fuzz");
    let obj = dir.join("excerpt.obj");
    write_obj(&obj, &mesh).unwrap();
    let ascii = dir.join("excerpt-ascii.ply");
    write_ply(&ascii, &mesh, PlyFormat::Ascii).unwrap();
    let binary = dir.join("excerpt-binary.ply");
    write_ply(&binary, &mesh, PlyFormat::BinaryLittleEndian).unwrap();
    let out = (
        std::fs::read_to_string(&obj).unwrap(),
        std::fs::read(&ascii).unwrap(),
        std::fs::read(&binary).unwrap(),
    );
    out
}

#[derive(Clone, Debug)]
enum LineEdit {
    Delete(usize),
    Duplicate(usize),
    Swap(usize, usize),
    /// Replace token `.1` of line `.0` with `.2`.
    Garbage(usize, usize, String),
    /// Cut the text at a byte position.
    Truncate(usize),
}

fn garbage() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("-99999999".to_string()),
        Just("4294967296".to_string()),
        Just("1e39".to_string()),
        Just("1/2/3/4".to_string()),
        Just("//".to_string()),
        Just("list".to_string()),
        Just("end_header".to_string()),
        "[ -~]{0,8}",
        "\\PC{0,4}",
    ]
}

fn line_edit() -> impl Strategy<Value = LineEdit> {
    prop_oneof![
        any::<usize>().prop_map(LineEdit::Delete),
        any::<usize>().prop_map(LineEdit::Duplicate),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| LineEdit::Swap(a, b)),
        (any::<usize>(), any::<usize>(), garbage())
            .prop_map(|(l, t, g)| LineEdit::Garbage(l, t, g)),
        any::<usize>().prop_map(LineEdit::Truncate),
    ]
}

fn apply_line_edits(text: &str, edits: &[LineEdit]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for edit in edits {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match edit {
            LineEdit::Delete(i) => {
                lines.remove(i % n);
            }
            LineEdit::Duplicate(i) => {
                let line = lines[i % n].clone();
                lines.insert(i % n, line);
            }
            LineEdit::Swap(a, b) => lines.swap(a % n, b % n),
            LineEdit::Garbage(l, t, g) => {
                let mut tokens: Vec<String> = lines[l % n].split(' ').map(str::to_owned).collect();
                let k = t % tokens.len();
                tokens[k] = g.clone();
                lines[l % n] = tokens.join(" ");
            }
            LineEdit::Truncate(at) => {
                let mut joined = lines.join("\n");
                let mut cut = at % (joined.len() + 1);
                while !joined.is_char_boundary(cut) {
                    cut -= 1;
                }
                joined.truncate(cut);
                lines = joined.lines().map(str::to_owned).collect();
            }
        }
    }
    lines.join("\n")
}

#[derive(Clone, Debug)]
enum ByteEdit {
    Set(usize, u8),
    Truncate(usize),
    Remove(usize, usize),
    Insert(usize, Vec<u8>),
}

fn byte_edit() -> impl Strategy<Value = ByteEdit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| ByteEdit::Set(i, b)),
        any::<usize>().prop_map(ByteEdit::Truncate),
        (any::<usize>(), 0usize..64).prop_map(|(i, n)| ByteEdit::Remove(i, n)),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 0..16)
        )
            .prop_map(|(i, b)| ByteEdit::Insert(i, b)),
    ]
}

fn apply_byte_edits(bytes: &[u8], edits: &[ByteEdit]) -> Vec<u8> {
    let mut out = bytes.to_vec();
    for edit in edits {
        let n = out.len();
        match edit {
            ByteEdit::Set(i, b) if n > 0 => out[i % n] = *b,
            ByteEdit::Truncate(i) => out.truncate(i % (n + 1)),
            ByteEdit::Remove(i, len) if n > 0 => {
                let start = i % n;
                out.drain(start..(start + len).min(n));
            }
            ByteEdit::Insert(i, b) => {
                let at = i % (n + 1);
                out.splice(at..at, b.iter().copied());
            }
            _ => {}
        }
    }
    out
}

/// Every reader on `bytes`: an error or a valid mesh, never a panic.
fn read_everything(bytes: &[u8]) -> Result<(), TestCaseError> {
    let path = Path::new("fuzz");
    if let Ok(mesh) = parse_ply(bytes, path) {
        prop_assert!(mesh.validate().is_ok(), "{:?}", mesh.validate());
    }
    let text = String::from_utf8_lossy(bytes);
    if let Ok(mesh) = parse_obj(&text, path) {
        prop_assert!(mesh.validate().is_ok(), "{:?}", mesh.validate());
    }
    Ok(())
}

fn inputs() -> &'static (String, Vec<u8>, Vec<u8>) {
    static INPUTS: std::sync::OnceLock<(String, Vec<u8>, Vec<u8>)> = std::sync::OnceLock::new();
    INPUTS.get_or_init(fuzz_inputs)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        read_everything(&bytes)?;
        let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n\
            property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        ply.extend(&bytes);
        read_everything(&ply)?;
    }

    #[test]
    fn mutated_obj_lines_never_panic(edits in proptest::collection::vec(line_edit(), 1..6)) {
        let text = apply_line_edits(&inputs().0, &edits);
        read_everything(text.as_bytes())?;
    }

    #[test]
    fn mutated_ascii_ply_lines_never_panic(edits in proptest::collection::vec(line_edit(), 1..6)) {
        let text = String::from_utf8_lossy(&inputs().1).into_owned();
        let text = apply_line_edits(&text, &edits);
        read_everything(text.as_bytes())?;
    }

    #[test]
    fn mutated_binary_ply_never_panics(
        edits in proptest::collection::vec(byte_edit(), 1..6),
        header_edits in proptest::collection::vec(line_edit(), 0..3),
    ) {
        let bytes = &inputs().2;
        let split = bytes.windows(11).position(|w| w == b"end_header\n").map_or(0, |p| p + 11);
        let header = String::from_utf8_lossy(&bytes[..split]).into_owned();
        let mut mutated = apply_line_edits(&header, &header_edits).into_bytes();
        if !header_edits.is_empty() {
            mutated.push(b'\n');
        }
        mutated.extend(&bytes[split..]);
        read_everything(&apply_byte_edits(&mutated, &edits))?;
    }
}
