//! A few named poses in the model's canonical frame (y up, facing +z, the body's left at +x), for
//! debug exports, renders and tests. Angles in radians, axis-angle per SMPL joint.

use super::NUM_POSE_PARAMS;

pub const POSE_NAMES: [&str; 5] = ["tpose", "apose", "walk", "sit", "arms_up"];

// SMPL joint indices used below.
const L_HIP: usize = 1;
const R_HIP: usize = 2;
const L_KNEE: usize = 4;
const R_KNEE: usize = 5;
const L_SHOULDER: usize = 16;
const R_SHOULDER: usize = 17;
const L_ELBOW: usize = 18;
const R_ELBOW: usize = 19;

fn set(pose: &mut [f64], joint: usize, axis_angle: [f64; 3]) {
    pose[3 * joint..3 * joint + 3].copy_from_slice(&axis_angle);
}

/// The named pose, or `None` for an unknown name (see [`POSE_NAMES`]).
///
/// Signs: a rotation about −x swings a downward limb forward (+z); about −z lowers the left arm
/// (which points along +x in the rest pose), about +z lowers the right one.
pub fn named_pose(name: &str) -> Option<Vec<f64>> {
    let mut pose = vec![0.0; NUM_POSE_PARAMS];
    match name {
        "tpose" => {}
        "apose" => {
            set(&mut pose, L_SHOULDER, [0.0, 0.0, -0.9]);
            set(&mut pose, R_SHOULDER, [0.0, 0.0, 0.9]);
        }
        "walk" => {
            set(&mut pose, L_HIP, [-0.45, 0.0, 0.0]);
            set(&mut pose, R_HIP, [0.3, 0.0, 0.0]);
            set(&mut pose, L_KNEE, [0.25, 0.0, 0.0]);
            set(&mut pose, R_KNEE, [0.6, 0.0, 0.0]);
            set(&mut pose, L_SHOULDER, [0.0, 0.3, -1.25]);
            set(&mut pose, R_SHOULDER, [0.0, 0.3, 1.25]);
            set(&mut pose, L_ELBOW, [0.0, -0.4, 0.0]);
            set(&mut pose, R_ELBOW, [0.0, 0.4, 0.0]);
        }
        "sit" => {
            set(&mut pose, L_HIP, [-1.5, 0.0, 0.0]);
            set(&mut pose, R_HIP, [-1.5, 0.0, 0.0]);
            set(&mut pose, L_KNEE, [1.5, 0.0, 0.0]);
            set(&mut pose, R_KNEE, [1.5, 0.0, 0.0]);
            set(&mut pose, L_SHOULDER, [0.0, 0.0, -1.2]);
            set(&mut pose, R_SHOULDER, [0.0, 0.0, 1.2]);
        }
        "arms_up" => {
            set(&mut pose, L_SHOULDER, [0.0, 0.0, 1.2]);
            set(&mut pose, R_SHOULDER, [0.0, 0.0, -1.2]);
        }
        _ => return None,
    }
    Some(pose)
}
