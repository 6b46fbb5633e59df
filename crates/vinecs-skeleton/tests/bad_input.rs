//! Truncated and malformed files give errors naming the file, line and field.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use vinecs_skeleton::FileError;
use vinecs_skeleton::bvh::parse_bvh;
use vinecs_skeleton::skeletool::*;

fn assert_parse_error(
    r: Result<impl std::fmt::Debug, FileError>,
    path: &Path,
    line: usize,
    field: &str,
) {
    match r {
        Err(FileError::Parse {
            path: p,
            line: l,
            field: f,
            message,
        }) => {
            assert_eq!(p, path);
            assert_eq!((l, f.as_str()), (line, field), "message: {message}");
            let shown = FileError::parse(&p, l, f, message).to_string();
            assert!(
                shown.contains(&format!("{}:{line}", path.display())),
                "{shown}"
            );
        }
        Err(other) => panic!("expected a parse error at line {line} ({field}), got {other:?}"),
        Ok(_) => panic!("expected a parse error at line {line} ({field}), got Ok"),
    }
}

fn lines(text: &str, n: usize) -> String {
    text.lines().take(n).map(|l| format!("{l}\n")).collect()
}

fn replace_line(text: &str, line: usize, f: impl Fn(&str) -> String) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == line {
                f(l) + "\n"
            } else {
                format!("{l}\n")
            }
        })
        .collect()
}

fn read(d: &Path, f: &str) -> (PathBuf, String) {
    let p = d.join(f);
    let t = std::fs::read_to_string(&p).unwrap();
    (p, t)
}

#[test]
fn skeleton_errors() {
    let Some(d) = ddc() else { return };
    let (p, t) = read(&d, "ddc.skeleton");
    // Truncated inside the joints section.
    assert_parse_error(parse_skeleton(&lines(&t, 100), &p), &p, 101, "joint");
    // Truncated inside a DOF block.
    assert_parse_error(parse_skeleton(&lines(&t, 280), &p), &p, 281, "dof target");
    // A bad number.
    let bad = replace_line(&t, 10, |l| l.replace("52.3472", "52.3x72"));
    assert_parse_error(parse_skeleton(&bad, &p), &p, 10, "joint offset y");
    // An unknown parent.
    let bad = replace_line(&t, 10, |l| l.replace("GlobalScale", "NoSuchJoint"));
    assert_parse_error(parse_skeleton(&bad, &p), &p, 10, "joint parent");
    // A bad joint type.
    let bad = replace_line(&t, 10, |l| l.replace("revolute", "spherical"));
    assert_parse_error(parse_skeleton(&bad, &p), &p, 10, "joint type");
    // Bad limits.
    let bad = replace_line(&t, 302, |_| "      limits -0.55".into());
    assert_parse_error(parse_skeleton(&bad, &p), &p, 302, "dof limits");
    // Wrong header.
    assert_parse_error(parse_skeleton("Something else\n", &p), &p, 1, "header");
    assert_parse_error(parse_skeleton("", &p), &p, 1, "header");
    // A cycle is reported as an invalid file.
    let bad = replace_line(&t, 3, |l| l.replace("none", "GlobalScale"));
    assert!(matches!(
        parse_skeleton(&bad, &p),
        Err(FileError::Invalid { .. })
    ));
}

#[test]
fn motion_errors() {
    let Some(d) = ddc() else { return };
    let (p, t) = read(&d, "poseAngles.motion");
    // The last frame loses its last four values.
    let cut = replace_line(&lines(&t, 50), 50, |l| {
        let t: Vec<&str> = l.split_ascii_whitespace().collect();
        t[..t.len() - 4].join(" ")
    });
    assert_parse_error(parse_motion(&cut, &p), &p, 50, "frame");
    let bad = replace_line(&t, 7, |l| l.replacen("0.", "nan", 1));
    let e = parse_motion(&bad, &p).unwrap_err().to_string();
    assert!(e.contains(":7: dof "), "{e}");
    let bad = replace_line(&t, 4, |l| format!("x{}", l.trim_start()));
    assert_parse_error(parse_motion(&bad, &p), &p, 4, "frame id");
    assert_parse_error(
        parse_motion("Skeletool Skeleton Definition V1.0\n", &p),
        &p,
        1,
        "header",
    );
}

#[test]
fn skin_errors() {
    let Some(d) = ddc() else { return };
    let s = read_skeleton(&d.join("ddc.skeleton")).unwrap();
    let (p, t) = read(&d, "ddc.skin");
    assert_parse_error(parse_skin(&lines(&t, 3), &p, &s), &p, 4, "vertex weights");
    let bad = replace_line(&t, 3, |l| l.replace("Spine3", "Tail"));
    assert_parse_error(parse_skin(&bad, &p, &s), &p, 3, "bone names");
    let set_token = |l: &str, k: usize, v: &str| {
        let mut t: Vec<&str> = l.split_ascii_whitespace().collect();
        t[k] = v;
        t.join(" ")
    };
    let bad = replace_line(&t, 10, |l| set_token(l, 3, "400"));
    assert_parse_error(parse_skin(&bad, &p, &s), &p, 10, "bone index");
    // Vertex 5: a negative weight (keeping the glued index), then a weight without it.
    let bad = replace_line(&t, 10, |l| set_token(l, 4, "-0.55"));
    assert_parse_error(parse_skin(&bad, &p, &s), &p, 10, "weight");
    let bad = replace_line(&t, 10, |l| set_token(l, 4, "0.3"));
    assert_parse_error(parse_skin(&bad, &p, &s), &p, 10, "weight");
    let bad = replace_line(&t, 12, |l| set_token(l, 0, "9"));
    assert_parse_error(parse_skin(&bad, &p, &s), &p, 12, "vertex index");
    let bad = replace_line(&t, 10, |l| format!("{l} 3"));
    assert_parse_error(parse_skin(&bad, &p, &s), &p, 10, "vertex weights");
}

#[test]
fn character_errors() {
    let Some(d) = ddc() else { return };
    let (p, t) = read(&d, "ddc.character");
    assert!(matches!(
        parse_character(&lines(&t, 7), &p),
        Err(FileError::Invalid { .. })
    ));
    assert_parse_error(parse_character(&lines(&t, 8), &p), &p, 9, "pose");
    let bad = replace_line(&t, 4, |_| "texture".into());
    assert_parse_error(parse_character(&bad, &p), &p, 4, "key");
    // A character naming a missing file fails with an I/O error naming it.
    let dir = scratch("character");
    let c = dir.join("x.character");
    std::fs::write(&c, t.replace("ddc.skeleton", "missing.skeleton")).unwrap();
    match read_character(&c) {
        Err(FileError::Io { path, .. }) => assert!(path.ends_with("missing.skeleton")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bvh_errors() {
    let Some(d) = motion_dir() else { return };
    let (p, t) = read(&d, "mocapbank_walk.bvh");
    // Truncated in the motion section: fewer frames than declared.
    let n = t.lines().count();
    assert_parse_error(parse_bvh(&lines(&t, 200), &p), &p, 201, "frame");
    // Truncated in the hierarchy.
    assert_parse_error(parse_bvh(&lines(&t, 40), &p), &p, 41, "hierarchy");
    // A bad channel name.
    let bad = replace_line(&t, 5, |l| l.replace("Zrotation", "Wrotation"));
    assert_parse_error(parse_bvh(&bad, &p), &p, 5, "channel");
    // A bad value in a frame.
    let bad = replace_line(&t, n - 3, |l| l.replacen('.', "..", 1));
    let e = parse_bvh(&bad, &p).unwrap_err().to_string();
    assert!(e.contains(&format!(":{}: channel", n - 3)), "{e}");
    // A bad offset.
    let bad = replace_line(&t, 8, |l| l.replace("10.2870", "ten"));
    assert_parse_error(parse_bvh(&bad, &p), &p, 8, "joint offset");
    // Missing Frames line.
    let bad = replace_line(&t, 118, |_| "Framez: 455".into());
    assert_parse_error(parse_bvh(&bad, &p), &p, 118, "Frames");
}
