//! Deterministic randomness (no global state, no external crate) and the capture noise
//! models: image noise, mask boundary noise and pose jitter.

use serde::{Deserialize, Serialize};
use vinecs_capture::image::{Mask, RgbImage, dilate, erode};
use vinecs_geometry::sampling::SplitMix64;

/// SplitMix64 ([`vinecs_geometry::sampling::SplitMix64`]): tiny, fast, statistically
/// fine for synthesis, and stable across platforms and versions, so a seed always gives
/// the same capture.
#[derive(Clone, Debug)]
pub struct Rng {
    inner: SplitMix64,
}

/// Mixed into the seed, so that `Rng::new(s)` and `SplitMix64::new(s)` differ.
const SEED_SALT: u64 = 0x9E37_79B9_7F4A_7C15;

impl Rng {
    /// A generator for a seed.
    pub fn new(seed: u64) -> Self {
        Rng {
            inner: SplitMix64::new(seed ^ SEED_SALT),
        }
    }

    /// A generator for a seed and a stream id (e.g. camera and frame), independent of
    /// the order streams are used in, so parallel work stays deterministic.
    pub fn stream(seed: u64, ids: &[u64]) -> Self {
        let mut r = Rng::new(seed);
        for &id in ids {
            r.inner = SplitMix64::new(r.inner.state() ^ id.wrapping_mul(0xD1B5_4A32_D192_ED03));
            r.next_u64();
        }
        r
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.inner.next_u64()
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.inner.next_f64()
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// What the capture's "sensors" get wrong. All zero means a perfect capture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoiseOptions {
    /// Gaussian image noise, standard deviation in sRGB units ([0,1] intensities).
    pub image_sigma: f32,
    /// Mask boundary noise: each view and frame gets a random radius in
    /// `[-mask_radius, mask_radius]` pixels, eroding (negative) or dilating (positive).
    pub mask_radius: f32,
    /// Pose jitter: Gaussian noise (radians / DOF units) added to the non-root DOFs of
    /// the *written* motion, while images are rendered from the true pose (markerless
    /// mocap error). The canonical frame is left exact.
    pub pose_sigma: f64,
}

impl Default for NoiseOptions {
    fn default() -> Self {
        NoiseOptions {
            image_sigma: 0.0,
            mask_radius: 0.0,
            pose_sigma: 0.0,
        }
    }
}

/// Adds Gaussian noise of `sigma` to every channel, clamped to [0, 1].
pub fn add_image_noise(image: &mut RgbImage, sigma: f32, rng: &mut Rng) {
    if sigma <= 0.0 {
        return;
    }
    for p in &mut image.pixels {
        for c in p.iter_mut() {
            *c = (*c + sigma * rng.normal() as f32).clamp(0.0, 1.0);
        }
    }
}

/// Erodes or dilates a mask by a random radius in `[-max_radius, max_radius]`;
/// returns the mask and the radius used (negative = eroded).
pub fn mask_noise(mask: &Mask, max_radius: f32, rng: &mut Rng) -> (Mask, f32) {
    if max_radius <= 0.0 {
        return (mask.clone(), 0.0);
    }
    let r = rng.range(-(max_radius as f64), max_radius as f64) as f32;
    if r.abs() < 0.5 {
        (mask.clone(), r)
    } else if r < 0.0 {
        (erode(mask, -r), r)
    } else {
        (dilate(mask, r), r)
    }
}

#[cfg(test)]
mod tests {
    use super::Rng;

    /// The streams are part of what a seed means: these values are the ones the
    /// generator gave before it was built on `vinecs_geometry`'s SplitMix64.
    #[test]
    fn streams_are_fixed() {
        let mut r = Rng::new(7);
        assert_eq!(r.next_u64(), 0xec77_9c36_93f8_8501);
        assert_eq!(r.next_u64(), 0xfed9_eeb4_936d_e39d);
        assert_eq!(Rng::stream(7, &[3, 5]).next_u64(), 0x06fe_15c2_ffc9_bb16);
    }
}
