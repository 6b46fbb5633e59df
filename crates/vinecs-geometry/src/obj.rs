//! Wavefront OBJ meshes: `v` (optionally with `r g b`), `vt`, `vn`, polygonal `f`
//! in every index form, and the `map_Kd` texture of the `mtllib` material.
//!
//! Readers keep the file's units; callers convert (DESIGN.md §3).

use crate::normals::vertex_normals;
use crate::{FileError, Mesh, TexCoords};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Reads an OBJ file, resolving the texture of its material library (relative to
/// the OBJ file). A missing or unreadable material library is not an error: the
/// mesh simply has no texture.
pub fn read_obj(path: &Path) -> Result<Mesh, FileError> {
    let text = crate::io::read_text(path)?;
    let parsed = parse(&text, path)?;
    let mut mesh = parsed.mesh;
    let dir = path.parent().unwrap_or(Path::new(""));
    mesh.texture = resolve_texture(dir, &parsed.material_libraries, &parsed.materials_used);
    Ok(mesh)
}

/// Parses OBJ text without touching the file system (so no texture is resolved);
/// `path` only names the file in errors.
pub fn parse_obj(text: &str, path: &Path) -> Result<Mesh, FileError> {
    parse(text, path).map(|p| p.mesh)
}

/// Writes `mesh` as OBJ: colours on the `v` lines, `vt`, `vn` and `f v/vt/vn`.
/// With a texture, a material library `<name>.mtl` naming it is written beside it.
pub fn write_obj(path: &Path, mesh: &Mesh) -> Result<(), FileError> {
    mesh.validate().map_err(|m| FileError::invalid(path, m))?;
    let mtl = mesh.texture.as_ref().map(|texture| {
        let file_name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "mesh".into());
        let mtl_path = path.with_file_name(format!("{file_name}.mtl"));
        let dir = path.parent().unwrap_or(Path::new(""));
        // A texture beside the OBJ is named relatively so the pair can be moved together.
        let map = texture
            .strip_prefix(dir)
            .ok()
            .filter(|r| !r.as_os_str().is_empty())
            .unwrap_or(texture);
        (mtl_path, format!("{file_name}.mtl"), map.to_path_buf())
    });
    if let Some((mtl_path, _, map)) = &mtl {
        let text = format!(
            "# written by vinecs\nnewmtl material_0\nKd 1 1 1\nmap_Kd {}\n",
            map.display()
        );
        crate::io::write_bytes_atomic(mtl_path, text.as_bytes())?;
    }
    crate::io::write_atomic(path, |w| {
        let mut line = String::new();
        writeln!(w, "# written by vinecs")?;
        if let Some((_, name, _)) = &mtl {
            writeln!(w, "mtllib {name}")?;
        }
        for (i, p) in mesh.positions.iter().enumerate() {
            line.clear();
            let _ = write!(line, "v {} {} {}", p[0], p[1], p[2]);
            if let Some(c) = &mesh.colors {
                let c = c[i];
                let _ = write!(line, " {} {} {}", c[0], c[1], c[2]);
            }
            writeln!(w, "{line}")?;
        }
        if let Some(uv) = &mesh.uvs {
            for t in &uv.coords {
                writeln!(w, "vt {} {}", t[0], t[1])?;
            }
        }
        if let Some(normals) = &mesh.normals {
            for n in normals {
                writeln!(w, "vn {} {} {}", n[0], n[1], n[2])?;
            }
        }
        if mtl.is_some() {
            writeln!(w, "usemtl material_0")?;
        }
        for (t, tri) in mesh.triangles.iter().enumerate() {
            line.clear();
            line.push('f');
            for (k, &v) in tri.iter().enumerate() {
                let v = v + 1;
                let _ = match (&mesh.uvs, &mesh.normals) {
                    (Some(uv), Some(_)) => write!(line, " {v}/{}/{v}", uv.triangles[t][k] + 1),
                    (Some(uv), None) => write!(line, " {v}/{}", uv.triangles[t][k] + 1),
                    (None, Some(_)) => write!(line, " {v}//{v}"),
                    (None, None) => write!(line, " {v}"),
                };
            }
            writeln!(w, "{line}")?;
        }
        Ok(())
    })
}

struct ParsedObj {
    mesh: Mesh,
    material_libraries: Vec<String>,
    materials_used: Vec<String>,
}

/// One face corner as written: indices already made 0-based, not yet range-checked.
#[derive(Clone, Copy)]
struct Corner {
    v: i64,
    vt: Option<i64>,
    vn: Option<i64>,
}

fn parse(text: &str, path: &Path) -> Result<ParsedObj, FileError> {
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut colors: Vec<Option<[f32; 3]>> = Vec::new();
    let mut coords: Vec<[f32; 2]> = Vec::new();
    let mut normal_list: Vec<[f32; 3]> = Vec::new();
    // Polygons are checked against the final counts, since OBJ allows faces to
    // refer forward; each keeps its line for the error message.
    let mut polygons: Vec<(usize, Vec<Corner>)> = Vec::new();
    let mut material_libraries = Vec::new();
    let mut materials_used = Vec::new();
    let mut corners = Vec::new();

    for (index, raw) in text.split('\n').enumerate() {
        let line_no = index + 1;
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        let line = line.split('#').next().unwrap_or("");
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        let err = |field: &str, message: String| FileError::parse(path, line_no, field, message);
        match keyword {
            "v" => {
                let values: Vec<&str> = tokens.collect();
                if values.len() < 3 {
                    return Err(err(
                        "vertex",
                        format!("expected x y z, found {} values", values.len()),
                    ));
                }
                let mut p = [0.0f32; 3];
                for (k, name) in ["vertex x", "vertex y", "vertex z"].iter().enumerate() {
                    p[k] = parse_finite(values[k], path, line_no, name)?;
                }
                positions.push(p);
                if values.len() >= 6 {
                    let mut c = [0.0f32; 3];
                    for (k, name) in ["vertex red", "vertex green", "vertex blue"]
                        .iter()
                        .enumerate()
                    {
                        c[k] = parse_finite(values[3 + k], path, line_no, name)?;
                    }
                    colors.push(Some(c));
                } else {
                    colors.push(None);
                }
            }
            "vt" => {
                let u = tokens
                    .next()
                    .ok_or_else(|| err("texture u", "expected u [v]".into()))?;
                let u = parse_finite(u, path, line_no, "texture u")?;
                let v = match tokens.next() {
                    Some(v) => parse_finite(v, path, line_no, "texture v")?,
                    None => 0.0,
                };
                coords.push([u, v]);
            }
            "vn" => {
                let mut n = [0.0f32; 3];
                for (k, name) in ["normal x", "normal y", "normal z"].iter().enumerate() {
                    let token = tokens
                        .next()
                        .ok_or_else(|| err(name, "expected x y z".into()))?;
                    n[k] = parse_finite(token, path, line_no, name)?;
                }
                normal_list.push(n);
            }
            "f" | "fo" => {
                corners.clear();
                for token in tokens {
                    corners.push(parse_corner(
                        token,
                        [positions.len(), coords.len(), normal_list.len()],
                        path,
                        line_no,
                    )?);
                }
                if corners.len() < 3 {
                    return Err(err(
                        "face",
                        format!("a face needs at least 3 vertices, found {}", corners.len()),
                    ));
                }
                polygons.push((line_no, corners.clone()));
            }
            "mtllib" => material_libraries.extend(tokens.map(str::to_owned)),
            "usemtl" => {
                if let Some(name) = tokens.next() {
                    materials_used.push(name.to_owned());
                }
            }
            // Groups, smoothing, lines, points and free-form geometry carry nothing
            // a triangle mesh keeps.
            _ => {}
        }
    }

    let (nv, nt, nn) = (positions.len(), coords.len(), normal_list.len());
    let all_have_uv = !polygons.is_empty()
        && polygons
            .iter()
            .all(|(_, c)| c.iter().all(|c| c.vt.is_some()));
    let mut triangles = Vec::new();
    let mut uv_triangles = Vec::new();
    let mut normals: Vec<Option<[f32; 3]>> = vec![None; nv];
    let mut any_normal = false;
    for (line_no, corners) in &polygons {
        let check = |index: i64, count: usize, field: &str| -> Result<u32, FileError> {
            if index < 0 || index as usize >= count {
                Err(FileError::parse(
                    path,
                    *line_no,
                    field,
                    format!("index {} is outside the {count} defined", index + 1),
                ))
            } else {
                Ok(index as u32)
            }
        };
        let mut v = Vec::with_capacity(corners.len());
        let mut t = Vec::with_capacity(corners.len());
        for c in corners {
            let vi = check(c.v, nv, "face index")?;
            v.push(vi);
            if let Some(vt) = c.vt {
                t.push(check(vt, nt, "face texture index")?);
            }
            if let Some(vn) = c.vn {
                let ni = check(vn, nn, "face normal index")?;
                any_normal = true;
                let slot = &mut normals[vi as usize];
                if slot.is_none() {
                    *slot = Some(normal_list[ni as usize]);
                }
            }
        }
        // Fan triangulation keeps the polygon's winding.
        for k in 1..v.len() - 1 {
            triangles.push([v[0], v[k], v[k + 1]]);
            if all_have_uv {
                uv_triangles.push([t[0], t[k], t[k + 1]]);
            }
        }
    }

    let mut mesh = Mesh::new(positions, triangles);
    if colors.iter().any(Option::is_some) {
        // Vertices written without a colour are shown white, like most viewers do.
        mesh.colors = Some(colors.iter().map(|c| c.unwrap_or([1.0; 3])).collect());
    }
    if all_have_uv {
        mesh.uvs = Some(TexCoords {
            coords,
            triangles: uv_triangles,
        });
    }
    if any_normal {
        let fallback = if normals.iter().any(Option::is_none) {
            vertex_normals(&mesh)
        } else {
            Vec::new()
        };
        mesh.normals = Some(
            normals
                .iter()
                .enumerate()
                .map(|(i, n)| n.unwrap_or_else(|| fallback[i]))
                .collect(),
        );
    }
    Ok(ParsedObj {
        mesh,
        material_libraries,
        materials_used,
    })
}

fn parse_finite(token: &str, path: &Path, line: usize, field: &str) -> Result<f32, FileError> {
    let value: f32 = token
        .parse()
        .map_err(|_| FileError::parse(path, line, field, format!("`{token}` is not a number")))?;
    if !value.is_finite() {
        return Err(FileError::parse(
            path,
            line,
            field,
            format!("`{token}` is not a finite number"),
        ));
    }
    Ok(value)
}

/// Parses `v`, `v/vt`, `v//vn` or `v/vt/vn`; negative indices count back from
/// the elements defined so far.
fn parse_corner(
    token: &str,
    counts: [usize; 3],
    path: &Path,
    line: usize,
) -> Result<Corner, FileError> {
    let mut parts = token.split('/');
    let fields = ["face index", "face texture index", "face normal index"];
    let mut out = [None; 3];
    for k in 0..3 {
        let Some(part) = parts.next() else { break };
        if part.is_empty() && k > 0 {
            continue;
        }
        let raw: i64 = part.parse().map_err(|_| {
            FileError::parse(path, line, fields[k], format!("`{part}` is not an index"))
        })?;
        let index = match raw {
            0 => {
                return Err(FileError::parse(
                    path,
                    line,
                    fields[k],
                    "index 0 is invalid (OBJ indices start at 1)",
                ));
            }
            r if r > 0 => r - 1,
            r => counts[k] as i64 + r,
        };
        if index < 0 {
            return Err(FileError::parse(
                path,
                line,
                fields[k],
                format!("relative index {raw} reaches before the first element"),
            ));
        }
        out[k] = Some(index);
    }
    if parts.next().is_some() {
        return Err(FileError::parse(
            path,
            line,
            "face index",
            format!("`{token}` has more than three `/`-separated parts"),
        ));
    }
    Ok(Corner {
        v: out[0].unwrap_or(-1),
        vt: out[1],
        vn: out[2],
    })
}

/// Finds the `map_Kd` of the first used material that has one (or of any
/// material, when the file uses none with a texture).
fn resolve_texture(dir: &Path, libraries: &[String], used: &[String]) -> Option<PathBuf> {
    let mut maps: Vec<(String, PathBuf)> = Vec::new();
    for lib in libraries {
        let lib_path = dir.join(lib);
        let Ok(bytes) = std::fs::read(&lib_path) else {
            continue;
        };
        let text = String::from_utf8_lossy(&bytes);
        let lib_dir = lib_path.parent().unwrap_or(dir);
        let mut current = String::new();
        for line in text.lines() {
            let line = line.trim();
            let mut tokens = line.split_whitespace();
            match tokens.next() {
                Some("newmtl") => current = tokens.next().unwrap_or("").to_owned(),
                Some(k) if k.eq_ignore_ascii_case("map_Kd") => {
                    // Options (`-s 1 1 1`) come first; the file name is last.
                    if let Some(file) = tokens.next_back() {
                        maps.push((current.clone(), lib_dir.join(file)));
                    }
                }
                _ => {}
            }
        }
    }
    used.iter()
        .find_map(|name| maps.iter().find(|(m, _)| m == name))
        .or(maps.first())
        .map(|(_, p)| without_dot_components(p))
}

/// `./a/./b.png` -> `a/b.png`, so `mtllib ./x.mtl` gives a clean texture path.
fn without_dot_components(path: &Path) -> PathBuf {
    path.components()
        .filter(|c| !matches!(c, std::path::Component::CurDir))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vinecs-obj-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Two triangles sharing an edge, whose UVs are split along it (a seam).
    fn seamed_mesh() -> Mesh {
        Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.5],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            colors: Some(vec![
                [0.1, 0.2, 0.3],
                [1.0, 0.0, 0.5],
                [0.25, 0.75, 1.0],
                [0.0; 3],
            ]),
            normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
            uvs: Some(TexCoords {
                coords: vec![
                    [0.0, 0.0],
                    [0.5, 0.0],
                    [0.5, 0.5],
                    [0.6, 0.0],
                    [0.6, 0.5],
                    [1.0, 1.0],
                ],
                triangles: vec![[0, 1, 2], [3, 4, 5]],
            }),
            texture: None,
        }
    }

    #[test]
    fn round_trip_keeps_colours_seams_normals_and_texture() {
        let dir = temp_dir("round-trip");
        let mut mesh = seamed_mesh();
        mesh.texture = Some(dir.join("skin.png"));
        let path = dir.join("mesh.obj");
        write_obj(&path, &mesh).unwrap();
        assert_eq!(read_obj(&path).unwrap(), mesh);
        let mut bare = Mesh::new(mesh.positions.clone(), mesh.triangles.clone());
        write_obj(&path, &bare).unwrap();
        bare.texture = None;
        assert_eq!(read_obj(&path).unwrap(), bare);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn crlf_polygons_index_forms_and_relative_indices() {
        let text = "# comment\r\nv 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\n\
                    vt 0 0\r\nvt 1 0\r\nvt 1 1\r\nvt 0 1\r\nvn 0 0 1\r\n\
                    f 1/1/1 2/2/1 3/3/1 4/4/1\r\nf -4//-1 -2//-1 -1//-1\r\n";
        let mesh = parse_obj(text, Path::new("quad.obj")).unwrap();
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
        // The second face has no UVs, so the file's UVs cannot cover every triangle.
        assert!(mesh.uvs.is_none());
        assert_eq!(mesh.normals.unwrap(), vec![[0.0, 0.0, 1.0]; 4]);
        assert!(mesh.colors.is_none());

        let text =
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\nf 3/-1 2/-2 1/-3\n";
        let mesh = parse_obj(text, Path::new("t.obj")).unwrap();
        let uv = mesh.uvs.unwrap();
        assert_eq!(uv.triangles, vec![[0, 1, 2], [2, 1, 0]]);
        assert!(mesh.normals.is_none());
    }

    #[test]
    fn missing_normals_are_filled_and_missing_material_is_no_error() {
        let dir = temp_dir("mtl");
        let path = dir.join("m.obj");
        let text = "mtllib nowhere.mtl\nusemtl skin\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 1 0 0\nf 1//1 2//1 3//1\nf 1 2 4\n";
        std::fs::write(&path, text).unwrap();
        let mesh = read_obj(&path).unwrap();
        assert!(mesh.texture.is_none());
        let normals = mesh.normals.unwrap();
        assert_eq!(normals[0], [1.0, 0.0, 0.0]);
        assert_eq!(normals[3], [0.0, -1.0, 0.0]);
        std::fs::write(
            dir.join("there.mtl"),
            "newmtl other\nmap_Kd o.png\nnewmtl skin\nmap_Kd -s 1 1 1 s.png\n",
        )
        .unwrap();
        std::fs::write(&path, text.replace("nowhere", "./there")).unwrap();
        assert_eq!(read_obj(&path).unwrap().texture, Some(dir.join("s.png")));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn parse_error(text: &str) -> (usize, String, String) {
        let err = parse_obj(text, Path::new("bad.obj")).unwrap_err();
        let shown = err.to_string();
        assert!(shown.starts_with("bad.obj:"), "{shown}");
        match err {
            FileError::Parse { line, field, .. } => (line, field, shown),
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn errors_name_line_and_field() {
        let (line, field, shown) = parse_error("v 0 0 0\nv 1 x 0\n");
        assert_eq!((line, field.as_str()), (2, "vertex y"));
        assert!(shown.contains("bad.obj:2: vertex y"), "{shown}");
        let (line, field, _) = parse_error("v 0 0 0\nv 1 0 nan\n");
        assert_eq!((line, field.as_str()), (2, "vertex z"));
        let (line, field, _) = parse_error("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n");
        assert_eq!((line, field.as_str()), (5, "face index"));
        let (line, field, _) = parse_error("v 0 0 0\nf 1 -2 1\n");
        assert_eq!((line, field.as_str()), (2, "face index"));
        let (line, field, _) = parse_error("v 0 0 0\nf 1/0 1 1\n");
        assert_eq!((line, field.as_str()), (2, "face texture index"));
        let (line, field, _) = parse_error("v 0 0 0\nvn 0 0\n");
        assert_eq!((line, field.as_str()), (2, "normal z"));
        let (line, field, _) = parse_error("v 0 0 0\nv 1 0 0\nf 1 2\n");
        assert_eq!((line, field.as_str()), (3, "face"));
        let (line, field, _) = parse_error("v 0 0 0 1 0 zz\n");
        assert_eq!((line, field.as_str()), (1, "vertex blue"));
        let (line, field, _) = parse_error("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1/1 2/1 3/1\n");
        assert_eq!((line, field.as_str()), (4, "face texture index"));
    }
}
