//! One reader for a character's skeleton and motion files, whatever their format:
//! every stage reads them through here, so a format accepted by one stage is accepted
//! by all.

use crate::bvh;
use crate::model::Skeleton;
use crate::motion::Motion;
use crate::skeletool;
use std::path::Path;
use vinecs_geometry::FileError;

/// The skeleton and motion formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkeletonFormat {
    /// Skeletool `.skeleton` / `.motion` (millimetres, radians).
    Skeletool,
    /// BVH (`HIERARCHY` + `MOTION`; units inferred from the rest skeleton, degrees).
    Bvh,
}

/// The format of a skeleton or motion file: BVH when its first word is `HIERARCHY`
/// (whatever the extension), else by extension (`.bvh`, `.skeleton`, `.motion`).
pub fn format_of(path: &Path) -> Result<SkeletonFormat, FileError> {
    use std::io::Read;
    let mut head = [0u8; 64];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| FileError::io(path, e))?;
    let text = String::from_utf8_lossy(&head[..n]);
    if text
        .trim_start_matches('\u{feff}')
        .trim_start()
        .starts_with("HIERARCHY")
    {
        return Ok(SkeletonFormat::Bvh);
    }
    let ext = vinecs_geometry::lowercase_extension(path);
    match ext.as_str() {
        "bvh" => Ok(SkeletonFormat::Bvh),
        "skeleton" | "motion" => Ok(SkeletonFormat::Skeletool),
        other => Err(FileError::invalid(
            path,
            format!(
                "unknown skeleton/motion type `.{other}` (expected .skeleton, .motion or .bvh)"
            ),
        )),
    }
}

fn read_bvh_pair(path: &Path) -> Result<(Skeleton, Motion), FileError> {
    let file = bvh::read_bvh(path)?;
    file.to_skeleton(file.infer_units_to_metres())
        .map_err(|e| FileError::invalid(path, format!("BVH hierarchy: {e}")))
}

/// Reads a skeleton from a Skeletool `.skeleton` or a BVH file (metres inside).
pub fn read_skeleton_file(path: &Path) -> Result<Skeleton, FileError> {
    match format_of(path)? {
        SkeletonFormat::Skeletool => skeletool::read_skeleton(path),
        SkeletonFormat::Bvh => Ok(read_bvh_pair(path)?.0),
    }
}

/// Reads a motion from a Skeletool `.motion` or a BVH file and checks that it fits
/// `skeleton` (DOF count, finite values).
pub fn read_motion_file(path: &Path, skeleton: &Skeleton) -> Result<Motion, FileError> {
    let motion = match format_of(path)? {
        SkeletonFormat::Skeletool => skeletool::read_motion(path)?,
        SkeletonFormat::Bvh => read_bvh_pair(path)?.1,
    };
    if motion.dof_count != skeleton.dofs.len() {
        return Err(FileError::invalid(
            path,
            format!(
                "the motion has {} DOFs per frame but the skeleton has {}; a motion must be recorded on the character's skeleton (see `vinecs retarget`)",
                motion.dof_count,
                skeleton.dofs.len()
            ),
        ));
    }
    if let Some(i) = motion.values.iter().position(|v| !v.is_finite()) {
        let d = i % motion.dof_count.max(1);
        return Err(FileError::invalid(
            path,
            format!(
                "frame {} DOF `{}` is {}",
                i / motion.dof_count.max(1),
                skeleton.dofs[d].name,
                motion.values[i]
            ),
        ));
    }
    Ok(motion)
}

/// Reads a skeleton and its motion (the two paths may name the same BVH file).
pub fn read_skeleton_and_motion(
    skeleton: &Path,
    motion: &Path,
) -> Result<(Skeleton, Motion), FileError> {
    let s = read_skeleton_file(skeleton)?;
    let m = read_motion_file(motion, &s)?;
    Ok((s, m))
}
