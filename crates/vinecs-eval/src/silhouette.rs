//! Silhouette IoU of a posed mesh against a capture's foreground masks.

use crate::EvalError;
use vinecs_capture::Camera;
use vinecs_capture::image::Mask;
use vinecs_geometry::Mesh;
use vinecs_raster::rasterize;

/// The pixels `mesh` covers in `camera`'s image.
pub fn coverage(camera: &Camera, mesh: &Mesh) -> Mask {
    rasterize(camera, &mesh.positions, &mesh.triangles).coverage()
}

/// Intersection over union of the mesh's coverage and `mask` (1 when both are
/// empty). A mask of another size than the camera's image is compared against a
/// render at the mask's size (the camera's intrinsics scaled), so downsampled masks
/// work.
pub fn silhouette_iou(camera: &Camera, mesh: &Mesh, mask: &Mask) -> Result<f64, EvalError> {
    if mask.width == 0 || mask.height == 0 {
        return Err(EvalError::Input(format!(
            "the mask of camera {} is empty ({}×{})",
            camera.name, mask.width, mask.height
        )));
    }
    let cov = if (mask.width, mask.height) == (camera.width, camera.height) {
        coverage(camera, mesh)
    } else {
        coverage(&camera.resized(mask.width, mask.height), mesh)
    };
    Ok(cov.iou(mask))
}
