//! `vinecs bench template`: template reconstruction quality against the number of views,
//! and its speed on the default preset (docs/benchmarks.md).

use anyhow::Result;
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;
use vinecs_capture::Manifest;
use vinecs_synth::{MotionSpec, Preset, load_character, preset};
use vinecs_template::{TemplateOptions, reconstruct};

/// Samples per surface for the Chamfer distance of a template.
const SAMPLES: usize = 100_000;

/// Generates the default preset's canonical frame with `views` cameras into `dir`.
fn canonical_capture(dir: &Path, views: usize) -> Result<()> {
    let (mut options, spec) = preset(Preset::Default, None);
    options.rig.views = views;
    for m in [&mut options.train, &mut options.test] {
        if let MotionSpec::Random { frames, .. } = m {
            *frames = 2;
        }
    }
    let character = load_character(&spec)?;
    vinecs_synth::generate(&character, &options, dir, &|_, _| {})?;
    Ok(())
}

/// Chamfer of the reconstructed template against the ground truth for 4, 8, 12 and 24
/// views at `resolution`, and the reconstruction time of each.
pub fn template_suite(scratch: &Path, resolution: usize) -> Result<Value> {
    let mut rows = Vec::new();
    for views in [4, 8, 12, 24] {
        let dir = scratch.join(format!("views{views}"));
        canonical_capture(&dir, views)?;
        let manifest = Manifest::read(&dir)?;
        let loaded = crate::template::load_views(&manifest, manifest.canonical_frame)?;
        let truth = vinecs_geometry::read_mesh(&manifest.truth_template_path())?;
        let mut row = serde_json::Map::new();
        row.insert("views".into(), json!(views));
        for (name, carve) in [("hull", false), ("carved", true)] {
            let options = TemplateOptions {
                resolution,
                photo_consistency: carve,
                ..TemplateOptions::default()
            };
            let t = Instant::now();
            let template = reconstruct(&loaded, &options)?;
            let seconds = t.elapsed().as_secs_f64();
            let m = vinecs_eval::chamfer(&template.mesh, &truth, SAMPLES, 7)?;
            row.insert(
                name.into(),
                json!({ "chamfer_cm": m.chamfer_cm, "m2s_cm": m.m2s_cm, "s2m_cm": m.s2m_cm, "seconds": seconds,
                        "carved_points": template.report.carved_points, "voxel_mm": template.report.voxel_size * 1000.0 }),
            );
        }
        rows.push(Value::Object(row));
        std::fs::remove_dir_all(&dir).ok();
    }
    Ok(json!({
        "suite": "template",
        "preset": "default",
        "resolution": resolution,
        "samples": SAMPLES,
        "machine": crate::bench::machine_description(),
        "threads": rayon::current_num_threads(),
        "rows": rows,
    }))
}
