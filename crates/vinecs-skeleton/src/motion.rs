//! A motion: a sequence of poses (DOF vectors).

/// Frames of DOF values, stored frame-major (`frames × dof_count`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Motion {
    /// Number of DOFs per frame.
    pub dof_count: usize,
    /// The frame id of every frame, as in the file.
    pub frame_ids: Vec<i64>,
    /// DOF values, `frame_ids.len() × dof_count`, frame-major.
    pub values: Vec<f64>,
    /// Seconds per frame, when known.
    pub frame_time: Option<f64>,
}

impl Motion {
    /// An empty motion for poses of `dof_count` DOFs.
    pub fn new(dof_count: usize) -> Self {
        Motion {
            dof_count,
            ..Default::default()
        }
    }

    /// A one-frame motion holding `pose` (frame id 0).
    pub fn from_pose(pose: &[f64]) -> Self {
        Motion {
            dof_count: pose.len(),
            frame_ids: vec![0],
            values: pose.to_vec(),
            frame_time: None,
        }
    }

    /// Appends a frame; `pose.len()` must equal `dof_count` (returns false otherwise).
    pub fn push(&mut self, frame_id: i64, pose: &[f64]) -> bool {
        if pose.len() != self.dof_count {
            return false;
        }
        self.frame_ids.push(frame_id);
        self.values.extend_from_slice(pose);
        true
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frame_ids.len()
    }

    /// True when there are no frames.
    pub fn is_empty(&self) -> bool {
        self.frame_ids.is_empty()
    }

    /// The DOF values of frame `i`. Panics when `i >= len()` (see [`Motion::get`]).
    pub fn frame(&self, i: usize) -> &[f64] {
        &self.values[i * self.dof_count..(i + 1) * self.dof_count]
    }

    /// The DOF values of frame `i`, or `None` when out of range or inconsistent.
    pub fn get(&self, i: usize) -> Option<&[f64]> {
        if i >= self.len() {
            return None;
        }
        self.values
            .get(i * self.dof_count..(i + 1) * self.dof_count)
    }

    /// Iterates over the frames' DOF values.
    pub fn frames(&self) -> impl Iterator<Item = &[f64]> {
        (0..self.len()).filter_map(|i| self.get(i))
    }

    /// True when `values.len() == len() × dof_count` and every value is finite.
    pub fn is_consistent(&self) -> bool {
        self.values.len() == self.frame_ids.len() * self.dof_count
            && self.values.iter().all(|v| v.is_finite())
    }
}
