//! The capture manifest: a TOML file naming cameras, skeleton, motion, image and
//! mask path patterns and the train/test frame ranges (documented in docs/formats.md).
//!
//! ```toml
//! format = "vinecs-capture"
//! version = 1
//! name = "default"
//! cameras = "cameras.json"                  # or a Skeletool .calibration
//! skeleton = "skeleton.skeleton"            # or a .bvh
//! motion = "motion.motion"                  # or a .bvh; frame f = row f
//! images = "images/{camera}/{frame:04}.png"
//! masks = "masks/{camera}/{frame:04}.png"
//! labels = "labels/{camera}/{frame:04}.png" # optional
//! truth = "gt/{frame:06}.ply"               # optional: ground-truth mesh per frame
//! truth_template = "gt/template.ply"        # optional: ground-truth canonical mesh
//! canonical_frame = 0
//! [frames]
//! train = "0..200"                          # half-open
//! test = "200..250"
//! ```

use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;
use vinecs_geometry::io::{read_text, write_atomic};

const FORMAT: &str = "vinecs-capture";

/// Frame numbers must be below this (about 9 hours at 30 fps). It bounds what a
/// manifest or a `--frames` range can ask for, so a typo like `8..1000000000` is an
/// error, not an 8 GB allocation.
pub const MAX_FRAMES: usize = 1_000_000;

/// A half-open range of frame indices `start..end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    pub start: usize,
    pub end: usize,
}

impl FrameRange {
    /// Number of frames in the range.
    pub fn len(&self) -> usize {
        self.end.saturating_sub(self.start)
    }

    /// True for an empty range.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The frame indices of the range.
    pub fn frames(&self) -> std::ops::Range<usize> {
        self.start..self.end
    }
}

impl fmt::Display for FrameRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}..{}", self.start, self.end)
    }
}

impl std::str::FromStr for FrameRange {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (a, b) = s
            .split_once("..")
            .ok_or_else(|| format!("`{s}` is not a range like 0..200"))?;
        let parse = |t: &str| {
            t.trim()
                .parse::<usize>()
                .map_err(|_| format!("`{t}` in `{s}` is not a frame number"))
        };
        let (start, end) = (parse(a)?, parse(b)?);
        if end <= start {
            return Err(format!("range `{s}` is empty"));
        }
        if end > MAX_FRAMES {
            return Err(format!(
                "range `{s}` ends beyond the limit of {MAX_FRAMES} frames"
            ));
        }
        Ok(FrameRange { start, end })
    }
}

/// A path pattern with `{camera}` and `{frame}` (or `{frame:0N}`, zero-padded) holes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PathPattern {
    text: String,
    pieces: Vec<Piece>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
enum Piece {
    Literal(String),
    Camera,
    Frame { width: usize },
}

impl PathPattern {
    /// Parses a pattern, rejecting unknown placeholders and unbalanced braces.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut pieces = Vec::new();
        let mut rest = text;
        while let Some(open) = rest.find('{') {
            if open > 0 {
                pieces.push(Piece::Literal(rest[..open].to_string()));
            }
            let close = rest[open..]
                .find('}')
                .ok_or_else(|| format!("unclosed `{{` in `{text}`"))?
                + open;
            let hole = &rest[open + 1..close];
            pieces.push(match hole {
                "camera" => Piece::Camera,
                "frame" => Piece::Frame { width: 0 },
                _ => match hole.strip_prefix("frame:0").and_then(|w| w.parse::<usize>().ok()) {
                    Some(width) if width <= 12 => Piece::Frame { width },
                    _ => return Err(format!("unknown placeholder `{{{hole}}}` in `{text}` (use {{camera}}, {{frame}} or {{frame:04}})")),
                },
            });
            rest = &rest[close + 1..];
        }
        if rest.contains('}') {
            return Err(format!("unmatched `}}` in `{text}`"));
        }
        if !rest.is_empty() {
            pieces.push(Piece::Literal(rest.to_string()));
        }
        Ok(PathPattern {
            text: text.to_string(),
            pieces,
        })
    }

    /// The pattern as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// True when the pattern names frames, so each frame has its own file.
    pub fn has_frame(&self) -> bool {
        self.pieces.iter().any(|p| matches!(p, Piece::Frame { .. }))
    }

    /// True when the pattern names cameras.
    pub fn has_camera(&self) -> bool {
        self.pieces.iter().any(|p| matches!(p, Piece::Camera))
    }

    /// The relative path for one camera and frame.
    pub fn expand(&self, camera: &str, frame: usize) -> String {
        let mut out = String::new();
        for piece in &self.pieces {
            match piece {
                Piece::Literal(s) => out.push_str(s),
                Piece::Camera => out.push_str(camera),
                Piece::Frame { width } => out.push_str(&format!("{frame:0width$}")),
            }
        }
        out
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestFile {
    format: String,
    version: u32,
    name: Option<String>,
    cameras: String,
    skeleton: String,
    motion: String,
    images: String,
    masks: String,
    labels: Option<String>,
    truth: Option<String>,
    truth_template: Option<String>,
    #[serde(default)]
    canonical_frame: usize,
    frames: FramesFile,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FramesFile {
    train: String,
    test: Option<String>,
}

/// A parsed capture manifest; paths are resolved against the manifest's folder.
#[derive(Clone, Debug, PartialEq)]
pub struct Manifest {
    /// The manifest file itself.
    pub path: PathBuf,
    /// The folder relative paths are resolved against.
    pub root: PathBuf,
    pub name: String,
    pub cameras: PathBuf,
    pub skeleton: PathBuf,
    pub motion: PathBuf,
    pub images: PathPattern,
    pub masks: PathPattern,
    pub labels: Option<PathPattern>,
    /// Ground-truth mesh of each frame (`.ply` / `.obj`, metres, world frame): a pattern
    /// with a `{frame}` hole and no `{camera}`; see [`Manifest::truth_path`].
    pub truth: Option<PathPattern>,
    /// The ground-truth canonical surface (the true template), if known.
    pub truth_template: Option<PathBuf>,
    /// The frame the template is built from and skinning transforms are relative to.
    pub canonical_frame: usize,
    pub train: FrameRange,
    pub test: Option<FrameRange>,
}

/// The manifest file name inside a capture folder.
pub const MANIFEST_NAME: &str = "capture.toml";

impl Manifest {
    /// Reads a manifest; `path` may be the TOML file or the capture folder holding `capture.toml`.
    pub fn read(path: &Path) -> Result<Self, FileError> {
        let path = if path.is_dir() {
            path.join(MANIFEST_NAME)
        } else {
            path.to_path_buf()
        };
        Self::parse(&read_text(&path)?, &path)
    }

    /// Parses manifest text; `path` names it in errors and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Self, FileError> {
        let file: ManifestFile = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
                .unwrap_or(1);
            FileError::parse(path, line, "manifest", e.message().to_string())
        })?;
        let line_of = |key: &str| {
            text.lines()
                .position(|l| l.trim_start().starts_with(key))
                .map(|i| i + 1)
                .unwrap_or(1)
        };
        let err = |key: &str, msg: String| FileError::parse(path, line_of(key), key, msg);
        if file.format != FORMAT {
            return Err(err(
                "format",
                format!("expected \"{FORMAT}\", found \"{}\"", file.format),
            ));
        }
        if file.version != 1 {
            return Err(err(
                "version",
                format!("unsupported version {}", file.version),
            ));
        }
        let pattern = |key: &str, text: &str| PathPattern::parse(text).map_err(|m| err(key, m));
        let images = pattern("images", &file.images)?;
        let masks = pattern("masks", &file.masks)?;
        let labels = file
            .labels
            .as_deref()
            .map(|l| pattern("labels", l))
            .transpose()?;
        let truth = file
            .truth
            .as_deref()
            .map(|t| {
                let p = pattern("truth", t)?;
                if p.has_camera() || !p.has_frame() {
                    return Err(err(
                        "truth",
                        format!("`{t}` must name the frame (`{{frame}}` or `{{frame:06}}`) and no camera"),
                    ));
                }
                Ok(p)
            })
            .transpose()?;
        if file.canonical_frame >= MAX_FRAMES {
            return Err(err(
                "canonical_frame",
                format!(
                    "frame {} is beyond the limit of {MAX_FRAMES} frames",
                    file.canonical_frame
                ),
            ));
        }
        let train: FrameRange = file.frames.train.parse().map_err(|m| err("train", m))?;
        let test: Option<FrameRange> = file
            .frames
            .test
            .as_deref()
            .map(str::parse)
            .transpose()
            .map_err(|m| err("test", m))?;
        if let Some(test) = test
            && test.start < train.end
            && train.start < test.end
        {
            return Err(err(
                "test",
                format!("test frames {test} overlap train frames {train}"),
            ));
        }
        let root = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(Manifest {
            path: path.to_path_buf(),
            name: file.name.unwrap_or_else(|| {
                root.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
            }),
            cameras: root.join(file.cameras),
            skeleton: root.join(file.skeleton),
            motion: root.join(file.motion),
            images,
            masks,
            labels,
            truth,
            truth_template: file.truth_template.map(|t| root.join(t)),
            canonical_frame: file.canonical_frame,
            train,
            test,
            root,
        })
    }

    /// Writes the manifest atomically, paths relative to its folder.
    pub fn write(&self) -> Result<(), FileError> {
        let rel = |p: &Path| {
            p.strip_prefix(&self.root)
                .unwrap_or(p)
                .to_string_lossy()
                .replace('\\', "/")
        };
        let quote = |s: &str| toml::Value::String(s.to_string()).to_string();
        let mut text = format!(
            "format = \"{FORMAT}\"\nversion = 1\nname = {}\ncameras = {}\nskeleton = {}\nmotion = {}\nimages = {}\nmasks = {}\n",
            quote(&self.name),
            quote(&rel(&self.cameras)),
            quote(&rel(&self.skeleton)),
            quote(&rel(&self.motion)),
            quote(self.images.as_str()),
            quote(self.masks.as_str()),
        );
        if let Some(labels) = &self.labels {
            text += &format!("labels = {}\n", quote(labels.as_str()));
        }
        if let Some(truth) = &self.truth {
            text += &format!("truth = {}\n", quote(truth.as_str()));
        }
        if let Some(t) = &self.truth_template {
            text += &format!("truth_template = {}\n", quote(&rel(t)));
        }
        text += &format!(
            "canonical_frame = {}\n\n[frames]\ntrain = \"{}\"\n",
            self.canonical_frame, self.train
        );
        if let Some(test) = self.test {
            text += &format!("test = \"{test}\"\n");
        }
        write_atomic(&self.path, |w| w.write_all(text.as_bytes()))
    }

    /// The largest frame number the capture uses (canonical, train or test), without
    /// listing them.
    pub fn last_frame(&self) -> usize {
        let mut last = self.canonical_frame.max(self.train.end.saturating_sub(1));
        if let Some(t) = self.test {
            last = last.max(t.end.saturating_sub(1));
        }
        last
    }

    /// The ground-truth mesh of `frame`, when the manifest names them (`truth`); the
    /// file may not exist for every frame.
    pub fn truth_path(&self, frame: usize) -> Option<PathBuf> {
        self.truth
            .as_ref()
            .map(|t| self.root.join(t.expand("", frame)))
    }

    /// The ground-truth mesh of `frame` when it exists: the manifest's `truth` pattern,
    /// else the synthetic captures' `gt/test/frame_NNNN.ply`.
    pub fn truth_file(&self, frame: usize) -> Option<PathBuf> {
        let path = self.truth_path(frame).unwrap_or_else(|| {
            self.root
                .join("gt")
                .join("test")
                .join(format!("frame_{frame:04}.ply"))
        });
        path.is_file().then_some(path)
    }

    /// The ground-truth canonical mesh: the manifest's `truth_template`, else
    /// `gt/template.ply` (what the synthetic captures ship); it may not exist.
    pub fn truth_template_path(&self) -> PathBuf {
        self.truth_template
            .clone()
            .unwrap_or_else(|| self.root.join("gt").join("template.ply"))
    }

    /// Every frame the capture uses: canonical, train and test, sorted, without repeats.
    /// Ranges are capped at [`MAX_FRAMES`] when the manifest is read.
    pub fn used_frames(&self) -> Vec<usize> {
        let mut frames: Vec<usize> = std::iter::once(self.canonical_frame)
            .chain(self.train.frames())
            .chain(self.test.iter().flat_map(|t| t.frames()))
            .collect();
        frames.sort_unstable();
        frames.dedup();
        frames
    }

    /// The image, mask or label file of one camera and frame.
    pub fn frame_path(&self, pattern: &PathPattern, camera: &str, frame: usize) -> PathBuf {
        self.root.join(pattern.expand(camera, frame))
    }

    /// Checks that the cameras, skeleton and motion files exist, that the frame ranges
    /// fit in `motion_frames`, and that every image, mask (and label image, for the
    /// canonical frame) referenced for the given cameras exists. Reports how many files
    /// are missing and names the first few.
    pub fn validate_files(
        &self,
        camera_names: &[String],
        motion_frames: usize,
    ) -> Result<(), FileError> {
        for (what, p) in [
            ("cameras", &self.cameras),
            ("skeleton", &self.skeleton),
            ("motion", &self.motion),
        ] {
            if !p.is_file() {
                return Err(FileError::invalid(
                    &self.path,
                    format!("{what} file {} does not exist", p.display()),
                ));
            }
        }
        for cam in camera_names {
            crate::camera::check_camera_name(cam)
                .map_err(|m| FileError::invalid(&self.cameras, m))?;
        }
        let last = self.last_frame();
        if last >= motion_frames {
            return Err(FileError::invalid(
                &self.path,
                format!(
                    "frame {last} is used but the motion {} has only {motion_frames} frames",
                    self.motion.display()
                ),
            ));
        }
        let mut missing = Vec::new();
        let mut checked = 0usize;
        let mut check = |p: PathBuf| {
            checked += 1;
            if !p.is_file() {
                missing.push(p);
            }
        };
        let used = self.used_frames();
        for cam in camera_names {
            for &frame in &used {
                check(self.frame_path(&self.images, cam, frame));
                check(self.frame_path(&self.masks, cam, frame));
            }
            if let Some(labels) = &self.labels {
                check(self.frame_path(labels, cam, self.canonical_frame));
            }
        }
        if missing.is_empty() {
            return Ok(());
        }
        let shown: Vec<String> = missing
            .iter()
            .take(5)
            .map(|p| p.display().to_string())
            .collect();
        Err(FileError::invalid(
            &self.path,
            format!(
                "{} of {checked} referenced files are missing, e.g. {}{}",
                missing.len(),
                shown.join(", "),
                if missing.len() > shown.len() {
                    ", …"
                } else {
                    ""
                }
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"
format = "vinecs-capture"
version = 1
name = "example"
cameras = "cameras.json"
skeleton = "skel.skeleton"
motion = "motion.motion"
images = "images/{camera}/{frame:04}.png"
masks = "masks/{camera}/{frame}.png"
canonical_frame = 0

[frames]
train = "0..3"
test = "3..5"
"#;

    #[test]
    fn patterns_expand() {
        let p = PathPattern::parse("img/c_{camera}/{frame:06}.png").unwrap();
        assert_eq!(p.expand("07", 42), "img/c_07/000042.png");
        assert!(p.has_frame());
        assert_eq!(PathPattern::parse("{frame}").unwrap().expand("x", 7), "7");
        assert!(
            PathPattern::parse("{cam}.png")
                .unwrap_err()
                .contains("unknown placeholder")
        );
        assert!(
            PathPattern::parse("{frame.png")
                .unwrap_err()
                .contains("unclosed")
        );
    }

    #[test]
    fn manifest_round_trip_and_validation() {
        let dir = std::env::temp_dir().join(format!("vinecs-manifest-{}", std::process::id()));
        let path = dir.join(MANIFEST_NAME);
        let m = Manifest::parse(EXAMPLE, &path).unwrap();
        assert_eq!(m.used_frames(), vec![0, 1, 2, 3, 4]);
        m.write().unwrap();
        let back = Manifest::read(&dir).unwrap();
        assert_eq!(back, m);

        let cams = vec!["a".to_string(), "b".to_string()];
        let err = m.validate_files(&cams, 5).unwrap_err().to_string();
        assert!(err.contains("cameras file"), "{err}");
        for f in ["cameras.json", "skel.skeleton", "motion.motion"] {
            std::fs::write(dir.join(f), "").unwrap();
        }
        assert!(
            m.validate_files(&cams, 4)
                .unwrap_err()
                .to_string()
                .contains("only 4 frames")
        );
        let err = m.validate_files(&cams, 5).unwrap_err().to_string();
        assert!(
            err.contains("20 of 20 referenced files are missing"),
            "{err}"
        );
        for cam in &cams {
            for f in m.used_frames() {
                for pat in [&m.images, &m.masks] {
                    let p = m.frame_path(pat, cam, f);
                    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                    std::fs::write(p, "").unwrap();
                }
            }
        }
        std::fs::remove_file(m.frame_path(&m.masks, "b", 3)).unwrap();
        let err = m.validate_files(&cams, 5).unwrap_err().to_string();
        assert!(
            err.contains("1 of 20") && err.contains("masks/b/3.png"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_manifests_name_line_and_field() {
        let path = Path::new("capture.toml");
        let cases = [
            (EXAMPLE.replace("0..3", "3..0"), "capture.toml:13: train"),
            (EXAMPLE.replace("3..5", "2..5"), "overlap"),
            (
                EXAMPLE.replace("{frame}.png", "{frm}.png"),
                "capture.toml:9: masks",
            ),
            (
                EXAMPLE.replace("version = 1", "version = 2"),
                "capture.toml:3: version",
            ),
            (
                EXAMPLE.replace("cameras = \"cameras.json\"\n", ""),
                "missing field `cameras`",
            ),
            (
                EXAMPLE.replace("canonical_frame = 0", "canonical_frame = -1"),
                "capture.toml:10",
            ),
        ];
        for (text, expected) in cases {
            let msg = Manifest::parse(&text, path).unwrap_err().to_string();
            assert!(
                msg.contains(expected),
                "`{msg}` should contain `{expected}`"
            );
        }
    }

    /// Found by fuzzing: a range ending near `u64::MAX` panicked (capacity overflow in
    /// `used_frames`) and `8..1000000000` aborted allocating 8 GB.
    #[test]
    fn huge_frame_ranges_are_errors() {
        let path = Path::new("capture.toml");
        for (from, to, key) in [
            ("0..3", "0..18446744073709551615", "train"),
            ("0..3", "8..1000000000", "train"),
            ("3..5", "3..18446744073709551614", "test"),
            (
                "canonical_frame = 0",
                "canonical_frame = 5000000",
                "canonical_frame",
            ),
        ] {
            let text = EXAMPLE.replace(from, to);
            let msg = Manifest::parse(&text, path).unwrap_err().to_string();
            assert!(
                msg.starts_with("capture.toml:")
                    && msg.contains(key)
                    && msg.contains("limit of 1000000"),
                "{msg}"
            );
        }
        // The largest accepted range is listed without trouble.
        let m = Manifest::parse(&EXAMPLE.replace("3..5", "999990..1000000"), path).unwrap();
        assert_eq!(m.last_frame(), MAX_FRAMES - 1);
        assert_eq!(m.used_frames().len(), 3 + 10);
        assert!(
            "0..1000001"
                .parse::<FrameRange>()
                .unwrap_err()
                .contains("limit")
        );
    }

    #[test]
    fn truth_patterns() {
        let path = Path::new("/cap/capture.toml");
        let text = EXAMPLE.replace(
            "canonical_frame = 0",
            "truth = \"gt/{frame:06}.ply\"\ntruth_template = \"gt/template.ply\"\ncanonical_frame = 0",
        );
        let m = Manifest::parse(&text, path).unwrap();
        assert_eq!(m.truth_path(121), Some(PathBuf::from("/cap/gt/000121.ply")));
        assert_eq!(
            m.truth_template,
            Some(PathBuf::from("/cap/gt/template.ply"))
        );
        let plain = Manifest::parse(EXAMPLE, path).unwrap();
        assert_eq!(plain.truth_path(3), None);
        for bad in ["gt/{camera}/{frame}.ply", "gt/template.ply", "gt/{frm}.ply"] {
            let t = EXAMPLE.replace(
                "canonical_frame = 0",
                &format!("truth = \"{bad}\"\ncanonical_frame = 0"),
            );
            let msg = Manifest::parse(&t, path).unwrap_err().to_string();
            assert!(msg.contains("capture.toml:10: truth"), "{bad}: {msg}");
        }
        // Written and read back.
        let dir =
            std::env::temp_dir().join(format!("vinecs-manifest-truth-{}", std::process::id()));
        let m = Manifest::parse(&text, &dir.join(MANIFEST_NAME)).unwrap();
        m.write().unwrap();
        let back = Manifest::read(&dir).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.truth_path(7), Some(dir.join("gt/000007.ply")));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn camera_names_must_stay_inside_the_capture() {
        let dir =
            std::env::temp_dir().join(format!("vinecs-manifest-names-{}", std::process::id()));
        let m = Manifest::parse(EXAMPLE, &dir.join(MANIFEST_NAME)).unwrap();
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["cameras.json", "skel.skeleton", "motion.motion"] {
            std::fs::write(dir.join(f), "").unwrap();
        }
        for name in ["../../etc", "a/b", "a\\b", "..", ""] {
            let msg = m
                .validate_files(&[name.to_string()], 5)
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains("cameras.json") && msg.contains("camera name"),
                "{name}: {msg}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        #[test]
        fn parse_never_panics(cut in 0usize..400, junk in "[ -~\n]{0,40}", at in 0usize..400) {
            let mut text = EXAMPLE.to_string();
            let at = at.min(text.len());
            text.insert_str(at, &junk);
            let cut = cut.min(text.len());
            let _ = Manifest::parse(&text[..cut], Path::new("capture.toml"));
            let _ = PathPattern::parse(&junk);
        }
    }
}
