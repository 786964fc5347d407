//! The flat state vector the optimiser moves, and the transforms from its variables to the
//! model's: per person β and x with scale s = 1.1ˣ; per person-frame θ (72) and Γ (3); per
//! video frame a, b with z_near = softplus(a) and z_far = z_near + 1 + softplus(b).

use glam::DVec3;

use super::super::energy::softplus;

/// Values per person-frame: θ (72), then Γ (3).
pub const FRAME_BLOCK: usize = 75;

/// The base of the scale variable: s = SCALE_BASEˣ.
pub const SCALE_BASE: f64 = 1.1;

/// The scale s of scale variable x.
pub fn scale(x: f64) -> f64 {
    SCALE_BASE.powf(x)
}

/// The scale variable x of scale s.
pub fn scale_variable(s: f64) -> f64 {
    s.ln() / SCALE_BASE.ln()
}

/// dE/dx from dE/ds at scale s (s = 1.1ˣ, so ds/dx = s ln 1.1).
pub fn chain_scale(d_scale: f64, s: f64) -> f64 {
    d_scale * s * SCALE_BASE.ln()
}

/// Offsets of each variable block in the flat state vector.
pub struct Layout {
    pub num_betas: usize,
    /// Per person: start of [β, x], start of its frames' [θ, Γ] blocks.
    person: Vec<(usize, usize)>,
    /// Start of the per-video-frame range variables [a, b].
    pub range: usize,
    pub len: usize,
}

impl Layout {
    /// `frames[n]`: how many frames person n has.
    pub fn new(frames: impl IntoIterator<Item = usize>, num_betas: usize, num_frames: usize) -> Self {
        let mut offset = 0;
        let mut person = Vec::new();
        for count in frames {
            let shape = offset;
            offset += num_betas + 1;
            person.push((shape, offset));
            offset += FRAME_BLOCK * count;
        }
        let range = offset;
        Self { num_betas, person, range, len: range + 2 * num_frames }
    }

    pub fn betas(&self, n: usize) -> std::ops::Range<usize> {
        self.person[n].0..self.person[n].0 + self.num_betas
    }

    pub fn scale(&self, n: usize) -> usize {
        self.person[n].0 + self.num_betas
    }

    /// Start of person n's frame i block: θ at +0..72, Γ at +72..75.
    pub fn frame(&self, n: usize, i: usize) -> usize {
        self.person[n].1 + FRAME_BLOCK * i
    }

    pub fn pose(&self, n: usize, i: usize) -> std::ops::Range<usize> {
        self.frame(n, i)..self.frame(n, i) + 72
    }

    pub fn translation(&self, x: &[f64], n: usize, i: usize) -> DVec3 {
        DVec3::from_slice(&x[self.frame(n, i) + 72..self.frame(n, i) + 75])
    }

    /// (z_near, z_far) of video frame t and their derivatives with respect to (a, b).
    pub fn range_of(&self, x: &[f64], t: usize) -> ((f64, f64), (f64, f64)) {
        let (near, d_near) = softplus(x[self.range + 2 * t]);
        let (gap, d_gap) = softplus(x[self.range + 2 * t + 1]);
        ((near, near + 1.0 + gap), (d_near, d_gap))
    }

    /// Sets video frame t's range to (z_near, z_far); z_far is kept at least a millimetre beyond
    /// z_near + 1 (the parametrisation's floor).
    pub fn set_range(&self, x: &mut [f64], t: usize, z_near: f64, z_far: f64) {
        let inverse_softplus = |y: f64| if y > 30.0 { y } else { y.max(1e-9).exp_m1().ln() };
        x[self.range + 2 * t] = inverse_softplus(z_near);
        x[self.range + 2 * t + 1] = inverse_softplus((z_far - z_near - 1.0).max(1e-3));
    }

    /// Adds dE/d(z_near, z_far) per video frame into the gradient of (a, b): z_near = softplus(a),
    /// z_far = z_near + 1 + softplus(b).
    pub fn add_range_gradient(&self, x: &[f64], d_ranges: &[(f64, f64)], grad: &mut [f64]) {
        for (t, (dn, df)) in d_ranges.iter().enumerate() {
            let (_, (sa, sb)) = self.range_of(x, t);
            grad[self.range + 2 * t] += (dn + df) * sa;
            grad[self.range + 2 * t + 1] += df * sb;
        }
    }
}
