//! Evaluation: point-to-surface metrics, silhouette IoU, tables, error maps.
