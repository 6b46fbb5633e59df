//! CPU rasterizer for vinecs.
