//! Random bytes and random line mutations of the real files never make a reader panic.

mod common;

use proptest::prelude::*;
use std::path::Path;
use std::sync::OnceLock;
use vinecs_skeleton::bvh::parse_bvh;
use vinecs_skeleton::skeletool::*;
use vinecs_skeleton::{PoseEncoding, Skeleton};

struct Samples {
    skeleton: String,
    motion: String,
    rest: String,
    skin: String,
    character: String,
    bvh: String,
    parsed: Skeleton,
}

fn head(text: &str, n: usize) -> String {
    text.lines().take(n).map(|l| format!("{l}\n")).collect()
}

fn samples() -> Option<&'static Samples> {
    static S: OnceLock<Option<Samples>> = OnceLock::new();
    S.get_or_init(|| {
        let d = common::data_dir()?;
        let r = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
        let skeleton = r("ddc/ddc.skeleton");
        let parsed = parse_skeleton(&skeleton, Path::new("ddc.skeleton")).unwrap();
        Some(Samples {
            parsed,
            skeleton,
            motion: head(&r("ddc/poseAngles.motion"), 200),
            rest: r("ddc/ddc.motion"),
            skin: head(&r("ddc/ddc.skin"), 200),
            character: r("ddc/ddc.character"),
            bvh: head(&r("motion/cmu_01_01.bvh"), 200),
        })
    })
    .as_ref()
}

/// Runs every reader (and FK on what parses) on `text`; only panics matter.
fn exercise(text: &str, skeleton: &Skeleton) {
    let p = Path::new("fuzz.txt");
    if let Ok(s) = parse_skeleton(text, p) {
        let pose = s.zero_pose();
        let _ = s.global_transforms(&pose);
        for e in [
            PoseEncoding::Dofs,
            PoseEncoding::Angles,
            PoseEncoding::Rotation6d,
        ] {
            let _ = s.pose_features(&pose, e);
        }
    }
    if let Ok(m) = parse_motion(text, p) {
        let _ = skeleton.global_transforms_batch(&m);
    }
    let _ = parse_skin(text, p, skeleton);
    let _ = parse_character(text, p);
    if let Ok(b) = parse_bvh(text, p) {
        let _ = b.infer_units_to_metres();
        if let Ok((s, m)) = b.to_skeleton(0.01) {
            if let Some(f) = m.get(0) {
                let _ = s.global_transforms(f);
            }
            let _ = s.pose_feature_count(PoseEncoding::Rotation6d);
        }
    }
}

#[derive(Debug, Clone)]
enum Op {
    Delete(usize),
    Duplicate(usize),
    Swap(usize, usize),
    Garbage(usize, usize, String),
    Truncate(usize),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        any::<usize>().prop_map(Op::Delete),
        any::<usize>().prop_map(Op::Duplicate),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Op::Swap(a, b)),
        (
            any::<usize>(),
            any::<usize>(),
            prop_oneof![
                Just("nan".to_string()),
                Just("-1".to_string()),
                Just("99999999999999999999".to_string()),
                Just("1e400".to_string()),
                Just("}".to_string()),
                Just("{".to_string()),
                Just("End".to_string()),
                Just("joints: 3".to_string()),
                Just("CHANNELS 7".to_string()),
                "[ -~]{0,8}".prop_map(|s| s),
            ]
        )
            .prop_map(|(a, b, g)| Op::Garbage(a, b, g)),
        any::<usize>().prop_map(Op::Truncate),
    ]
}

fn mutate(text: &str, ops: &[Op]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for o in ops {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match o {
            Op::Delete(i) => {
                lines.remove(i % n);
            }
            Op::Duplicate(i) => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            Op::Swap(a, b) => lines.swap(a % n, b % n),
            Op::Garbage(i, k, g) => {
                let mut toks: Vec<String> = lines[i % n]
                    .split_whitespace()
                    .map(str::to_string)
                    .collect();
                if toks.is_empty() {
                    toks.push(g.clone());
                } else {
                    let m = toks.len();
                    toks[k % m] = g.clone();
                }
                lines[i % n] = toks.join(" ");
            }
            Op::Truncate(i) => {
                let l = &mut lines[i % n];
                let cut = i % (l.len() + 1);
                let cut = (0..=cut)
                    .rev()
                    .find(|&c| l.is_char_boundary(c))
                    .unwrap_or(0);
                l.truncate(cut);
                lines.truncate(i % n + 1);
            }
        }
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        exercise(&text, &Skeleton::default());
        for header in ["Skeletool Skeleton Definition V1.0\n", "Skeletool Motion File V1.0\n",
                       "Skeletool character skinning file V1.0\nbones:\n", "HIERARCHY\n",
                       "skeletool character file v1.0\n"] {
            exercise(&format!("{header}{text}"), &Skeleton::default());
        }
    }

    #[test]
    fn mutated_real_files_never_panic(which in 0usize..6, ops in proptest::collection::vec(op(), 1..6)) {
        let Some(s) = samples() else { return Ok(()) };
        let base = [&s.skeleton, &s.motion, &s.rest, &s.skin, &s.character, &s.bvh][which];
        exercise(&mutate(base, &ops), &s.parsed);
    }
}
