//! Label voting on synthetic label images rendered from a labelled mesh.

mod common;

use glam::DVec3;
use vinecs_capture::Camera;
use vinecs_capture::image::{LabelImage, RgbImage};
use vinecs_geometry::{Mesh, TriangleBvh};
use vinecs_rig::labels::{FACE, Material, UPPER_CLOTHES, is_skin_colour, material};
use vinecs_rig::{LabelVoteOptions, skin_label_image, vote_labels};

/// A "body" (an ellipsoid: face on top, upper clothes, pants below, a bare
/// left-arm band on one side) and a separate gloved "hand" sphere in front of
/// it that occludes part of the body in some views.
fn labelled_scene() -> (Mesh, Vec<u8>) {
    let body = common::sphere(4);
    let mut positions: Vec<[f32; 3]> = body
        .positions
        .iter()
        .map(|p| [0.35 * p[0], 0.9 * p[1], 0.25 * p[2]])
        .collect();
    let mut labels: Vec<u8> = positions
        .iter()
        .map(|p| {
            if p[1] > 0.55 {
                13
            } else if p[0] > 0.2 && p[1] > -0.1 {
                14
            } else if p[1] > -0.1 {
                5
            } else {
                9
            }
        })
        .collect();
    let mut triangles = body.triangles.clone();
    let hand = common::sphere(3);
    let off = positions.len() as u32;
    positions.extend(
        hand.positions
            .iter()
            .map(|p| [0.12 * p[0] - 0.1, 0.12 * p[1], 0.12 * p[2] + 0.45]),
    );
    labels.extend(std::iter::repeat_n(3u8, hand.positions.len()));
    triangles.extend(hand.triangles.iter().map(|t| t.map(|i| i + off)));
    (Mesh::new(positions, triangles), labels)
}

/// Renders a label image by casting one ray per pixel centre: the label of the
/// hit triangle's corner nearest to the hit point, background where nothing is hit.
fn render(camera: &Camera, mesh: &Mesh, labels: &[u8], bvh: &TriangleBvh) -> LabelImage {
    let c = camera.centre().as_vec3().to_array();
    LabelImage::from_fn(camera.width, camera.height, |x, y| {
        let d = camera
            .ray_direction(x as f64 + 0.5, y as f64 + 0.5)
            .as_vec3()
            .to_array();
        match bvh.ray_cast(c, d, 100.0, |_| true) {
            Some(hit) => {
                let t = mesh.triangles[hit.triangle as usize];
                let k = (0..3)
                    .max_by(|&a, &b| hit.barycentric[a].total_cmp(&hit.barycentric[b]))
                    .unwrap();
                labels[t[k] as usize]
            }
            None => 0,
        }
    })
}

#[test]
fn voted_labels_agree_with_the_labelled_mesh() {
    let (mesh, truth) = labelled_scene();
    let bvh = TriangleBvh::new(&mesh.positions, &mesh.triangles);
    let views: Vec<(Camera, LabelImage)> = (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 8.0;
            let centre = DVec3::new(3.0 * a.sin(), 0.6 * (k % 2) as f64, 3.0 * a.cos());
            let cam = Camera::look_at(
                &format!("c{k}"),
                160,
                200,
                0.7,
                centre,
                DVec3::ZERO,
                DVec3::Y,
            );
            let image = render(&cam, &mesh, &truth, &bvh);
            (cam, image)
        })
        .collect();
    let voted = vote_labels(&mesh, &views, &LabelVoteOptions::default()).unwrap();
    assert!(
        voted.iter().all(|&l| l != 0),
        "background left after filling"
    );
    let agree = voted.iter().zip(&truth).filter(|(a, b)| a == b).count();
    let fraction = agree as f64 / truth.len() as f64;
    eprintln!(
        "labels agree on {agree}/{} vertices ({:.1} %)",
        truth.len(),
        100.0 * fraction
    );
    assert!(fraction > 0.95);
    // The gloved hand in front of the body: its label must not leak onto the
    // body vertices it hides in the front view (visibility works).
    let body = mesh.vertex_count() - common::sphere(3).vertex_count();
    let glove_on_body = voted[..body].iter().filter(|&&l| l == 3).count();
    assert!(
        glove_on_body < 10,
        "{glove_on_body} body vertices took the glove label"
    );
    // A wrong-sized label image is an error, not a panic.
    let mut bad = views.clone();
    bad[0].1 = LabelImage::new(10, 10, 0);
    assert!(vote_labels(&mesh, &bad, &LabelVoteOptions::default()).is_err());
}

#[test]
fn lip_classes_map_to_skin_and_clothes() {
    for c in [1u8, 2, 3, 4, 8, 13, 14, 15, 16, 17, 18, 19] {
        assert_eq!(material(c), Some(Material::Skin), "class {c}");
    }
    for c in [5u8, 6, 7, 9, 10, 11, 12] {
        assert_eq!(material(c), Some(Material::Clothes), "class {c}");
    }
    assert_eq!(material(0), None);
    assert_eq!(material(20), None);
}

#[test]
fn skin_colour_rule_separates_skin_from_clothes() {
    let skin = [[0.87, 0.67, 0.55], [0.55, 0.38, 0.28], [0.94, 0.78, 0.68]];
    let other = [
        [0.1, 0.2, 0.6],
        [0.2, 0.5, 0.2],
        [0.05, 0.05, 0.05],
        [0.9, 0.9, 0.9],
    ];
    assert!(skin.iter().all(|&c| is_skin_colour(c)));
    assert!(other.iter().all(|&c| !is_skin_colour(c)));
    let image = RgbImage::from_fn(3, 1, |x, _| [skin[0], other[0], skin[1]][x as usize]);
    let mask = vinecs_capture::image::Mask::from_fn(3, 1, |x, _| x < 2);
    let labels = skin_label_image(&image, Some(&mask)).unwrap();
    assert_eq!(labels.pixels, vec![FACE, UPPER_CLOTHES, 0]);
    let small = vinecs_capture::image::Mask::new(2, 1, true);
    assert!(skin_label_image(&image, Some(&small)).is_err());
}
