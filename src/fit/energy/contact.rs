//! E_contact = λ Σ_{t,n} ρ(g·(v* − p̄)) [‖v* − p̄‖ < ζ]: the lowest vertex v* of a body along
//! gravity g is pulled onto the scene where the scene is near it. p̄ is the mean of v*'s nearest
//! scene points (the reference: 32), ζ = 20 cm (the paper's threshold). ρ is a Charbonnier
//! (smooth L1) penalty, ρ(d) = √(d² + ε²) − ε with ε = 1 cm: like the reference's L1 it pulls with
//! a constant force however far the foot floats, yet it has a gradient at zero. Metres.
//!
//! Differences to the reference (research/reference-implementation.md, trap 7): gravity comes
//! from the floor plane fitted to the scene cloud rather than the camera's y axis; the pull acts
//! on the vertex, so it reaches pose, scale and translation through the body (the reference moves
//! only the vertical translation with a detached target); the ζ gate applies (the reference pulls
//! every person in every frame, even a jumping one); no 2 cm offset below the floor point.

use super::{FrameAt, FrameGradient, PersonFrameTerm, Scope, Stage, Term};
use glam::DVec3;

/// Smoothing of the penalty near zero, metres.
pub const EPSILON_M: f64 = 0.01;

/// Value for one body; adds dE/dv* into `d_foot`. `target` is p̄; `gravity` is a unit vector
/// pointing down.
pub fn energy(
    foot: DVec3,
    target: DVec3,
    gravity: DVec3,
    zeta_m: f64,
    weight: f64,
    d_foot: &mut DVec3,
) -> f64 {
    if (foot - target).length() >= zeta_m {
        return 0.0;
    }
    let d = gravity.dot(foot - target);
    let root = (d * d + EPSILON_M * EPSILON_M).sqrt();
    *d_foot += gravity * (weight * d / root);
    weight * (root - EPSILON_M)
}

/// The index of the lowest of `vertices` along `gravity` (the largest projection on it).
pub fn lowest(vertices: &[DVec3], gravity: DVec3) -> Option<usize> {
    // Each vertex's height once (a `max_by` comparing heights computes every one twice); the last
    // of equal heights wins, as `max_by` has it.
    let mut best: Option<(usize, f64)> = None;
    for (i, v) in vertices.iter().enumerate() {
        let d = gravity.dot(*v);
        if best.is_none_or(|(_, b)| d.total_cmp(&b).is_ge()) {
            best = Some((i, d));
        }
    }
    best.map(|(i, _)| i)
}

/// The term in the fit's registry: the body's footing against the scene cloud.
pub struct Contact;

impl Term for Contact {
    fn name(&self) -> &'static str {
        "contact"
    }
    fn default_weight(&self) -> f64 {
        0.001
    }
    fn stage(&self) -> Stage {
        Stage::EnergyTwo
    }
    fn scope(&self) -> Scope<'_> {
        Scope::PersonFrame(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "E_contact pulls the lowest vertex along the floor's gravity, gated by zeta = 20 cm, through the whole body",
        ]
    }
}

impl PersonFrameTerm for Contact {
    fn add(&self, at: &FrameAt<'_>, weight: f64, value: &mut f64, grad: &mut FrameGradient<'_>) {
        let Some(footing) = at.footing else { return };
        let Some(target) = footing.scene_target else { return };
        let zeta = at.problem.config.contact_zeta_m;
        let mut d = DVec3::ZERO;
        *value += energy(at.body.vertices[footing.vertex], target, at.gravity, zeta, weight, &mut d);
        grad.vertices[footing.vertex] += d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let gravity = DVec3::new(0.1, 1.0, -0.2).normalize();
        let target = DVec3::new(0.3, 1.5, 4.0);
        for foot in [DVec3::new(0.32, 1.41, 4.05), DVec3::new(0.28, 1.58, 3.96), target] {
            let mut g = DVec3::ZERO;
            energy(foot, target, gravity, 0.2, 0.001, &mut g);
            for a in 0..3 {
                let h = 1e-7;
                let (mut p, mut m) = (foot, foot);
                p[a] += h;
                m[a] -= h;
                let e = |f| energy(f, target, gravity, 0.2, 0.001, &mut DVec3::default());
                let numeric = (e(p) - e(m)) / (2.0 * h);
                assert!((g[a] - numeric).abs() < 1e-9, "{a}: {} vs {numeric}", g[a]);
            }
        }
    }

    #[test]
    fn pulls_along_gravity_only_within_zeta() {
        let gravity = DVec3::Y;
        let target = DVec3::new(0.0, 1.6, 4.0);
        // 10 cm above the floor point (y down): pulled down, i.e. towards +y.
        let mut g = DVec3::ZERO;
        let e = energy(target - DVec3::Y * 0.1, target, gravity, 0.2, 1.0, &mut g);
        assert!(e > 0.08 && e < 0.1, "{e}");
        assert!(g.y < 0.0 && g.x == 0.0 && g.z == 0.0, "{g}");
        // 30 cm away: no contact.
        let mut g = DVec3::ZERO;
        assert_eq!(energy(target - DVec3::Y * 0.3, target, gravity, 0.2, 1.0, &mut g), 0.0);
        assert_eq!(g, DVec3::ZERO);
        let vertices = [DVec3::new(0.0, 1.0, 4.0), DVec3::new(0.0, 1.7, 4.0), DVec3::new(0.0, 1.2, 4.0)];
        assert_eq!(lowest(&vertices, gravity), Some(1));
    }
}
