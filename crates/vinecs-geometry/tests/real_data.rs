//! Tests on the real DynaCap character (`ddc`) and fuzzing of every reader.

use proptest::prelude::*;
use std::path::{Path, PathBuf};
use vinecs_geometry::{
    Mesh, PlyFormat, TriangleBvh, decimate, parse_obj, parse_ply, read_obj, sample_surface,
    write_obj, write_ply,
};

/// The shared test data folder, or `None` (after saying so) when it is absent
/// outside CI. In CI a missing folder fails the test.
fn test_data() -> Option<PathBuf> {
    let dir = std::env::var_os("VINECS_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    if dir.join("ddc/ddc.obj").is_file() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "test data missing at {} (set VINECS_TEST_DATA)",
            dir.display()
        );
    }
    eprintln!(
        "skipping: no test data at {} (set VINECS_TEST_DATA)",
        dir.display()
    );
    None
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

#[test]
fn ddc_bvh_queries_are_fast() {
    let Some((_, mut mesh)) = ddc() else { return };
    for p in &mut mesh.positions {
        *p = p.map(|c| c / 1000.0);
    }
    let start = std::time::Instant::now();
    let bvh = TriangleBvh::new(&mesh.positions, &mesh.triangles);
    let build = start.elapsed();
    // Half the queries near the surface (within a few cm), half anywhere in the box.
    let mut near: Vec<[f32; 3]> = sample_surface(&mesh, 100_000, 1)
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let h = (i as u32).wrapping_mul(2654435761);
            let jitter = |k: u32| ((h >> (8 * k)) & 255) as f32 / 255.0 * 0.06 - 0.03;
            [
                s.point[0] + jitter(0),
                s.point[1] + jitter(1),
                s.point[2] + jitter(2),
            ]
        })
        .collect();
    let (lo, hi) = mesh.bounds().unwrap();
    let anywhere: Vec<[f32; 3]> = sample_surface(&mesh, 100_000, 2)
        .iter()
        .map(|s| {
            let b = s.barycentric;
            [0, 1, 2].map(|k| lo[k] + (hi[k] - lo[k]) * b[(k + 1) % 3])
        })
        .collect();
    for (name, points) in [
        ("near the surface", &mut near),
        ("in the bounding box", &mut anywhere.clone()),
    ] {
        let start = std::time::Instant::now();
        let d = bvh.distances(points);
        let elapsed = start.elapsed();
        eprintln!(
            "ddc BVH ({} triangles, built in {build:?}): 100K distances {name}: {elapsed:?}",
            mesh.triangle_count()
        );
        assert!(d.iter().all(|d| d.is_finite()));
    }
    let start = std::time::Instant::now();
    let inside = bvh
        .signed_distances(&anywhere)
        .iter()
        .filter(|&&s| s < 0.0)
        .count();
    eprintln!(
        "ddc: 100K signed distances in {:?}, {inside} inside",
        start.elapsed()
    );
    // Rays from the body centre outwards all hit the closed surface.
    let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    if bvh.contains(centre) {
        for s in sample_surface(&mesh, 200, 3) {
            let dir = [0, 1, 2].map(|k| s.point[k] - centre[k]);
            assert!(bvh.ray_cast(centre, dir, f32::INFINITY, |_| true).is_some());
        }
    }
}

/// A small excerpt of ddc (its first ~300 vertices and the faces among them)
/// as OBJ text and PLY bytes, or a synthetic stand-in without the test data.
fn fuzz_inputs() -> (String, Vec<u8>, Vec<u8>) {
    let mesh = match ddc() {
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
    let dir = std::env::temp_dir().join(format!("vinecs-fuzz-{}", std::process::id()));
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
    std::fs::remove_dir_all(&dir).unwrap();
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
