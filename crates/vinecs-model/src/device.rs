//! Which burn backend a training or benchmark runs on: the CLI's `--device cpu|wgpu|cuda`.
//!
//! `cpu` is the Flex backend with the fused kernels; `wgpu` (feature `wgpu`) is burn's
//! cubecl runtime on Vulkan, Metal or DX12, and on a machine without a GPU Mesa's software
//! Vulkan driver (lavapipe) serves it; `cuda` (feature `cuda`) is NVIDIA's runtime. The
//! trainer is the same code on each: only the [`Device`] differs, and the fused ops fall
//! back to the unfused tensor graph off the CPU (`fused`).

use burn::tensor::Device;
use std::fmt;
use std::str::FromStr;

/// A backend choice; [`DeviceChoice::open`] gives its autodiff device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum DeviceChoice {
    /// The CPU Flex backend with the fused kernels (always built).
    #[default]
    Cpu,
    /// burn's wgpu runtime (feature `wgpu`): a GPU, or lavapipe on the CPU.
    Wgpu,
    /// burn's CUDA runtime (feature `cuda`).
    Cuda,
}

/// Why a device could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The backend's feature was not compiled in.
    #[error(
        "this vinecs was built without the `{0}` backend; rebuild with `cargo build --release --features {0}`"
    )]
    NotBuilt(&'static str),
    /// The runtime found no usable adapter or failed to start.
    #[error("the {0} backend could not start: {1}")]
    Unavailable(&'static str, String),
}

impl DeviceChoice {
    /// Every choice, in the order the CLI lists them.
    pub const ALL: [DeviceChoice; 3] = [DeviceChoice::Cpu, DeviceChoice::Wgpu, DeviceChoice::Cuda];

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            DeviceChoice::Cpu => "cpu",
            DeviceChoice::Wgpu => "wgpu",
            DeviceChoice::Cuda => "cuda",
        }
    }

    /// Whether this binary has the backend compiled in.
    pub fn is_built(self) -> bool {
        match self {
            DeviceChoice::Cpu => true,
            DeviceChoice::Wgpu => cfg!(feature = "wgpu"),
            DeviceChoice::Cuda => cfg!(feature = "cuda"),
        }
    }

    /// The autodiff device of this backend. The wgpu runtime is started once per process
    /// (burn refuses a second initialization); later calls return the same device.
    pub fn open(self) -> Result<Device, DeviceError> {
        match self {
            DeviceChoice::Cpu => Ok(crate::default_device()),
            DeviceChoice::Wgpu => open_wgpu(),
            DeviceChoice::Cuda => open_cuda(),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for DeviceChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        DeviceChoice::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| format!("unknown device `{s}`: expected cpu, wgpu or cuda"))
    }
}

/// A short description of the device (the backend and, for cubecl runtimes, the adapter's
/// name and what its kernels are compiled for), for logs and benchmark JSON.
pub fn describe(device: &Device) -> String {
    let inner = device.clone().without_autodiff();
    #[cfg(any(feature = "wgpu", feature = "cuda"))]
    if let Some(id) = inner.identity() {
        return format!("{} ({})", id.name, id.fingerprint);
    }
    if crate::fused::supports(&inner) {
        return "cpu (flex, fused kernels)".into();
    }
    format!("{inner:?}")
}

#[cfg(feature = "wgpu")]
fn open_wgpu() -> Result<Device, DeviceError> {
    use std::sync::OnceLock;
    static WGPU: OnceLock<Result<Device, String>> = OnceLock::new();
    WGPU.get_or_init(|| {
        // burn's adapter search panics inside wgpu when no adapter exists; turn that
        // into an error naming the cause.
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let opened = std::panic::catch_unwind(|| Device::wgpu_options().init());
        std::panic::set_hook(hook);
        match opened {
            Ok(Ok(d)) => Ok(d.autodiff()),
            Ok(Err(e)) => Err(e.to_string()),
            Err(p) => Err(panic_text(&p)),
        }
    })
    .clone()
    .map_err(|e| {
        DeviceError::Unavailable(
            "wgpu",
            format!(
                "{e} (no Vulkan, Metal or DX12 adapter was found; without a GPU install Mesa's software Vulkan driver, Debian package `mesa-vulkan-drivers`)"
            ),
        )
    })
}

#[cfg(not(feature = "wgpu"))]
fn open_wgpu() -> Result<Device, DeviceError> {
    Err(DeviceError::NotBuilt("wgpu"))
}

#[cfg(feature = "cuda")]
fn open_cuda() -> Result<Device, DeviceError> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let opened = std::panic::catch_unwind(|| {
        let d = Device::cuda(0);
        // Creating a tensor starts the runtime; a missing driver panics here.
        let _ = burn::tensor::Tensor::<1>::zeros([1], &d).into_data();
        d
    });
    std::panic::set_hook(hook);
    opened
        .map(|d| d.autodiff())
        .map_err(|p| DeviceError::Unavailable("cuda", panic_text(&p)))
}

#[cfg(not(feature = "cuda"))]
fn open_cuda() -> Result<Device, DeviceError> {
    Err(DeviceError::NotBuilt("cuda"))
}

#[cfg(any(feature = "wgpu", feature = "cuda"))]
fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "the runtime panicked while starting".into())
}
