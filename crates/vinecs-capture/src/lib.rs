//! Multi-view captures for vinecs: cameras, calibration files and the capture manifest.
