//! Signal filters shared by the stages: the 1€ filter (Casiez, Roussel and Vogel, CHI 2012), an
//! adaptive low-pass filter whose cutoff rises with the signal's speed, so slow motion is smoothed
//! hard (no jitter) and fast motion little (little lag).
//!
//! For sample x_i arriving Δt seconds after the previous one, with filtered value x̂_{i−1} and
//! filtered derivative dx̂_{i−1}:
//!
//! ```text
//! α(f_c)  = r / (r + 1),  r = 2π · f_c · Δt          smoothing factor of a first-order low-pass
//! dx_i    = (x_i − x̂_{i−1}) / Δt                     raw speed
//! dx̂_i    = α(d_cutoff) · dx_i + (1 − α(d_cutoff)) · dx̂_{i−1}
//! f_c     = min_cutoff + β · |dx̂_i|                  the adaptive cutoff
//! x̂_i     = α(f_c) · x_i + (1 − α(f_c)) · x̂_{i−1}
//! ```
//!
//! The first sample passes through unchanged (x̂_0 = x_0, dx̂_0 = 0). Cutoffs are in Hz, Δt in
//! seconds; β has the unit 1 / (signal unit), so its value depends on how the signal is scaled
//! (the reference filters 2D keypoints as fractions of the image size, see
//! [`OneEuroParams::KEYPOINTS_2D`]).
//!
//! The reference implementation advances its clock by i/fps at step i, so its step grows along
//! the video and the smoothing fades; here the step is whatever the caller passes, and the
//! sequence helpers use one constant step (1/fps per frame).

/// The 1€ filter's three parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OneEuroParams {
    /// Cutoff at zero speed, Hz: lower = smoother when still.
    pub min_cutoff_hz: f64,
    /// Cutoff increase per unit of speed (1 / signal unit): higher = less lag when moving.
    pub beta: f64,
    /// Cutoff of the low-pass on the speed estimate, Hz.
    pub d_cutoff_hz: f64,
}

impl OneEuroParams {
    /// The reference's 2D keypoint pre-filter: coordinates as fractions of the image width and
    /// height, run forward and backward and averaged.
    pub const KEYPOINTS_2D: Self = Self { min_cutoff_hz: 0.01, beta: 25.0, d_cutoff_hz: 1.0 };
}

/// The smoothing factor α of a first-order low-pass with cutoff `cutoff_hz` at step `dt_s`.
pub fn smoothing_factor(cutoff_hz: f64, dt_s: f64) -> f64 {
    let r = 2.0 * std::f64::consts::PI * cutoff_hz * dt_s;
    r / (r + 1.0)
}

/// A causal 1€ filter over one scalar channel (see the module documentation for the formula).
#[derive(Debug, Clone, PartialEq)]
pub struct OneEuroFilter {
    params: OneEuroParams,
    /// (x̂, dx̂) after the last sample; `None` before the first.
    state: Option<(f64, f64)>,
}

impl OneEuroFilter {
    pub fn new(params: OneEuroParams) -> Self {
        Self { params, state: None }
    }

    pub fn params(&self) -> OneEuroParams {
        self.params
    }

    /// The last filtered value, `None` before the first sample.
    pub fn value(&self) -> Option<f64> {
        self.state.map(|(x, _)| x)
    }

    /// Forgets the past: the next sample passes through unchanged.
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// Filters sample `x`, which arrives `dt_s` seconds (> 0) after the previous one; the step
    /// is ignored for the first sample.
    pub fn filter(&mut self, x: f64, dt_s: f64) -> f64 {
        let Some((x_prev, dx_prev)) = self.state else {
            self.state = Some((x, 0.0));
            return x;
        };
        let p = &self.params;
        let dx = (x - x_prev) / dt_s;
        let a_d = smoothing_factor(p.d_cutoff_hz, dt_s);
        let dx_hat = a_d * dx + (1.0 - a_d) * dx_prev;
        let cutoff = p.min_cutoff_hz + p.beta * dx_hat.abs();
        let a = smoothing_factor(cutoff, dt_s);
        let x_hat = a * x + (1.0 - a) * x_prev;
        self.state = Some((x_hat, dx_hat));
        x_hat
    }
}

/// Runs a causal 1€ filter over `samples` taken every `dt_s` seconds.
///
/// With `valid`, samples marked `false` are passed through unchanged and leave the filter's
/// state alone; the next valid sample is filtered with the real elapsed time (a multiple of
/// `dt_s`), so a gap neither resets the filter nor bends the step.
///
/// # Panics
/// If `dt_s` is not a positive finite number, or `valid` has another length than `samples`.
pub fn one_euro_forward(
    samples: &[f64],
    valid: Option<&[bool]>,
    dt_s: f64,
    params: OneEuroParams,
) -> Vec<f64> {
    check_sequence(samples, valid, dt_s);
    let mut filter = OneEuroFilter::new(params);
    let mut out = Vec::with_capacity(samples.len());
    // Steps since the last valid sample.
    let mut steps = 1.0;
    for (i, &x) in samples.iter().enumerate() {
        if valid.is_some_and(|v| !v[i]) {
            out.push(x);
            steps += 1.0;
            continue;
        }
        out.push(filter.filter(x, steps * dt_s));
        steps = 1.0;
    }
    out
}

/// The average of a forward and a backward (time-reversed) pass of [`one_euro_forward`]: each
/// pass lags behind the motion in its own direction, so their mean has no lag on a steady trend
/// and smooths as much. The reference pre-filters 2D keypoints this way.
///
/// # Panics
/// As [`one_euro_forward`].
pub fn one_euro_forward_backward(
    samples: &[f64],
    valid: Option<&[bool]>,
    dt_s: f64,
    params: OneEuroParams,
) -> Vec<f64> {
    let forward = one_euro_forward(samples, valid, dt_s, params);
    let reversed: Vec<f64> = samples.iter().rev().copied().collect();
    let reversed_valid: Option<Vec<bool>> = valid.map(|v| v.iter().rev().copied().collect());
    let backward = one_euro_forward(&reversed, reversed_valid.as_deref(), dt_s, params);
    forward.iter().zip(backward.iter().rev()).map(|(f, b)| 0.5 * (f + b)).collect()
}

fn check_sequence(samples: &[f64], valid: Option<&[bool]>, dt_s: f64) {
    assert!(dt_s.is_finite() && dt_s > 0.0, "the 1€ filter needs a positive time step, got {dt_s}");
    if let Some(v) = valid {
        assert_eq!(v.len(), samples.len(), "one validity flag per sample");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 25.0;

    fn params() -> OneEuroParams {
        OneEuroParams::KEYPOINTS_2D
    }

    /// A deterministic noise in [-1, 1).
    fn noise(i: usize) -> f64 {
        crate::body::synthetic::uniform(77, i as u64) * 2.0 - 1.0
    }

    #[test]
    fn smoothing_factor_is_the_first_order_low_pass() {
        // r = 2π·fc·Δt = 1 → α = 1/2.
        let fc = 1.0 / (2.0 * std::f64::consts::PI * DT);
        assert!((smoothing_factor(fc, DT) - 0.5).abs() < 1e-12);
        assert_eq!(smoothing_factor(0.0, DT), 0.0);
        assert!(smoothing_factor(1e9, DT) > 0.999_999);
    }

    #[test]
    fn first_sample_passes_and_a_constant_signal_is_unchanged() {
        let signal = vec![0.37; 200];
        for out in [
            one_euro_forward(&signal, None, DT, params()),
            one_euro_forward_backward(&signal, None, DT, params()),
        ] {
            assert!(out.iter().all(|&x| (x - 0.37).abs() < 1e-15), "{out:?}");
        }
        let mut f = OneEuroFilter::new(params());
        assert_eq!(f.value(), None);
        assert_eq!(f.filter(2.5, DT), 2.5);
        assert_eq!(f.value(), Some(2.5));
    }

    #[test]
    fn one_step_matches_the_formula() {
        let p = OneEuroParams { min_cutoff_hz: 1.0, beta: 0.5, d_cutoff_hz: 2.0 };
        let mut f = OneEuroFilter::new(p);
        f.filter(1.0, DT);
        let got = f.filter(2.0, DT);
        let dx_hat = smoothing_factor(2.0, DT) * (2.0 - 1.0) / DT;
        let a = smoothing_factor(1.0 + 0.5 * dx_hat, DT);
        assert!((got - (a * 2.0 + (1.0 - a) * 1.0)).abs() < 1e-12);
    }

    #[test]
    fn noise_is_reduced_on_a_still_signal() {
        let signal: Vec<f64> = (0..300).map(|i| 0.5 + 0.002 * noise(i)).collect();
        let out = one_euro_forward_backward(&signal, None, DT, params());
        let rms = |x: &[f64]| (x.iter().map(|v| (v - 0.5).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        assert!(rms(&out[20..280]) < 0.5 * rms(&signal[20..280]), "{} vs {}", rms(&out), rms(&signal));
    }

    #[test]
    fn forward_backward_has_no_lag_on_a_ramp_where_forward_lags() {
        // A steady slow drift, 0.05 image widths per second.
        let signal: Vec<f64> = (0..250).map(|i| 0.2 + 0.05 * i as f64 * DT).collect();
        let forward = one_euro_forward(&signal, None, DT, params());
        let both = one_euro_forward_backward(&signal, None, DT, params());
        let mid = 125;
        let lag = signal[mid] - forward[mid];
        assert!(lag > 1e-3, "the causal filter lags behind a ramp: {lag}");
        assert!((both[mid] - signal[mid]).abs() < 0.05 * lag, "{} vs {}", both[mid], signal[mid]);
    }

    #[test]
    fn the_time_step_is_constant_along_the_sequence() {
        // The same step response placed early or late in a sequence must come out the same; the
        // reference's growing step would smooth the late one less.
        let step = |start: usize| -> Vec<f64> {
            let signal: Vec<f64> = (0..400).map(|i| if i < start { 0.0 } else { 0.1 }).collect();
            one_euro_forward(&signal, None, DT, params())[start..start + 30].to_vec()
        };
        let (early, late) = (step(10), step(300));
        for (a, b) in early.iter().zip(&late) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn invalid_samples_pass_through_and_leave_the_state_alone() {
        let signal = [0.0, 0.0, 9.0, 9.0, 0.0, 0.0];
        let valid = [true, true, false, false, true, true];
        let out = one_euro_forward(&signal, Some(&valid), DT, params());
        assert_eq!(out[2], 9.0);
        assert_eq!(out[3], 9.0);
        assert!(out[4].abs() < 1e-15 && out[5].abs() < 1e-15, "{out:?}");
        // A gap is filtered with its real duration: two steps of Δt after one skipped sample.
        let p = OneEuroParams { min_cutoff_hz: 1.0, beta: 0.0, d_cutoff_hz: 1.0 };
        let gapped = one_euro_forward(&[0.0, 5.0, 1.0], Some(&[true, false, true]), DT, p);
        let direct = one_euro_forward(&[0.0, 1.0], None, 2.0 * DT, p);
        assert!((gapped[2] - direct[1]).abs() < 1e-12);
    }
}
