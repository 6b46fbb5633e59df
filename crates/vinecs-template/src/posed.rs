//! The hull carved by the other frames (`docs/template.md`, "Carving with every
//! frame"). A canonical frame's visual hull fills what none of its views sees apart,
//! such as the web between the thighs of an A-pose. Every other frame's pose is known,
//! so each point inside the hull can be posed into that frame (the caller poses it, with
//! the initial skinning weights) and tested against its masks: a point that lands
//! outside a silhouette there is not part of the subject. Skinning errors land points
//! of the true body outside too, so each point tolerates its `tolerated` largest
//! distances, and every distance is reduced by an inset in pixels first.

use crate::hull::{EdgeField, view_distance};
use crate::{HullField, View};
use glam::DVec3;
use rayon::prelude::*;

/// The posed field of a hull's inside points, accumulated frame by frame.
pub struct PosedCarving {
    /// Grid indices of the points tested: those inside the hull when it was made.
    indices: Vec<usize>,
    /// Largest distances seen so far per point, descending, `tolerated + 1` each.
    top: Vec<f32>,
    kept: usize,
    inset_px: f32,
    observations: usize,
}

impl PosedCarving {
    /// Tests the points inside `field`, tolerating each point's `tolerated` largest
    /// distances, each reduced by `inset_px` pixels.
    pub fn new(field: &HullField, tolerated: usize, inset_px: f32) -> Self {
        let indices: Vec<usize> = (0..field.grid.values.len())
            .filter(|&i| field.grid.values[i] < 0.0)
            .collect();
        let kept = tolerated + 1;
        PosedCarving {
            top: vec![f32::NEG_INFINITY; indices.len() * kept],
            indices,
            kept,
            inset_px,
            observations: 0,
        }
    }

    /// The canonical positions of the points tested, in the order [`Self::add_frame`]
    /// takes their posed positions.
    pub fn points(&self, field: &HullField) -> Vec<[f32; 3]> {
        let [nx, ny, _] = field.grid.dims;
        self.indices
            .iter()
            .map(|&idx| field.grid.point(idx % nx, (idx / nx) % ny, idx / (nx * ny)))
            .collect()
    }

    /// Views seen so far, over all frames added.
    pub fn observations(&self) -> usize {
        self.observations
    }

    /// Adds one frame: its views (the masks are used) and `per_point` candidate
    /// positions of each tested point in that frame (point-major). A point counts as
    /// outside a view only as far as the nearest of its candidates is: where the
    /// skinning is uncertain, the caller passes each motion the point may follow.
    pub fn add_frame(&mut self, views: &[View], candidates: &[[f32; 3]], per_point: usize) {
        assert!(per_point > 0, "at least one candidate per point");
        assert_eq!(
            candidates.len(),
            self.indices.len() * per_point,
            "per_point candidate positions per point"
        );
        let fields: Vec<EdgeField> = views.par_iter().map(EdgeField::of).collect();
        let (kept, inset) = (self.kept, self.inset_px);
        self.top
            .par_chunks_mut(kept)
            .zip(candidates.par_chunks(per_point))
            .for_each(|(top, points)| {
                for (view, field) in views.iter().zip(&fields) {
                    let d = points
                        .iter()
                        .map(|p| {
                            let p = DVec3::from(p.map(f64::from));
                            view_distance(&view.camera, field, p, inset)
                        })
                        .fold(f32::INFINITY, f32::min);
                    insert_descending(top, d);
                }
            });
        self.observations += views.len();
    }

    /// Raises each tested point's field value to its posed field (the `tolerated + 1`-th
    /// largest distance), where it has that many; returns how many points it turned
    /// from inside to outside.
    pub fn apply(&self, field: &mut HullField) -> usize {
        let mut carved = 0;
        for (n, &idx) in self.indices.iter().enumerate() {
            let posed = self.top[n * self.kept + self.kept - 1];
            let value = &mut field.grid.values[idx];
            if posed.is_finite() && posed > *value {
                if *value < 0.0 && posed >= 0.0 {
                    carved += 1;
                }
                *value = posed;
            }
        }
        carved
    }
}

/// Inserts `d` into the descending `top`, dropping its smallest entry.
fn insert_descending(top: &mut [f32], d: f32) {
    let last = top.len() - 1;
    if !(d > top[last]) {
        return;
    }
    let mut i = last;
    while i > 0 && top[i - 1] < d {
        top[i] = top[i - 1];
        i -= 1;
    }
    top[i] = d;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_top_list_keeps_the_largest_in_order() {
        let mut top = [f32::NEG_INFINITY; 3];
        for d in [0.5, -1.0, 2.0, 0.7, 0.1, 3.0, f32::NAN] {
            insert_descending(&mut top, d);
        }
        assert_eq!(top, [3.0, 2.0, 0.7]);
    }
}
