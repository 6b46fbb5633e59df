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
pub mod description;
pub mod device;
pub mod field;
pub mod fused;
pub mod losses;
pub mod nets;
pub mod ops;
pub mod params;
pub mod train;

pub use config::TrainConfig;
pub use description::ModelDescription;
pub use device::{DeviceChoice, DeviceError};
pub use field::LearnedField;
pub use train::{TrainOptions, TrainOutcome, train};

pub use burn::tensor::Device;

/// Keeps freed tensor buffers inside the process instead of returning them to the kernel
/// after every op (glibc only; elsewhere a no-op). Training allocates and frees the same
/// large buffers each step; by default glibc serves blocks above 32 MiB with `mmap`
/// and trims the heap top at 128 KiB, so each step page-faults its memory in again.
/// Measured on the N = 10000 train step: 1171 → 637 ms, system time 11.5 → 1.7 s
/// (`docs/benchmarks.md`). Returns whether the allocator accepted the settings.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const LIMIT: libc::c_int = 1 << 30;
        // SAFETY: mallopt only changes allocator parameters; it is called before the
        // training threads allocate and is safe to call at any time.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, LIMIT) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, LIMIT) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// The CPU `flex` device with autodiff, the crate's default.
pub fn default_device() -> Device {
    Device::flex().autodiff()
}
