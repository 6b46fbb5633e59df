//! Named presets of the generator: `tiny` (tests), `default` (the demo), `skirt`
//! (loose clothing), `ddc` (the real ddc character from the shared test data), and
//! `default-*` / `skirt-*` driven by a real motion clip of the shared data retargeted
//! onto the procedural skeleton (`cmu`, `walk`, `sword`).

use crate::SynthCharacter;
use crate::capture::{MotionSpec, SynthError, SynthOptions};
use crate::deform::{CorrectiveOptions, Deformation};
use crate::motion::MotionOptions;
use crate::noise::NoiseOptions;
use crate::render::{BackgroundKind, Lighting};
use crate::rig_cameras::{RigLayout, RigOptions};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    Tiny,
    Default,
    Skirt,
    Ddc,
    #[serde(rename = "default-cmu")]
    DefaultCmu,
    #[serde(rename = "skirt-cmu")]
    SkirtCmu,
    #[serde(rename = "default-walk")]
    DefaultWalk,
    #[serde(rename = "skirt-walk")]
    SkirtWalk,
    #[serde(rename = "default-sword")]
    DefaultSword,
    #[serde(rename = "skirt-sword")]
    SkirtSword,
}

/// The shared clips the real-motion presets retarget (under `<data>/motion/`).
pub const CLIPS: [(&str, &str); 3] = [
    ("cmu", "cmu_01_01.bvh"),
    ("walk", "mocapbank_walk.bvh"),
    ("sword", "sword_attack.bvh"),
];

/// The part of a clip the real-motion presets train on; the test frames come from the rest.
pub const CLIP_TRAIN_FRACTION: f64 = 0.7;

/// How far (metres) the root of a real-motion preset may travel from its first frame.
pub const CLIP_MAX_TRAVEL: f64 = 0.6;

impl Preset {
    pub const ALL: [Preset; 10] = [
        Preset::Tiny,
        Preset::Default,
        Preset::Skirt,
        Preset::Ddc,
        Preset::DefaultCmu,
        Preset::SkirtCmu,
        Preset::DefaultWalk,
        Preset::SkirtWalk,
        Preset::DefaultSword,
        Preset::SkirtSword,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Tiny => "tiny",
            Preset::Default => "default",
            Preset::Skirt => "skirt",
            Preset::Ddc => "ddc",
            Preset::DefaultCmu => "default-cmu",
            Preset::SkirtCmu => "skirt-cmu",
            Preset::DefaultWalk => "default-walk",
            Preset::SkirtWalk => "skirt-walk",
            Preset::DefaultSword => "default-sword",
            Preset::SkirtSword => "skirt-sword",
        }
    }

    /// `(skirt, clip file)` of a real-motion preset, `None` for the others.
    pub fn clip(self) -> Option<(bool, &'static str)> {
        let (skirt, key) = match self {
            Preset::DefaultCmu => (false, "cmu"),
            Preset::SkirtCmu => (true, "cmu"),
            Preset::DefaultWalk => (false, "walk"),
            Preset::SkirtWalk => (true, "walk"),
            Preset::DefaultSword => (false, "sword"),
            Preset::SkirtSword => (true, "sword"),
            _ => return None,
        };
        CLIPS
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, file)| (skirt, *file))
    }
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
                format!("unknown preset `{s}` ({})", names.join(", "))
            })
    }
}

/// Which character a capture shows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CharacterSpec {
    /// The built-in procedural character.
    Procedural { skirt: bool, target_vertices: usize },
    /// A Skeletool `.character` file (skeleton, OBJ mesh in mm, skin, rest pose).
    File(PathBuf),
}

/// The shared test data folder: `data` if given, else `$VINECS_TEST_DATA`, else
/// `../shared/data` (relative to the working directory), else `/work/shared/data`.
pub fn data_dir(data: Option<&Path>) -> PathBuf {
    if let Some(d) = data {
        return d.to_path_buf();
    }
    if let Some(d) = std::env::var_os("VINECS_TEST_DATA") {
        return PathBuf::from(d);
    }
    let rel = PathBuf::from("../shared/data");
    if rel.is_dir() {
        return rel;
    }
    PathBuf::from("/work/shared/data")
}

fn random(frames: usize, options: MotionOptions) -> MotionSpec {
    MotionSpec::Random { frames, options }
}

/// The options and character of a preset. `data` is the shared data folder (`ddc` and
/// the real-motion presets use it; a missing file is reported when the motion is built).
pub fn preset(preset: Preset, data: Option<&Path>) -> (SynthOptions, CharacterSpec) {
    let motion = MotionOptions::default();
    let base = SynthOptions {
        preset: preset.name().into(),
        name: format!("synthetic-{}", preset.name()),
        seed: 1,
        rig: RigOptions::default(),
        train: random(200, motion.clone()),
        test: random(
            50,
            MotionOptions {
                ease_in: 0,
                ..motion.clone()
            },
        ),
        // Soft tissue keeps its volume under twist (no LBS candy wrapper) and bulges when
        // flexed: DQS plus pose-space correctives.
        deformation: Deformation::CorrectivesDqs,
        correctives: CorrectiveOptions::default(),
        noise: NoiseOptions::default(),
        lighting: Lighting::default(),
        background: BackgroundKind::Color([0.12, 0.13, 0.15]),
        labels_all_frames: true,
        bvh: false,
        mask_coverage: 4,
    };
    match preset {
        Preset::Tiny => {
            let m = MotionOptions {
                amplitude: 0.9,
                period_frames: 8.0,
                ease_in: 2,
                ..motion
            };
            (
                SynthOptions {
                    rig: RigOptions {
                        views: 4,
                        width: 96,
                        height: 72,
                        layout: RigLayout::Ring,
                        ..RigOptions::default()
                    },
                    train: random(8, m.clone()),
                    test: random(4, MotionOptions { ease_in: 0, ..m }),
                    lighting: Lighting {
                        shadow_map_size: 256,
                        ..Lighting::default()
                    },
                    ..base
                },
                CharacterSpec::Procedural {
                    skirt: false,
                    target_vertices: 800,
                },
            )
        }
        Preset::Default => (
            base,
            CharacterSpec::Procedural {
                skirt: false,
                target_vertices: 2500,
            },
        ),
        Preset::Skirt => (
            base,
            CharacterSpec::Procedural {
                skirt: true,
                target_vertices: 2500,
            },
        ),
        Preset::DefaultCmu
        | Preset::SkirtCmu
        | Preset::DefaultWalk
        | Preset::SkirtWalk
        | Preset::DefaultSword
        | Preset::SkirtSword => {
            let (skirt, file) = preset.clip().expect("a real-motion preset");
            let path = data_dir(data).join("motion").join(file);
            // Train and test from different parts of the clip: the first 70 % and the rest.
            let part = |from: f64, to: f64, frames: usize| MotionSpec::Clip {
                path: path.clone(),
                from,
                to,
                frames,
                max_travel: Some(CLIP_MAX_TRAVEL),
            };
            (
                SynthOptions {
                    train: part(0.0, CLIP_TRAIN_FRACTION, base.train.frames()),
                    test: part(CLIP_TRAIN_FRACTION, 1.0, base.test.frames()),
                    ..base
                },
                CharacterSpec::Procedural {
                    skirt,
                    target_vertices: 2500,
                },
            )
        }
        Preset::Ddc => {
            let ddc = data_dir(data).join("ddc");
            let angles = ddc.join("poseAngles.motion");
            (
                SynthOptions {
                    // Every 4th frame of 0..800: the first 200 frames alone barely move
                    // (59 % of the test frames' DOF values lie outside their range).
                    train: MotionSpec::File {
                        path: angles.clone(),
                        start: 0,
                        end: 800,
                        stride: 4,
                    },
                    test: MotionSpec::File {
                        path: angles,
                        start: 800,
                        end: 850,
                        stride: 1,
                    },
                    ..base
                },
                CharacterSpec::File(ddc.join("ddc.character")),
            )
        }
    }
}

/// Loads the character a spec names: the procedural character
/// ([`crate::character::procedural_character`], colour-noise seed 1) or a Skeletool
/// `.character` ([`crate::character::character_from_files`]).
pub fn load_character(spec: &CharacterSpec) -> Result<SynthCharacter, SynthError> {
    use crate::character::{CharacterOptions, Variant, character_from_files, procedural_character};
    match spec {
        CharacterSpec::Procedural {
            skirt,
            target_vertices,
        } => Ok(procedural_character(&CharacterOptions {
            variant: if *skirt {
                Variant::Skirt
            } else {
                Variant::Default
            },
            target_vertices: *target_vertices,
            ..CharacterOptions::default()
        })),
        CharacterSpec::File(path) => {
            character_from_files(path).map_err(|e| SynthError::Invalid(e.to_string()))
        }
    }
}
