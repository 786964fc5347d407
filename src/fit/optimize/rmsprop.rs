//! RMSprop with momentum, PyTorch's formulation, with the learning rate decayed after each step,
//! on the CPU ([`RmsProp`]) or on the GPU (`gpu::RmsPropOnGpu`, its twin).

use crate::gpu::{GpuError, RmsPropOnGpu};

pub struct RmsProp {
    alpha: f64,
    momentum: f64,
    decay: f64,
    learning_rate: f64,
    /// Running mean of squared gradients, and the momentum buffer, per variable.
    square: Vec<f64>,
    velocity: Vec<f64>,
}

impl RmsProp {
    pub fn new(len: usize, learning_rate: f64, alpha: f64, momentum: f64, decay: f64) -> Self {
        Self { alpha, momentum, decay, learning_rate, square: vec![0.0; len], velocity: vec![0.0; len] }
    }

    /// One step of `x` against `grad`.
    pub fn step(&mut self, x: &mut [f64], grad: &[f64]) {
        for i in 0..x.len() {
            self.square[i] = self.alpha * self.square[i] + (1.0 - self.alpha) * grad[i] * grad[i];
            self.velocity[i] = self.momentum * self.velocity[i] + grad[i] / (self.square[i].sqrt() + 1e-8);
            x[i] -= self.learning_rate * self.velocity[i];
        }
        self.learning_rate *= self.decay;
    }
}

/// The step where the fit runs: beside the GPU's skinning, on the GPU.
pub enum Step<'g> {
    Cpu(RmsProp),
    Gpu(RmsPropOnGpu<'g>),
}

impl Step<'_> {
    pub fn step(&mut self, x: &mut [f64], grad: &[f64]) -> Result<(), GpuError> {
        match self {
            Self::Cpu(r) => {
                r.step(x, grad);
                Ok(())
            }
            Self::Gpu(r) => r.step(x, grad),
        }
    }
}
