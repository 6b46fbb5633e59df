//! Video files through the `ffmpeg` / `ffprobe` command-line tools (Debian package
//! `ffmpeg`): probing frame counts and timestamps (dropped frames), decoding a frame
//! range with a stride to PNG files, encoding PNG frames to a video (feature
//! `test-support`, for fixtures), and converting any still image ffmpeg reads (JPEG, …) to PNG.

use std::path::{Path, PathBuf};
use std::process::Command;
use vinecs_capture::FrameRange;
use vinecs_geometry::FileError;

/// True when both `ffmpeg` and `ffprobe` run.
pub fn ffmpeg_available() -> bool {
    ["ffmpeg", "ffprobe"].iter().all(|tool| {
        Command::new(tool)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

fn run(path: &Path, cmd: &mut Command, what: &str) -> Result<String, FileError> {
    let out = cmd.output().map_err(|e| {
        FileError::invalid(
            path,
            format!(
                "{what}: cannot run {:?} ({e}); install ffmpeg (Debian: apt-get install ffmpeg)",
                cmd.get_program()
            ),
        )
    })?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        let first: Vec<&str> = stderr.lines().take(4).collect();
        return Err(FileError::invalid(
            path,
            format!("{what} failed: {}", first.join(" | ")),
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// What `ffprobe` says about a video's first video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    pub width: u32,
    pub height: u32,
    /// Number of frames (packets of the video stream).
    pub frames: usize,
    /// Frame rate from the stream header, frames per second.
    pub fps: f64,
    /// Gaps in the timestamps: `(frame index after the gap, frames missing)`.
    pub dropped: Vec<(usize, usize)>,
}

/// Probes a video: size, frame count, rate and dropped frames (timestamp gaps larger
/// than 1.5 frame intervals).
pub fn probe_video(path: &Path) -> Result<VideoInfo, FileError> {
    if !path.is_file() {
        return Err(FileError::invalid(path, "video file does not exist"));
    }
    let text = run(
        path,
        Command::new("ffprobe")
            .args(["-v", "error", "-select_streams", "v:0"])
            .args(["-show_entries", "stream=width,height,r_frame_rate"])
            .args(["-show_entries", "packet=pts_time"])
            .args(["-of", "compact=p=1:nk=1"])
            .arg(path),
        "ffprobe",
    )?;
    let (mut width, mut height, mut fps) = (0u32, 0u32, 0.0f64);
    let mut pts: Vec<f64> = Vec::new();
    for line in text.lines() {
        let mut parts = line.split('|');
        match parts.next() {
            Some("packet") => {
                if let Some(t) = parts.next().and_then(|t| t.parse::<f64>().ok()) {
                    pts.push(t);
                } else {
                    pts.push(f64::NAN);
                }
            }
            Some("stream") => {
                width = parts.next().and_then(|v| v.parse().ok()).unwrap_or(0);
                height = parts.next().and_then(|v| v.parse().ok()).unwrap_or(0);
                fps = parts
                    .next()
                    .and_then(|r| {
                        let (a, b) = r.split_once('/')?;
                        let (a, b) = (a.parse::<f64>().ok()?, b.parse::<f64>().ok()?);
                        (b > 0.0).then_some(a / b)
                    })
                    .unwrap_or(0.0);
            }
            _ => {}
        }
    }
    if width == 0 || height == 0 {
        return Err(FileError::invalid(path, "no video stream found"));
    }
    if pts.is_empty() {
        return Err(FileError::invalid(path, "the video has no frames"));
    }
    let frames = pts.len();
    let mut dropped = Vec::new();
    if pts.iter().all(|t| t.is_finite()) && frames > 2 {
        pts.sort_by(f64::total_cmp);
        let mut gaps: Vec<f64> = pts.windows(2).map(|w| w[1] - w[0]).collect();
        let nominal = if fps > 0.0 {
            1.0 / fps
        } else {
            gaps.sort_by(f64::total_cmp);
            gaps[gaps.len() / 2]
        };
        for (i, w) in pts.windows(2).enumerate() {
            let gap = w[1] - w[0];
            if nominal > 0.0 && gap > 1.5 * nominal {
                dropped.push((i + 1, ((gap / nominal).round() as usize).saturating_sub(1)));
            }
        }
    }
    Ok(VideoInfo {
        width,
        height,
        frames,
        fps,
        dropped,
    })
}

/// Decodes frames `range` (all when `None`) with `stride` of a video to
/// `out_dir/000000.png`, `000001.png`, … (renumbered from 0) as 8-bit RGB. The folder is
/// filled under a temporary name and renamed, so it is never half-written. Returns the
/// number of frames written. Decoding errors (corrupt frames) fail naming the video.
pub fn decode_video(
    path: &Path,
    out_dir: &Path,
    range: Option<FrameRange>,
    stride: usize,
) -> Result<usize, FileError> {
    if !path.is_file() {
        return Err(FileError::invalid(path, "video file does not exist"));
    }
    let stride = stride.max(1);
    let tmp = temp_dir_for(out_dir);
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| FileError::io(&tmp, e))?;
    let select = match range {
        Some(r) => format!(
            "select='between(n\\,{}\\,{})*not(mod(n-{}\\,{stride}))'",
            r.start,
            r.end - 1,
            r.start
        ),
        None => format!("select='not(mod(n\\,{stride}))'"),
    };
    let result = run(
        path,
        Command::new("ffmpeg")
            .args([
                "-v",
                "error",
                "-nostdin",
                "-xerror",
                "-err_detect",
                "explode",
                "-i",
            ])
            .arg(path)
            .args([
                "-vf",
                &select,
                "-fps_mode",
                "passthrough",
                "-pix_fmt",
                "rgb24",
            ])
            .args(["-start_number", "0", "-f", "image2"])
            .arg(tmp.join("%06d.png")),
        "decoding",
    );
    if let Err(e) = result {
        let _ = std::fs::remove_dir_all(&tmp);
        let FileError::Invalid { message, .. } = e else {
            return Err(e);
        };
        return Err(FileError::invalid(
            path,
            format!("{message} (corrupt or unreadable frames)"),
        ));
    }
    let count = std::fs::read_dir(&tmp)
        .map_err(|e| FileError::io(&tmp, e))?
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png"))
        })
        .count();
    let _ = std::fs::remove_dir_all(out_dir);
    std::fs::rename(&tmp, out_dir).map_err(|e| FileError::io(out_dir, e))?;
    Ok(count)
}

fn temp_dir_for(dir: &Path) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// How [`encode_video`] compresses (feature `test-support`).
#[cfg(any(test, feature = "test-support"))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Codec {
    /// FFV1, RGB: bit-exact frames (use an `.avi` or `.mkv` file).
    Lossless,
    /// H.264 (libx264) 4:2:0 at the given constant rate factor (use `.mp4`).
    Lossy { crf: u32 },
}

/// Encodes `frames_dir/000000.png …` to a video at 25 fps, atomically (feature
/// `test-support`: the tests write fixture videos with it).
#[cfg(any(test, feature = "test-support"))]
pub fn encode_video(frames_dir: &Path, out: &Path, codec: Codec) -> Result<(), FileError> {
    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| FileError::io(d, e))?;
    }
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = out.with_file_name(format!(
        ".{}.{}.tmp.{ext}",
        out.file_stem().unwrap_or_default().to_string_lossy(),
        std::process::id()
    ));
    let mut cmd = Command::new("ffmpeg");
    cmd.args([
        "-v",
        "error",
        "-nostdin",
        "-y",
        "-framerate",
        "25",
        "-f",
        "image2",
        "-start_number",
        "0",
        "-i",
    ])
    .arg(frames_dir.join("%06d.png"));
    match codec {
        Codec::Lossless => cmd.args(["-c:v", "ffv1", "-pix_fmt", "bgr0"]),
        Codec::Lossy { crf } => cmd.args([
            "-c:v",
            "libx264",
            "-preset",
            "veryfast",
            "-crf",
            &crf.to_string(),
            "-pix_fmt",
            "yuv420p",
        ]),
    };
    cmd.arg(&tmp);
    if let Err(e) = run(out, &mut cmd, "encoding") {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).map_err(|e| FileError::io(out, e))
}

/// Converts one still image that ffmpeg reads (JPEG, BMP, TIFF, …) to an RGB PNG.
pub fn convert_image_to_png(src: &Path, dst: &Path) -> Result<(), FileError> {
    if !src.is_file() {
        return Err(FileError::invalid(src, "image file does not exist"));
    }
    if let Some(d) = dst.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| FileError::io(d, e))?;
    }
    let tmp = dst.with_file_name(format!(
        ".{}.{}.tmp.png",
        dst.file_stem().unwrap_or_default().to_string_lossy(),
        std::process::id()
    ));
    let r = run(
        src,
        Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin", "-y", "-i"])
            .arg(src)
            .args(["-frames:v", "1", "-pix_fmt", "rgb24"])
            .arg(&tmp),
        "image conversion",
    );
    if let Err(e) = r {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, dst).map_err(|e| FileError::io(dst, e))
}
