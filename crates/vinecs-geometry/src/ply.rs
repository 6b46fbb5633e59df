//! Stanford PLY meshes, ASCII and binary little endian.
//!
//! Vertices: `x y z` (float or double), optional `nx ny nz`, `red green blue`
//! (uchar 0-255 or float 0-1) and `s t` / `u v` texture coordinates. Faces:
//! `vertex_indices` (or `vertex_index`) lists, fan-triangulated, with an optional
//! per-corner `texcoord` list (MeshLab's way of writing UV seams). Other elements
//! and properties are skipped. Readers keep the file's units.

use crate::{FileError, Mesh, TexCoords};
use std::path::Path;

/// How `write_ply` encodes the data after the header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyFormat {
    /// One text line per vertex and face.
    Ascii,
    /// Packed little-endian binary, the compact form most tools read.
    BinaryLittleEndian,
}

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<Mesh, FileError> {
    let bytes = crate::io::read_bytes(path)?;
    parse_ply(&bytes, path)
}

/// Writes `mesh` as PLY. Colours are stored as uchar (quantised to 1/255);
/// per-vertex UVs as `s t`, UVs with seams as a per-face `texcoord` list.
pub fn write_ply(path: &Path, mesh: &Mesh, format: PlyFormat) -> Result<(), FileError> {
    mesh.validate().map_err(|m| FileError::invalid(path, m))?;
    let per_vertex_uv = mesh.uvs.as_ref().and_then(|uv| {
        (uv.triangles == mesh.triangles && uv.coords.len() == mesh.positions.len())
            .then_some(&uv.coords)
    });
    let per_corner_uv = mesh.uvs.as_ref().filter(|_| per_vertex_uv.is_none());
    crate::io::write_atomic(path, |w| {
        let format_name = match format {
            PlyFormat::Ascii => "ascii",
            PlyFormat::BinaryLittleEndian => "binary_little_endian",
        };
        writeln!(
            w,
            "ply\nformat {format_name} 1.0\ncomment written by vinecs"
        )?;
        if let Some(texture) = &mesh.texture {
            writeln!(w, "comment TextureFile {}", texture.display())?;
        }
        writeln!(w, "element vertex {}", mesh.positions.len())?;
        writeln!(w, "property float x\nproperty float y\nproperty float z")?;
        if mesh.normals.is_some() {
            writeln!(w, "property float nx\nproperty float ny\nproperty float nz")?;
        }
        if mesh.colors.is_some() {
            writeln!(
                w,
                "property uchar red\nproperty uchar green\nproperty uchar blue"
            )?;
        }
        if per_vertex_uv.is_some() {
            writeln!(w, "property float s\nproperty float t")?;
        }
        writeln!(w, "element face {}", mesh.triangles.len())?;
        writeln!(w, "property list uchar int vertex_indices")?;
        if per_corner_uv.is_some() {
            writeln!(w, "property list uchar float texcoord")?;
        }
        writeln!(w, "end_header")?;
        let quantise = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
        let ascii = format == PlyFormat::Ascii;
        let mut line = String::new();
        for i in 0..mesh.positions.len() {
            let mut floats: Vec<f32> = mesh.positions[i].to_vec();
            if let Some(n) = &mesh.normals {
                floats.extend(n[i]);
            }
            let colour = mesh.colors.as_ref().map(|c| c[i].map(quantise));
            let uv = per_vertex_uv.map(|uv| uv[i]);
            if ascii {
                use std::fmt::Write as _;
                line.clear();
                for f in &floats {
                    let _ = write!(line, "{f} ");
                }
                if let Some(c) = colour {
                    let _ = write!(line, "{} {} {} ", c[0], c[1], c[2]);
                }
                if let Some(uv) = uv {
                    let _ = write!(line, "{} {} ", uv[0], uv[1]);
                }
                writeln!(w, "{}", line.trim_end())?;
            } else {
                for f in &floats {
                    w.write_all(&f.to_le_bytes())?;
                }
                if let Some(c) = colour {
                    w.write_all(&c)?;
                }
                if let Some(uv) = uv {
                    w.write_all(&uv[0].to_le_bytes())?;
                    w.write_all(&uv[1].to_le_bytes())?;
                }
            }
        }
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let uv = per_corner_uv.map(|uv| {
                let c = uv.triangles[t].map(|i| uv.coords[i as usize]);
                [c[0][0], c[0][1], c[1][0], c[1][1], c[2][0], c[2][1]]
            });
            if ascii {
                match uv {
                    Some(uv) => writeln!(
                        w,
                        "3 {} {} {} 6 {} {} {} {} {} {}",
                        tri[0], tri[1], tri[2], uv[0], uv[1], uv[2], uv[3], uv[4], uv[5]
                    )?,
                    None => writeln!(w, "3 {} {} {}", tri[0], tri[1], tri[2])?,
                }
            } else {
                w.write_all(&[3])?;
                for &i in tri {
                    w.write_all(&(i as i32).to_le_bytes())?;
                }
                if let Some(uv) = uv {
                    w.write_all(&[6])?;
                    for f in uv {
                        w.write_all(&f.to_le_bytes())?;
                    }
                }
            }
        }
        Ok(())
    })
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn from_name(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    fn decode(self, b: &[u8]) -> f64 {
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b[..8].try_into().unwrap_or([0; 8])),
        }
    }
}

#[derive(Debug)]
struct Property {
    name: String,
    /// `Some(count type)` for a list property.
    list: Option<Scalar>,
    scalar: Scalar,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// What each vertex property feeds.
#[derive(Clone, Copy, PartialEq)]
enum VertexSlot {
    Position(usize),
    Normal(usize),
    Colour(usize),
    Uv(usize),
    Ignored,
}

fn vertex_slot(name: &str) -> VertexSlot {
    match name {
        "x" => VertexSlot::Position(0),
        "y" => VertexSlot::Position(1),
        "z" => VertexSlot::Position(2),
        "nx" => VertexSlot::Normal(0),
        "ny" => VertexSlot::Normal(1),
        "nz" => VertexSlot::Normal(2),
        "red" | "r" | "diffuse_red" => VertexSlot::Colour(0),
        "green" | "g" | "diffuse_green" => VertexSlot::Colour(1),
        "blue" | "b" | "diffuse_blue" => VertexSlot::Colour(2),
        "s" | "u" | "texture_u" | "texture_s" => VertexSlot::Uv(0),
        "t" | "v" | "texture_v" | "texture_t" => VertexSlot::Uv(1),
        _ => VertexSlot::Ignored,
    }
}

#[derive(PartialEq)]
enum Encoding {
    Ascii,
    Binary,
}

/// Where data values come from: text lines, or a binary cursor.
enum Source<'a> {
    Ascii {
        lines: std::iter::Enumerate<std::str::Split<'a, char>>,
        first_line: usize,
    },
    Binary {
        data: &'a [u8],
        at: usize,
    },
}

/// Parses PLY bytes; `path` only names the file in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<Mesh, FileError> {
    let header_end = find_header_end(bytes)
        .ok_or_else(|| FileError::invalid(path, "no `end_header` line: not a PLY file"))?;
    let header = std::str::from_utf8(&bytes[..header_end.0])
        .map_err(|_| FileError::invalid(path, "the PLY header is not text"))?;
    let (encoding, elements, header_lines) = parse_header(header, path)?;
    let data = &bytes[header_end.1..];
    let mut source = match encoding {
        Encoding::Binary => Source::Binary { data, at: 0 },
        Encoding::Ascii => {
            let text = std::str::from_utf8(data)
                .map_err(|_| FileError::invalid(path, "the ASCII PLY body is not text"))?;
            Source::Ascii {
                lines: text.split('\n').enumerate(),
                first_line: header_lines + 1,
            }
        }
    };

    let mut positions = Vec::new();
    let mut normals: Vec<[f32; 3]> = Vec::new();
    let mut colors: Vec<[f32; 3]> = Vec::new();
    let mut vertex_uvs: Vec<[f32; 2]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut corner_uvs: Vec<[f32; 2]> = Vec::new();
    let mut faces_have_uv = true;
    let mut vertices_seen = false;
    let mut values: Vec<f64> = Vec::new();
    let mut spans: Vec<(usize, usize)> = Vec::new();

    for element in &elements {
        let is_vertex = element.name == "vertex" && !vertices_seen;
        let is_face = element.name == "face";
        let slots: Vec<VertexSlot> = element
            .properties
            .iter()
            .map(|p| {
                if is_vertex && p.list.is_none() {
                    vertex_slot(&p.name)
                } else {
                    VertexSlot::Ignored
                }
            })
            .collect();
        let has = |f: fn(&VertexSlot) -> bool| slots.iter().filter(|s| f(s)).count() == 3;
        let (has_normals, has_colours) = if is_vertex {
            (
                has(|s| matches!(s, VertexSlot::Normal(_))),
                has(|s| matches!(s, VertexSlot::Colour(_))),
            )
        } else {
            (false, false)
        };
        let has_uv = is_vertex
            && slots
                .iter()
                .filter(|s| matches!(s, VertexSlot::Uv(_)))
                .count()
                == 2;
        let index_property = element.properties.iter().position(|p| {
            p.list.is_some() && (p.name == "vertex_indices" || p.name == "vertex_index")
        });
        let uv_property = element
            .properties
            .iter()
            .position(|p| p.list.is_some() && p.name == "texcoord");
        if is_face && index_property.is_none() {
            return Err(FileError::invalid(
                path,
                "the face element has no `vertex_indices` list",
            ));
        }
        if is_vertex {
            for axis in 0..3 {
                if !slots.contains(&VertexSlot::Position(axis)) {
                    return Err(FileError::invalid(
                        path,
                        format!(
                            "the vertex element has no `{}` property",
                            ["x", "y", "z"][axis]
                        ),
                    ));
                }
            }
        }
        // A header may claim more records than the file could hold; reserve only
        // what the data can back.
        let plausible = element.count.min(bytes.len());
        if is_vertex {
            positions.reserve(plausible);
        }
        let colour_scale: [f64; 3] = std::array::from_fn(|k| {
            element
                .properties
                .iter()
                .zip(&slots)
                .find(|(_, s)| **s == VertexSlot::Colour(k))
                .map_or(1.0, |(p, _)| {
                    if p.scalar.is_integer() {
                        1.0 / 255.0
                    } else {
                        1.0
                    }
                })
        });

        if element.properties.is_empty() && encoding == Encoding::Binary {
            // Records of no bytes: nothing to read, however many the header claims.
            continue;
        }
        for record in 0..element.count {
            let line = read_record(&mut source, element, record, &mut values, &mut spans, path)?;
            let err = |field: &str, message: String| {
                FileError::parse(path, line, format!("{} {field}", element.name), message)
            };
            if is_vertex {
                let mut p = [0.0f32; 3];
                let mut n = [0.0f32; 3];
                let mut c = [0.0f32; 3];
                let mut uv = [0.0f32; 2];
                for (k, slot) in slots.iter().enumerate() {
                    // Only scalar properties have slots; lists (possibly empty) are skipped.
                    if *slot == VertexSlot::Ignored {
                        continue;
                    }
                    let value = values[spans[k].0];
                    let name = &element.properties[k].name;
                    let finite = |v: f64| -> Result<f32, FileError> {
                        let v = v as f32;
                        if v.is_finite() {
                            Ok(v)
                        } else {
                            Err(err(name, format!("{value} is not a finite number")))
                        }
                    };
                    match *slot {
                        VertexSlot::Position(a) => p[a] = finite(value)?,
                        VertexSlot::Normal(a) => n[a] = finite(value)?,
                        VertexSlot::Colour(a) => c[a] = finite(value * colour_scale[a])?,
                        VertexSlot::Uv(a) => uv[a] = finite(value)?,
                        VertexSlot::Ignored => {}
                    }
                }
                positions.push(p);
                if has_normals {
                    normals.push(n);
                }
                if has_colours {
                    colors.push(c);
                }
                if has_uv {
                    vertex_uvs.push(uv);
                }
            } else if is_face {
                let Some(ip) = index_property else { continue };
                let (start, len) = spans[ip];
                if len < 3 {
                    return Err(err(
                        "vertex_indices",
                        format!("a face needs at least 3 vertices, found {len}"),
                    ));
                }
                let mut idx = Vec::with_capacity(len);
                for &v in &values[start..start + len] {
                    if v < 0.0 || v.fract() != 0.0 || v >= u32::MAX as f64 {
                        return Err(err("vertex_indices", format!("{v} is not a vertex index")));
                    }
                    idx.push(v as u32);
                }
                let uv = uv_property
                    .map(|up| spans[up])
                    .filter(|&(_, l)| l == 2 * len)
                    .map(|(s, _)| &values[s..s + 2 * len]);
                faces_have_uv &= uv.is_some();
                for k in 1..len - 1 {
                    triangles.push([idx[0], idx[k], idx[k + 1]]);
                    if let Some(uv) = uv {
                        for c in [0, k, k + 1] {
                            corner_uvs.push([uv[2 * c] as f32, uv[2 * c + 1] as f32]);
                        }
                    }
                }
            }
        }
        if is_vertex {
            vertices_seen = true;
        }
    }

    let n = positions.len();
    if let Some((t, tri)) = triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
    {
        return Err(FileError::invalid(
            path,
            format!(
                "triangle {t} refers to vertex {} of only {n}",
                tri.iter().max().unwrap_or(&0)
            ),
        ));
    }
    let mut mesh = Mesh::new(positions, triangles);
    if !colors.is_empty() {
        mesh.colors = Some(colors);
    }
    if !normals.is_empty() {
        mesh.normals = Some(normals);
    }
    if uv_property_present(&elements) && faces_have_uv && !mesh.triangles.is_empty() {
        if corner_uvs
            .iter()
            .any(|c| !c[0].is_finite() || !c[1].is_finite())
        {
            return Err(FileError::invalid(
                path,
                "a face texcoord is not a finite number",
            ));
        }
        let triangles = (0..mesh.triangles.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        mesh.uvs = Some(TexCoords {
            coords: corner_uvs,
            triangles,
        });
    } else if !vertex_uvs.is_empty() {
        mesh.uvs = Some(TexCoords {
            coords: vertex_uvs,
            triangles: mesh.triangles.clone(),
        });
    }
    if let Some(name) = header.lines().find_map(|l| {
        l.trim_end_matches('\r')
            .strip_prefix("comment TextureFile ")
            .map(str::trim)
    }) {
        mesh.texture = Some(path.parent().unwrap_or(Path::new("")).join(name));
    }
    Ok(mesh)
}

fn uv_property_present(elements: &[Element]) -> bool {
    elements.iter().filter(|e| e.name == "face").any(|e| {
        e.properties
            .iter()
            .any(|p| p.name == "texcoord" && p.list.is_some())
    })
}

/// `(end of the header text, start of the data)`.
fn find_header_end(bytes: &[u8]) -> Option<(usize, usize)> {
    let marker = b"end_header";
    let mut from = 0;
    while let Some(pos) = bytes[from..]
        .windows(marker.len())
        .position(|w| w == marker)
    {
        let at = from + pos;
        let at_line_start = at == 0 || bytes[at - 1] == b'\n';
        let mut end = at + marker.len();
        while end < bytes.len() && (bytes[end] == b' ' || bytes[end] == b'\t') {
            end += 1;
        }
        if at_line_start {
            if bytes[end..].starts_with(b"\r\n") {
                return Some((at, end + 2));
            }
            if bytes[end..].starts_with(b"\n") {
                return Some((at, end + 1));
            }
            if end == bytes.len() {
                return Some((at, end));
            }
        }
        from = at + 1;
    }
    None
}

fn parse_header(header: &str, path: &Path) -> Result<(Encoding, Vec<Element>, usize), FileError> {
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut lines = 0;
    for (i, raw) in header.split('\n').enumerate() {
        let line_no = i + 1;
        lines = line_no;
        let line = raw.trim_end_matches('\r');
        let err = |field: &str, message: String| FileError::parse(path, line_no, field, message);
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if i == 0 {
            if line.trim() != "ply" {
                return Err(err("magic", "the file does not start with `ply`".into()));
            }
            continue;
        }
        match tokens.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                encoding = Some(match tokens.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Binary,
                    Some("binary_big_endian") => {
                        return Err(err(
                            "format",
                            "binary big endian PLY is not supported; convert it to little endian or ASCII".into(),
                        ));
                    }
                    other => {
                        return Err(err("format", format!("unknown format {other:?}")));
                    }
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) = (tokens.get(1), tokens.get(2)) else {
                    return Err(err("element", "expected `element <name> <count>`".into()));
                };
                let count = count
                    .parse()
                    .map_err(|_| err("element count", format!("`{count}` is not a count")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            Some("property") => {
                let Some(element) = elements.last_mut() else {
                    return Err(err("property", "a property before any element".into()));
                };
                let scalar = |name: &str| {
                    Scalar::from_name(name)
                        .ok_or_else(|| err("property type", format!("unknown type `{name}`")))
                };
                let property = match tokens.as_slice() {
                    [_, "list", count, item, name] => Property {
                        name: name.to_string(),
                        list: Some(scalar(count)?),
                        scalar: scalar(item)?,
                    },
                    [_, kind, name] if *kind != "list" => Property {
                        name: name.to_string(),
                        list: None,
                        scalar: scalar(kind)?,
                    },
                    _ => return Err(err("property", format!("cannot read `{line}`"))),
                };
                if property.list.is_some_and(|c| !c.is_integer()) {
                    return Err(err(
                        "property",
                        "a list count must be an integer type".into(),
                    ));
                }
                element.properties.push(property);
            }
            Some(other) => {
                return Err(err("header", format!("unknown header keyword `{other}`")));
            }
        }
    }
    let encoding =
        encoding.ok_or_else(|| FileError::invalid(path, "the PLY header has no `format` line"))?;
    Ok((encoding, elements, lines))
}

/// Reads one record into `values` (lists flattened), with `spans[k]` the
/// `(start, length)` of property `k`. Returns the line (ASCII) or 1-based record
/// number (binary) for error messages.
fn read_record(
    source: &mut Source<'_>,
    element: &Element,
    record: usize,
    values: &mut Vec<f64>,
    spans: &mut Vec<(usize, usize)>,
    path: &Path,
) -> Result<usize, FileError> {
    values.clear();
    spans.clear();
    let truncated = |line: usize, property: &str| {
        FileError::parse(
            path,
            line,
            format!("{} {property}", element.name),
            format!(
                "the file ends inside {} record {} of {}",
                element.name,
                record + 1,
                element.count
            ),
        )
    };
    match source {
        Source::Binary { data, at } => {
            let line = record + 1;
            for p in &element.properties {
                let take = |at: &mut usize, s: Scalar| -> Result<f64, FileError> {
                    let bytes = data
                        .get(*at..*at + s.size())
                        .ok_or_else(|| truncated(line, &p.name))?;
                    *at += s.size();
                    Ok(s.decode(bytes))
                };
                let start = values.len();
                match p.list {
                    None => values.push(take(at, p.scalar)?),
                    Some(count_type) => {
                        let count = take(at, count_type)?;
                        let remaining = data.len().saturating_sub(*at);
                        if count < 0.0 || count * p.scalar.size() as f64 > remaining as f64 {
                            if count < 0.0 {
                                return Err(FileError::parse(
                                    path,
                                    line,
                                    format!("{} {}", element.name, p.name),
                                    format!("negative list length {count}"),
                                ));
                            }
                            return Err(truncated(line, &p.name));
                        }
                        for _ in 0..count as usize {
                            values.push(take(at, p.scalar)?);
                        }
                    }
                }
                spans.push((start, values.len() - start));
            }
            Ok(line)
        }
        Source::Ascii { lines, first_line } => {
            // Blank lines between records are tolerated.
            let (index, text) = loop {
                match lines.next() {
                    Some((i, l)) if l.trim().is_empty() => {
                        let _ = i;
                        continue;
                    }
                    Some(found) => break found,
                    None => {
                        let name = element.properties.first().map_or("", |p| p.name.as_str());
                        return Err(truncated(*first_line + record, name));
                    }
                }
            };
            let line = *first_line + index;
            let mut tokens = text.split_whitespace();
            for p in &element.properties {
                let field = || format!("{} {}", element.name, p.name);
                let mut next = || -> Result<f64, FileError> {
                    let token = tokens.next().ok_or_else(|| {
                        FileError::parse(path, line, field(), "the line ends early")
                    })?;
                    token.parse::<f64>().map_err(|_| {
                        FileError::parse(path, line, field(), format!("`{token}` is not a number"))
                    })
                };
                let start = values.len();
                match p.list {
                    None => values.push(next()?),
                    Some(_) => {
                        let count = next()?;
                        if count < 0.0 || count.fract() != 0.0 || count > text.len() as f64 {
                            return Err(FileError::parse(
                                path,
                                line,
                                field(),
                                format!("{count} is not a plausible list length"),
                            ));
                        }
                        for _ in 0..count as usize {
                            values.push(next()?);
                        }
                    }
                }
                spans.push((start, values.len() - start));
            }
            Ok(line)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vinecs-ply-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn coloured_mesh() -> Mesh {
        let k = |i: u8| i as f32 / 255.0;
        Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.5, 0.0, 0.0],
                [1.0, 1.0, -0.25],
                [0.0, 1.0, 1e-7],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            colors: Some(vec![
                [k(0), k(10), k(255)],
                [k(1), k(2), k(3)],
                [k(128); 3],
                [k(77); 3],
            ]),
            normals: Some(vec![
                [0.0, 0.0, 1.0],
                [0.0, 1.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.6, 0.8, 0.0],
            ]),
            uvs: Some(TexCoords {
                coords: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
                triangles: vec![[0, 1, 2], [0, 2, 3]],
            }),
            texture: None,
        }
    }

    #[test]
    fn ascii_and_binary_round_trips() {
        let dir = temp_dir("round-trip");
        for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
            let path = dir.join(format!("{format:?}.ply"));
            let mut mesh = coloured_mesh();
            mesh.texture = Some(dir.join("tex.png"));
            write_ply(&path, &mesh, format).unwrap();
            assert_eq!(read_ply(&path).unwrap(), mesh, "{format:?}");

            // Seamed UVs go per corner; compare the UV seen at each corner.
            let mut seamed = coloured_mesh();
            seamed.uvs = Some(TexCoords {
                coords: vec![[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.7, 0.1]],
                triangles: vec![[0, 1, 2], [3, 2, 1]],
            });
            write_ply(&path, &seamed, format).unwrap();
            let back = read_ply(&path).unwrap();
            let corner_uvs = |m: &Mesh| {
                let uv = m.uvs.as_ref().unwrap();
                uv.triangles
                    .iter()
                    .flat_map(|t| t.map(|i| uv.coords[i as usize]))
                    .collect::<Vec<_>>()
            };
            assert_eq!(corner_uvs(&back), corner_uvs(&seamed));
            assert_eq!(back.positions, seamed.positions);
            assert_eq!(back.colors, seamed.colors);

            let bare = Mesh::new(seamed.positions.clone(), seamed.triangles.clone());
            write_ply(&path, &bare, format).unwrap();
            assert_eq!(read_ply(&path).unwrap(), bare);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn quads_doubles_float_colours_and_other_elements() {
        let text = "ply\r\nformat ascii 1.0\r\ncomment x\r\nelement vertex 4\r\n\
            property double x\r\nproperty double y\r\nproperty double z\r\n\
            property float red\r\nproperty float green\r\nproperty float blue\r\nproperty uchar alpha\r\n\
            element face 1\r\nproperty list uchar uint vertex_index\r\n\
            element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\nend_header\r\n\
            0 0 0 1 0 0 255\r\n1 0 0 0 1 0 255\r\n1 1 0 0 0 1 255\r\n0 1 0 .5 .5 .5 255\r\n\
            4 0 1 2 3\r\n0 1\r\n";
        let mesh = parse_ply(text.as_bytes(), Path::new("q.ply")).unwrap();
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(mesh.colors.unwrap()[3], [0.5; 3]);
        assert!(mesh.normals.is_none() && mesh.uvs.is_none());
    }

    fn binary_triangle(format: &str) -> Vec<u8> {
        let mut bytes = format!(
            "ply\nformat {format} 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
             property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        )
        .into_bytes();
        for p in [[0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for c in p {
                bytes.extend(c.to_le_bytes());
            }
        }
        bytes.push(3);
        for i in [0i32, 1, 2] {
            bytes.extend(i.to_le_bytes());
        }
        bytes
    }

    #[test]
    fn errors_name_element_record_and_field() {
        let path = Path::new("bad.ply");
        let good = binary_triangle("binary_little_endian");
        assert_eq!(parse_ply(&good, path).unwrap().triangles, vec![[0, 1, 2]]);

        let err = parse_ply(&binary_triangle("binary_big_endian"), path).unwrap_err();
        assert!(err.to_string().contains("big endian"), "{err}");

        // Cut inside the second vertex.
        let header_len = good.len() - 3 * 12 - 13;
        let err = parse_ply(&good[..header_len + 12 + 5], path).unwrap_err();
        let shown = err.to_string();
        assert!(shown.contains("bad.ply:2: vertex y"), "{shown}");
        assert!(shown.contains("vertex record 2 of 3"), "{shown}");
        // Cut inside the face list.
        let err = parse_ply(&good[..good.len() - 2], path).unwrap_err();
        assert!(err.to_string().contains("face vertex_indices"), "{err}");
        assert!(err.to_string().contains("face record 1 of 1"), "{err}");

        let ascii = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
            property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
            0 0 0\n1 oops 0\n3 0 1 1\n";
        let shown = parse_ply(ascii.as_bytes(), path).unwrap_err().to_string();
        assert!(shown.contains("bad.ply:11: vertex y"), "{shown}");
        let shown = parse_ply(
            ascii
                .replace("oops", "0")
                .replace("3 0 1 1", "3 0 1 7")
                .as_bytes(),
            path,
        )
        .unwrap_err()
        .to_string();
        assert!(shown.contains("vertex 7"), "{shown}");
        let shown = parse_ply(ascii.replace("oops", "nan").as_bytes(), path)
            .unwrap_err()
            .to_string();
        assert!(shown.contains("bad.ply:11: vertex y"), "{shown}");
        assert!(parse_ply(b"not a ply", path).is_err());
        // An empty list among vertex properties is skipped, not indexed.
        let listed = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float junk\n\
            property float x\nproperty float y\nproperty float z\nend_header\n0 1 2 3\n";
        assert_eq!(
            parse_ply(listed, path).unwrap().positions,
            vec![[1.0, 2.0, 3.0]]
        );
        let listed =
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
            property float z\nproperty list uchar float junk\nend_header\n1 2 3 0\n";
        assert_eq!(
            parse_ply(listed, path).unwrap().positions,
            vec![[1.0, 2.0, 3.0]]
        );
        // A huge element of empty records must not spin.
        let empty = b"ply\nformat binary_little_endian 1.0\nelement junk 18446744073709551615\nend_header\n";
        assert_eq!(parse_ply(empty, path).unwrap(), Mesh::default());
        let empty = b"ply\nformat ascii 1.0\nelement junk 18446744073709551615\nend_header\n";
        assert!(parse_ply(empty, path).is_err());
        assert!(parse_ply(&good[..40], path).is_err());
    }
}
