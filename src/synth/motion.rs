//! Procedural motion: where each person is, which way they face and how their limbs move.
//!
//! Walkers go round a closed loop (out along their path and back along a parallel line 0.6 m to
//! the side), facing the direction they move, smoothed over ±0.25 s so corners become turns. The
//! gait is a walk cycle whose phase advances with the distance walked: one cycle (two steps) per
//! 1.45 leg lengths, the leg being about half the body's height, so small people take small, fast
//! steps. Hips, knees and ankles follow the cycle, arms swing against the legs. Standing people sway
//! a little. The vertical position is set afterwards so the lowest vertex touches the floor.
//!
//! Performers of a captured clip ([`super::capture`]) do what the capture did, scaled to their
//! legs: ground covered and pelvis height by the ratio of leg lengths, time by its square root
//! (a smaller body at the same Froude number), starting at their spot and heading.

use glam::{DMat3, DVec2};

use super::capture;
use super::scene::{Path, PersonSpec};
use crate::body::NUM_POSE_PARAMS;
use crate::body::rotation::axis_angle;

/// Position on the floor (world x, z), heading and the pose without its root rotation.
#[derive(Debug, Clone)]
pub struct PersonState {
    pub position: DVec2,
    /// Radians about world +y; 0 faces +z, π faces the camera.
    pub yaw: f64,
    /// 72 axis-angle values in the body's own frame; the root entry is zero.
    pub local_pose: Vec<f64>,
    /// The root's orientation after its heading: a captured body leans, bows and spins off the
    /// vertical; the procedural ones stay upright (identity).
    pub lean: DMat3,
    /// The pelvis above the floor, metres, when the motion says (a capture: jumps leave the
    /// floor); `None` puts the lowest vertex on the floor.
    pub pelvis_height_m: Option<f64>,
}

const L_HIP: usize = 1;
const R_HIP: usize = 2;
const SPINE1: usize = 3;
const L_KNEE: usize = 4;
const R_KNEE: usize = 5;
const L_ANKLE: usize = 7;
const R_ANKLE: usize = 8;
const L_SHOULDER: usize = 16;
const R_SHOULDER: usize = 17;
const L_ELBOW: usize = 18;
const R_ELBOW: usize = 19;

/// The loop a walker follows: the path out, then back 0.6 m to its side.
fn walking_loop(waypoints: &[(f64, f64)]) -> Vec<DVec2> {
    let out: Vec<DVec2> = waypoints.iter().map(|&(x, z)| DVec2::new(x, z)).collect();
    let (first, last) = (out[0], out[out.len() - 1]);
    let along = (last - first).normalize_or(DVec2::X);
    let side = DVec2::new(-along.y, along.x) * 0.6;
    let mut points = out.clone();
    points.extend(out.iter().rev().map(|p| *p + side));
    points
}

/// The point at arc length `d` along the closed polyline.
fn point_on_loop(points: &[DVec2], d: f64) -> DVec2 {
    let n = points.len();
    let lengths: Vec<f64> = (0..n).map(|i| (points[(i + 1) % n] - points[i]).length()).collect();
    let total: f64 = lengths.iter().sum();
    let mut d = d.rem_euclid(total.max(1e-9));
    for i in 0..n {
        if d <= lengths[i] {
            return points[i].lerp(points[(i + 1) % n], d / lengths[i].max(1e-12));
        }
        d -= lengths[i];
    }
    points[0]
}

fn set(pose: &mut [f64], joint: usize, rotation: DMat3) {
    pose[3 * joint..3 * joint + 3].copy_from_slice(&axis_angle(&rotation).to_array());
}

/// Arms lowered from the T-pose (`down` radians) and swung forward by `swing` (positive = back).
fn arm(left: bool, down: f64, swing: f64) -> DMat3 {
    let lower = DMat3::from_rotation_z(if left { -down } else { down });
    DMat3::from_rotation_x(swing) * lower
}

/// The state of a person `t_s` seconds into the scene. `cycle_m` is the distance one gait cycle
/// (two steps) carries the body, measured for this body by [`gait_cycle_m`], so that the path's
/// schedule and the legs agree; `leg_m` is the body's hip-to-ankle length (captured motion is
/// scaled by it).
pub fn person_state(spec: &PersonSpec, cycle_m: f64, leg_m: f64, t_s: f64) -> PersonState {
    let mut pose = vec![0.0; NUM_POSE_PARAMS];
    let upright = |position: DVec2, yaw: f64, local_pose: Vec<f64>| PersonState {
        position,
        yaw,
        local_pose,
        lean: DMat3::IDENTITY,
        pelvis_height_m: None,
    };
    match &spec.path {
        Path::Capture { clip, at, yaw, time_offset_s } => {
            let clip = capture::clip(clip).expect("scenes name clips that exist");
            let k = leg_m / clip.leg_m;
            let sample = clip.sample(time_offset_s + t_s / k.sqrt());
            let ground = k * capture::rotate(sample.ground, *yaw);
            let mut local_pose = sample.pose;
            let lean = crate::body::rotation::rodrigues(glam::DVec3::from_slice(&local_pose[..3]));
            local_pose[..3].fill(0.0);
            PersonState {
                position: DVec2::new(at.0, at.1) + ground,
                yaw: yaw + sample.yaw,
                local_pose,
                lean,
                pelvis_height_m: Some(k * sample.height_m),
            }
        }
        Path::Stand { at, yaw } => {
            // A slow sway: weight shifting and breathing-sized arm motion.
            let sway = (t_s * 0.7 + spec.phase_offset_m).sin();
            set(&mut pose, L_SHOULDER, arm(true, 1.3 + 0.03 * sway, 0.05 * sway));
            set(&mut pose, R_SHOULDER, arm(false, 1.3 - 0.03 * sway, -0.05 * sway));
            set(&mut pose, L_ELBOW, DMat3::from_rotation_y(-0.15));
            set(&mut pose, R_ELBOW, DMat3::from_rotation_y(0.15));
            set(&mut pose, L_HIP, DMat3::from_rotation_z(0.03 * sway));
            set(&mut pose, R_HIP, DMat3::from_rotation_z(0.03 * sway));
            upright(DVec2::new(at.0, at.1), *yaw + 0.05 * sway, pose)
        }
        Path::Walk { waypoints, speed } => {
            let points = walking_loop(waypoints);
            let d = speed * t_s + spec.phase_offset_m;
            let position = point_on_loop(&points, d);
            let window = 0.25 * speed;
            let heading = point_on_loop(&points, d + window) - point_on_loop(&points, d - window);
            let yaw = heading.x.atan2(heading.y);
            let phi = std::f64::consts::TAU * d / cycle_m;
            let (s, c) = phi.sin_cos();
            // Left leg forward when sin φ > 0; a rotation about −x swings a hanging limb forward.
            set(&mut pose, L_HIP, DMat3::from_rotation_x(-0.42 * s));
            set(&mut pose, R_HIP, DMat3::from_rotation_x(0.42 * s));
            // Knees flex most early in the swing (hip flexing: cos φ > 0 for the left leg).
            let knee = |phase: f64| 0.08 + 0.6 * (phase + 0.6).cos().max(0.0).powf(1.5);
            set(&mut pose, L_KNEE, DMat3::from_rotation_x(knee(phi)));
            set(&mut pose, R_KNEE, DMat3::from_rotation_x(knee(phi + std::f64::consts::PI)));
            set(&mut pose, L_ANKLE, DMat3::from_rotation_x(0.12 * (phi - 0.8).sin()));
            set(&mut pose, R_ANKLE, DMat3::from_rotation_x(-0.12 * (phi - 0.8).sin()));
            // Arms swing against the legs; the trunk counter-rotates a little.
            set(&mut pose, L_SHOULDER, arm(true, 1.3, 0.32 * s));
            set(&mut pose, R_SHOULDER, arm(false, 1.3, -0.32 * s));
            set(&mut pose, L_ELBOW, DMat3::from_rotation_y(-0.25 - 0.1 * c));
            set(&mut pose, R_ELBOW, DMat3::from_rotation_y(0.25 + 0.1 * c));
            set(&mut pose, SPINE1, DMat3::from_rotation_y(-0.06 * s));
            upright(position, yaw, pose)
        }
    }
}

/// How far one gait cycle carries a body: the summed backward travel of the stance foot relative
/// to the pelvis over the cycle (the stance foot is the lower one). `feet(pose)` poses the body
/// facing +z and returns its six foot points relative to the pelvis.
pub fn gait_cycle_m(spec: &PersonSpec, mut feet: impl FnMut(&[f64]) -> Vec<glam::DVec3>) -> f64 {
    const STEPS: usize = 64;
    // Walk a unit-length cycle straight along +z: the phase then runs through one cycle.
    let straight = PersonSpec {
        path: Path::Walk { waypoints: vec![(0.0, 0.0), (0.0, 100.0)], speed: 1.0 },
        ..spec.clone()
    };
    let mut travel = 0.0;
    let mut previous: Option<Vec<glam::DVec3>> = None;
    for i in 0..=STEPS {
        let state = person_state(&straight, 1.0, 1.0, i as f64 / STEPS as f64);
        let points = feet(&state.local_pose);
        if let Some(prev) = &previous {
            let stance = stance_side(prev);
            let side = stance * 3..stance * 3 + 3;
            let before: f64 = prev[side.clone()].iter().map(|p| p.z).sum::<f64>() / 3.0;
            let after: f64 = points[side].iter().map(|p| p.z).sum::<f64>() / 3.0;
            travel += (before - after).max(0.0);
        }
        previous = Some(points);
    }
    travel
}

/// 0 for the left foot, 1 for the right: whichever is lower.
pub fn stance_side(feet: &[glam::DVec3]) -> usize {
    let lowest = |side: usize| feet[side * 3..side * 3 + 3].iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    usize::from(lowest(1) < lowest(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walkers_move_at_their_speed_and_face_where_they_go() {
        let spec = PersonSpec {
            preset: "adult_male",
            path: Path::Walk { waypoints: vec![(-2.0, 5.0), (2.0, 5.0)], speed: 1.0 },
            phase_offset_m: 0.0,
            height_m: None,
        };
        let a = person_state(&spec, 1.3, 0.8, 1.0);
        let b = person_state(&spec, 1.3, 0.8, 1.1);
        assert!(((b.position - a.position).length() - 0.1).abs() < 1e-9);
        // Walking along +x: yaw = atan2(1, 0) = π/2.
        assert!((a.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{}", a.yaw);
        // Back along the return leg, facing −x.
        let back = person_state(&spec, 1.3, 0.8, 6.0);
        assert!((back.yaw + std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{}", back.yaw);
        assert!((back.position.y - 5.6).abs() < 1e-9);
        // The legs alternate.
        let l = a.local_pose[3 * L_HIP];
        let r = a.local_pose[3 * R_HIP];
        assert!(l * r <= 0.0);
    }
}
