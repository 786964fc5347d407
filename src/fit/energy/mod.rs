//! The energy terms of the fit, one per file: each gives its value and its gradient with respect
//! to what it reads directly (posed joints and vertices, the depth range, the variables), and has
//! a finite-difference test. Weights are the paper's and the reference's (DESIGN §1).

pub mod depth;
pub mod joints;
pub mod prior;
pub mod scale;
pub mod speed;

/// The weights of the terms; `0` switches a term off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    pub joints: f64,
    pub depth: f64,
    pub smpl: f64,
    pub scale: f64,
    pub speed: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self { joints: 1.0, depth: 0.05, smpl: 0.002, scale: 1e-4, speed: 0.05 }
    }
}

/// Softplus log(1 + eˣ) and its derivative, computed without overflow.
pub fn softplus(x: f64) -> (f64, f64) {
    let sigmoid = 1.0 / (1.0 + (-x).exp());
    let value = if x > 30.0 { x } else { x.exp().ln_1p() };
    (value, sigmoid)
}
