use thiserror::Error;

/// What can go wrong on the GPU path; each is one line for the user.
#[derive(Debug, Error)]
pub enum GpuError {
    #[error(
        "--device gpu: no GPU adapter found (install a Vulkan driver, e.g. Mesa's mesa-vulkan-drivers, or use --device cpu)"
    )]
    NoAdapter,
    #[error("GPU adapter {adapter}: cannot open a device: {reason}")]
    Device { adapter: String, reason: String },
    #[error("GPU: {what} needs {needed} bytes in one buffer; the adapter allows {allowed}")]
    TooLarge { what: &'static str, needed: u64, allowed: u64 },
    #[error("GPU adapter {adapter} does not compute in f64")]
    NoF64 { adapter: String },
    #[error("GPU: the device stopped responding: {0}")]
    Lost(String),
    #[error("GPU: out of device memory: {0}")]
    OutOfMemory(String),
    #[error("GPU: the driver refused the work: {0}")]
    Refused(String),
    #[error("GPU: cannot read results back: {0}")]
    Readback(String),
}
