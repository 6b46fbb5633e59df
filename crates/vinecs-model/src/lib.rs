//! The learned part of vinecs on burn: the coordinate networks of the paper (SkinNet,
//! AlbedoNet, ShadowNet, the displacement ablation), differentiable LBS / projection /
//! barycentric interpolation, the training losses, fused CPU ops with hand-written
//! backward passes, and the SkinNet-sized training-step benchmark.
//!
//! Tensors follow burn 0.22: no backend type parameter; the [`Device`] picks the backend
//! at run time. [`default_device`] is the CPU `flex` backend with autodiff.

pub mod bench;
pub mod config;
pub mod data;
pub mod field;
pub mod fused;
pub mod losses;
pub mod nets;
pub mod ops;
pub mod params;
pub mod train;

pub use config::TrainConfig;
pub use field::LearnedField;
pub use train::{TrainOptions, TrainOutcome, train};

pub use burn::tensor::Device;

/// The CPU `flex` device with autodiff, the crate's default.
pub fn default_device() -> Device {
    Device::flex().autodiff()
}
