//! Synthetic multi-view captures with ground truth.
