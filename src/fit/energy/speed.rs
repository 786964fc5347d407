//! E_speed = λ Σ_t ‖Γ_t − Γ_{t−1}‖² over a person's consecutive frames: translations move smoothly.
//! Metres².
//!
//! **λ = 0.2 per frame pair at 30 frames/s, four times the paper's 0.05.** At the paper's weight
//! the fitted translations shook from frame to frame: on issue #14's hard scenes (30 frames/s,
//! keypoint noise that is correlated and heavy-tailed, a per-frame gamma on the disparity) the
//! roots' acceleration was 30–60 mm/frame² against the truth's 1–6, along the camera rays and
//! across them alike, and e_smooth 20 mm. The paper's weight balanced its own 2D term's scale, not
//! this one's. README "The translations' speed" has the measurements; the `paper-speed` variant of
//! `mocap bench fit` gives the paper's weight.
//!
//! **The frame rate.** A pair weighs λ · fps / 30, so the term is one integral over time,
//! (λ / 30) ∫ ‖Γ'‖² dt, whatever the rate: a prior on the motion, where the picture terms are one
//! observation per frame and so count more the more frames a second holds. A flat weight per pair
//! dragged 10-frames/s walkers (feet 39 cm off the floor on the street clip), and the paper's
//! 0.05 at 10 frames/s is close to this rule's 0.067, which did best of the weights tried there.

use super::{PersonAt, PersonTerm, Scope, Term};
use glam::DVec3;

/// The frame rate whose frame pairs weigh the term's weight (see the module's doc).
pub const REFERENCE_FPS: f64 = 30.0;

/// What one pair of consecutive frames weighs at `fps` frames a second, for the term's `weight`.
pub fn pair_weight(weight: f64, fps: f64) -> f64 {
    weight * fps / REFERENCE_FPS
}

/// `frames[i]` is the video frame of `transl[i]`; only consecutive video frames are paired;
/// `weight` is a pair's ([`pair_weight`]).
pub fn energy(transl: &[DVec3], frames: &[usize], weight: f64, grad: &mut [DVec3]) -> f64 {
    let mut value = 0.0;
    for i in 1..transl.len() {
        if frames[i] != frames[i - 1] + 1 {
            continue;
        }
        let d = transl[i] - transl[i - 1];
        value += weight * d.length_squared();
        grad[i] += d * (2.0 * weight);
        grad[i - 1] -= d * (2.0 * weight);
    }
    value
}

/// The term in the fit's registry, over each person's translations.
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
        *value += energy(&transl, frames, pair_weight(weight, at.problem.obs.meta.fps), &mut d);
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
            energy(&path, &frames, pair_weight(0.2, fps), &mut vec![DVec3::ZERO; count])
        };
        let (slow, fast) = (energy_at(10.0), energy_at(30.0));
        assert!((slow / fast - 1.0).abs() < 0.01, "10 frames/s: {slow}, 30: {fast}");
        // A flat weight per pair would charge the slower video three times as much.
        assert!((pair_weight(0.2, 30.0) - 0.2).abs() < 1e-15);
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
        let mut g = vec![DVec3::ZERO; 4];
        energy(&t, &frames, 0.05, &mut g);
        for i in 0..4 {
            for a in 0..3 {
                let h = 1e-6;
                let at = |d: f64| {
                    let mut p = t.clone();
                    p[i][a] += d;
                    energy(&p, &frames, 0.05, &mut [DVec3::ZERO; 4])
                };
                assert!((g[i][a] - (at(h) - at(-h)) / (2.0 * h)).abs() < 1e-9);
            }
        }
        assert_eq!(g[3], DVec3::ZERO, "frame 5 does not follow frame 2");
    }
}
