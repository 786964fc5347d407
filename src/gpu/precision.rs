//! The float type the kernels compute in, and the conversions of values to and from the device.

/// f64 where the adapter has it (`SHADER_F64`: NVIDIA's and AMD's GPUs, lavapipe), else f32.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    /// The precision a kernel runs in on `gpu` unless a test asks for another.
    pub fn best(gpu: &super::Gpu) -> Self {
        if gpu.f64 { Self::F64 } else { Self::F32 }
    }

    /// A kernel's WGSL `source` in this precision: every shader declares `alias real = f32;`.
    pub fn source(self, source: &str) -> String {
        match self {
            Self::F32 => source.to_string(),
            Self::F64 => source.replacen("alias real = f32;", "alias real = f64;", 1),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::F64 => "f64",
        }
    }

    pub(super) fn bytes(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// `values` as the device's floats.
    pub(super) fn encode(self, values: impl IntoIterator<Item = f64>) -> Vec<u8> {
        match self {
            Self::F32 => values.into_iter().flat_map(|v| (v as f32).to_ne_bytes()).collect(),
            Self::F64 => values.into_iter().flat_map(f64::to_ne_bytes).collect(),
        }
    }

    pub(super) fn decode(self, bytes: &[u8]) -> Vec<f64> {
        match self {
            Self::F32 => {
                bytes.chunks_exact(4).map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]]) as f64).collect()
            }
            Self::F64 => bytes
                .chunks_exact(8)
                .map(|b| f64::from_ne_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
                .collect(),
        }
    }
}
