//! E_speed = λ R² Σ_t ‖Γ_t − Γ_{t−1}‖² / mean_t ‖Γ_t‖² over a person's consecutive frames:
//! translations move smoothly. The paper's term is λ Σ_t ‖Γ_t − Γ_{t−1}‖², in metres²; here each
//! person's steps are measured against their mean distance from the camera (times
//! [`REFERENCE_DISTANCE_M`], so at that distance the two agree). Dimensionless.
//!
//! **Relative to the distance.** A person's size and distance times one factor make the same
//! picture, and the paper's term, in metres, is smaller for the smaller, nearer person: it pulls
//! everyone towards the camera and shrinks them. At its weight the gauge (`fit::optimize::gauge`)
//! and the depth held that pull, but at four times it the hard held-out seed 31 shrank whole
//! (everyone 17–25 % small, MRPE 1 016 mm). Measured against the distance the term is the same for
//! every size along that line, so it cannot move anyone along it; and 2D noise of a pixel is a
//! step that grows with the distance, which this measure weighs the same near and far.
//!
//! **λ = 0.2 per frame pair at 30 frames/s, four times the paper's 0.05.** At the paper's weight
//! the fitted translations shook from frame to frame: on issue #14's hard scenes (30 frames/s,
//! keypoint noise that is correlated and heavy-tailed, a per-frame gamma on the disparity) the
//! roots' acceleration was 30–60 mm/frame² against the truth's 1–6, along the camera rays and
//! across them alike, and e_smooth 20 mm. The paper's weight balanced its own 2D term's scale, not
//! this one's. README "The translations' speed" has the measurements; the `paper-speed` variant of
//! `mocap bench fit` gives the paper's term and weight.
//!
//! **The frame rate.** A pair weighs λ · fps / 30, so the term is one integral over time,
//! (λ R² / 30) ∫ ‖Γ'‖² dt / mean ‖Γ‖², whatever the rate: a prior on the motion, where the picture terms are one
//! observation per frame and so count more the more frames a second holds. A flat weight per pair
//! dragged 10-frames/s walkers (feet 39 cm off the floor on the street clip), and the paper's
//! 0.05 at 10 frames/s is close to this rule's 0.067, which did best of the weights tried there.

use super::{PersonAt, PersonTerm, Scope, Term};
use glam::DVec3;

/// The frame rate whose frame pairs weigh the term's weight (see the module's doc).
pub const REFERENCE_FPS: f64 = 30.0;

/// The distance at which a step weighs what it does in the paper's term, in metres (about where
/// the hard scenes' people walk).
pub const REFERENCE_DISTANCE_M: f64 = 5.0;

/// What one pair of consecutive frames weighs at `fps` frames a second, for the term's `weight`.
pub fn pair_weight(weight: f64, fps: f64) -> f64 {
    weight * fps / REFERENCE_FPS
}

/// `frames[i]` is the video frame of `transl[i]`; only consecutive video frames are paired;
/// `weight` is a pair's ([`pair_weight`]). With `relative`, the steps are measured against the
/// mean distance (the fit's term); without, in metres (the paper's).
pub fn energy(transl: &[DVec3], frames: &[usize], weight: f64, relative: bool, grad: &mut [DVec3]) -> f64 {
    let mut steps = 0.0;
    let mut d_steps = vec![DVec3::ZERO; transl.len()];
    for i in 1..transl.len() {
        if frames[i] != frames[i - 1] + 1 {
            continue;
        }
        let d = transl[i] - transl[i - 1];
        steps += d.length_squared();
        d_steps[i] += d * 2.0;
        d_steps[i - 1] -= d * 2.0;
    }
    if !relative {
        for (g, d) in grad.iter_mut().zip(&d_steps) {
            *g += *d * weight;
        }
        return weight * steps;
    }
    // E = w R² S / m with m = mean ‖Γ‖²: dE/dΓ_i = w R² (dS/dΓ_i / m − S / m² · 2Γ_i / N).
    let count = transl.len().max(1) as f64;
    let mean_square = (transl.iter().map(|t| t.length_squared()).sum::<f64>() / count).max(1e-12);
    let w = weight * REFERENCE_DISTANCE_M * REFERENCE_DISTANCE_M / mean_square;
    let value = w * steps;
    for ((g, d), t) in grad.iter_mut().zip(&d_steps).zip(transl) {
        *g += *d * w - *t * (2.0 * value / (mean_square * count));
    }
    value
}

/// The term in the fit's registry, over each person's translations; `relative: false` is the
/// paper's term in metres (the `paper-speed` bench variant).
pub struct Speed;

impl Term for Speed {
    fn name(&self) -> &'static str {
        "speed"
    }
    fn default_weight(&self) -> f64 {
        0.2
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Person(self)
    }
}

impl PersonTerm for Speed {
    fn add(&self, at: &PersonAt<'_>, weight: f64, value: &mut f64, grad: &mut [f64]) {
        let (layout, n) = (&at.problem.layout, at.person);
        let frames = &at.problem.people[n].frames;
        let transl: Vec<DVec3> = (0..frames.len()).map(|i| layout.translation(at.x, n, i)).collect();
        let mut d = vec![DVec3::ZERO; transl.len()];
        let w = pair_weight(weight, at.problem.obs.meta.fps);
        *value += energy(&transl, frames, w, at.problem.config.speed_relative, &mut d);
        for (i, g) in d.iter().enumerate() {
            let o = layout.frame(n, i) + 72;
            for a in 0..3 {
                grad[o + a] += g[a];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_motion_costs_the_same_at_any_frame_rate() {
        // Two seconds of walking at 1.4 m/s with a sway, sampled at 10 and at 30 frames/s.
        let energy_at = |fps: f64| {
            let count = (2.0 * fps) as usize + 1;
            let path: Vec<DVec3> = (0..count)
                .map(|i| {
                    let t = i as f64 / fps;
                    DVec3::new(1.4 * t, 0.0, 5.0 + 0.05 * (3.0 * t).sin())
                })
                .collect();
            let frames: Vec<usize> = (0..count).collect();
            energy(&path, &frames, pair_weight(0.2, fps), true, &mut vec![DVec3::ZERO; count])
        };
        let (slow, fast) = (energy_at(10.0), energy_at(30.0));
        assert!((slow / fast - 1.0).abs() < 0.01, "10 frames/s: {slow}, 30: {fast}");
        // A flat weight per pair would charge the slower video three times as much.
        assert!((pair_weight(0.2, 30.0) - 0.2).abs() < 1e-15);
    }

    #[test]
    fn a_person_twice_as_far_and_twice_as_large_costs_the_same() {
        // The same picture: the relative term has no pull along the line; the paper's, in metres,
        // charges the far one four times as much, and so pulls everyone nearer and smaller.
        let near = vec![DVec3::new(0.0, 0.1, 4.0), DVec3::new(0.05, 0.1, 4.1), DVec3::new(0.12, 0.08, 4.15)];
        let far: Vec<DVec3> = near.iter().map(|t| *t * 2.0).collect();
        let frames = [0, 1, 2];
        let cost = |t: &[DVec3], relative| energy(t, &frames, 0.2, relative, &mut [DVec3::ZERO; 3]);
        assert!((cost(&far, true) / cost(&near, true) - 1.0).abs() < 1e-12);
        assert!((cost(&far, false) / cost(&near, false) - 4.0).abs() < 1e-12);
        // At the reference distance the two measures agree.
        let at_reference: Vec<DVec3> =
            near.iter().map(|t| *t * (REFERENCE_DISTANCE_M / near[1].length())).collect();
        let (relative, metres) = (cost(&at_reference, true), cost(&at_reference, false));
        assert!((relative / metres - 1.0).abs() < 0.05, "{relative} against {metres}");
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let t = vec![
            DVec3::new(0.0, 0.1, 3.0),
            DVec3::new(0.05, 0.1, 3.1),
            DVec3::new(0.2, 0.0, 3.0),
            DVec3::new(0.3, 0.0, 2.9),
        ];
        let frames = [0, 1, 2, 5];
        for relative in [true, false] {
            let mut g = vec![DVec3::ZERO; 4];
            energy(&t, &frames, 0.05, relative, &mut g);
            for i in 0..4 {
                for a in 0..3 {
                    let h = 1e-6;
                    let at = |d: f64| {
                        let mut p = t.clone();
                        p[i][a] += d;
                        energy(&p, &frames, 0.05, relative, &mut [DVec3::ZERO; 4])
                    };
                    let numeric = (at(h) - at(-h)) / (2.0 * h);
                    assert!(
                        (g[i][a] - numeric).abs() < 1e-9,
                        "relative {relative}: {} against {numeric}",
                        g[i][a]
                    );
                }
            }
            if !relative {
                assert_eq!(g[3], DVec3::ZERO, "frame 5 does not follow frame 2");
            }
        }
    }
}
