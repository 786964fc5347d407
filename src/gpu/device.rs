//! Which device runs the fit, and the one wgpu context a run creates for it.
//!
//! `auto` takes a real GPU adapter when the machine has one and the CPU otherwise: a software
//! adapter (Mesa's lavapipe) is slower than the CPU path, so it is used only when asked for with
//! `gpu`, which takes the best adapter there is, real or software.

use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

use super::error::GpuError;

/// `--device`: where the optimisation runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DeviceChoice {
    /// A real GPU when there is one, else the CPU.
    #[default]
    Auto,
    Cpu,
    /// The best GPU adapter there is (a software one when nothing else is); an error without any.
    Gpu,
}

impl FromStr for DeviceChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "gpu" => Ok(Self::Gpu),
            other => Err(format!("unknown device \"{other}\": expected auto, cpu or gpu")),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
        })
    }
}

/// An opened GPU: the adapter's description, its device and queue.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// The adapter as printed and written into provenance, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)
    /// (Vulkan, software)".
    pub adapter: String,
    /// Whether the adapter is a software renderer.
    pub software: bool,
    pub limits: wgpu::Limits,
    /// Whether the device computes in f64 (`SHADER_F64`), which the kernels then use.
    pub f64: bool,
}

impl fmt::Debug for Gpu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Gpu").field("adapter", &self.adapter).finish()
    }
}

/// Ranks adapters: real GPUs first (discrete, integrated, virtual, other), software last.
fn rank(kind: wgpu::DeviceType) -> u8 {
    match kind {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    let kind = match info.device_type {
        wgpu::DeviceType::Cpu => ", software",
        wgpu::DeviceType::DiscreteGpu => ", discrete",
        wgpu::DeviceType::IntegratedGpu => ", integrated",
        wgpu::DeviceType::VirtualGpu => ", virtual",
        wgpu::DeviceType::Other => "",
    };
    format!("{} ({:?}{kind})", info.name, info.backend)
}

impl Gpu {
    /// Opens the device `choice` asks for: `None` for the CPU (asked for, or `auto` without a
    /// real GPU). `WGPU_BACKEND` (e.g. `vulkan`, `gl`) restricts the backends searched.
    pub fn open(choice: DeviceChoice) -> Result<Option<Self>, GpuError> {
        if choice == DeviceChoice::Cpu {
            return Ok(None);
        }
        // The same flags in debug and release builds: wgpu's default turns Vulkan's validation on
        // in debug builds, and its loader's messages ("Found no drivers!") would reach the user as
        // errors. WGPU_VALIDATION and WGPU_DEBUG still switch them on.
        let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
        descriptor.flags = wgpu::InstanceFlags::empty();
        let instance = wgpu::Instance::new(descriptor.with_env());
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        adapters.sort_by_key(|a| rank(a.get_info().device_type));
        let adapter = match adapters.into_iter().next() {
            Some(a) if choice == DeviceChoice::Gpu || a.get_info().device_type != wgpu::DeviceType::Cpu => a,
            Some(_) => return Ok(None),
            None if choice == DeviceChoice::Auto => return Ok(None),
            None => return Err(GpuError::NoAdapter),
        };
        let info = adapter.get_info();
        // The adapter's own limits: the fit's buffers grow with the video, and the defaults
        // (128 MiB a binding) are far below what real GPUs allow.
        let limits = adapter.limits();
        let f64 = adapter.features().contains(wgpu::Features::SHADER_F64);
        let descriptor = wgpu::DeviceDescriptor {
            label: Some("mocap"),
            required_features: if f64 { wgpu::Features::SHADER_F64 } else { wgpu::Features::empty() },
            required_limits: limits.clone(),
            ..Default::default()
        };
        let (device, queue) = match pollster::block_on(adapter.request_device(&descriptor)) {
            Ok(opened) => opened,
            // `auto` promises a working fit: a GPU whose driver refuses is a reason for the CPU.
            Err(e) if choice == DeviceChoice::Auto => {
                log::warn!(
                    "GPU adapter {}: cannot open a device ({e}); the fit runs on the CPU",
                    describe(&info)
                );
                return Ok(None);
            }
            Err(e) => return Err(GpuError::Device { adapter: describe(&info), reason: e.to_string() }),
        };
        Ok(Some(Self {
            device,
            queue,
            adapter: describe(&info),
            software: info.device_type == wgpu::DeviceType::Cpu,
            limits,
            f64,
        }))
    }

    /// Blocks until the queue's work is done.
    pub(crate) fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuError::Lost(e.to_string()))
    }
}

/// The run's GPU for `choice`, opened on first use and kept for the process (one wgpu context
/// per run, however many fits it makes: `bench fit` fits dozens of scenes). `None`: the CPU.
pub fn shared(choice: DeviceChoice) -> Result<Option<&'static Gpu>, GpuError> {
    static AUTO: OnceLock<Option<Gpu>> = OnceLock::new();
    static ASKED: OnceLock<Option<Gpu>> = OnceLock::new();
    let slot = match choice {
        DeviceChoice::Cpu => return Ok(None),
        DeviceChoice::Auto => &AUTO,
        DeviceChoice::Gpu => &ASKED,
    };
    if let Some(gpu) = slot.get() {
        return Ok(gpu.as_ref());
    }
    let opened = Gpu::open(choice)?;
    Ok(slot.get_or_init(|| opened).as_ref())
}
