//! SMPL-parameter regressors → axis-angle θ (72), β (10) and a DESIGN §3.1 camera.
//!
//! Crop regressors (HMR2, SPIN, CLIFF) run on person crops and give rotations as matrices, 6D or
//! axis-angle, plus a weak-perspective camera relative to the crop. Slot regressors (ROMP, BEV)
//! run on the whole frame and give per-person slots with a camera over the padded square image.

use glam::{DMat3, DVec3};

use super::super::manifest::Rotation;
use super::super::model::Outputs;
use super::{PersonBox, f32_box};
use crate::body::rotation::axis_angle;
use crate::observe::{BodyCamera, BodyEstimate, CameraOrigin, NUM_BETAS, NUM_POSE_PARAMS};
use crate::perceive::PerceiveError;

const SMPL_JOINTS: usize = NUM_POSE_PARAMS / 3;

/// A row-major 3×3 block → matrix.
pub fn matrix_from_rows(m: &[f32]) -> DMat3 {
    let r = |i: usize| f64::from(m[i]);
    DMat3::from_cols(DVec3::new(r(0), r(3), r(6)), DVec3::new(r(1), r(4), r(7)), DVec3::new(r(2), r(5), r(8)))
}

/// 6D → matrix by Gram–Schmidt. The six values are the first two columns stored as a 3×2
/// row-major block (`[r00, r01, r10, r11, r20, r21]`), the layout HMR/SPIN reshape to.
pub fn matrix_from_6d(x: &[f32]) -> DMat3 {
    let v = |i: usize| f64::from(x[i]);
    let a1 = DVec3::new(v(0), v(2), v(4));
    let a2 = DVec3::new(v(1), v(3), v(5));
    let b1 = a1.normalize_or(DVec3::X);
    let b2 = (a2 - b1.dot(a2) * b1).normalize_or(DVec3::Y);
    DMat3::from_cols(b1, b2, b1.cross(b2))
}

fn rotation_width(rotation: Rotation) -> usize {
    match rotation {
        Rotation::Matrix => 9,
        Rotation::SixD => 6,
        Rotation::AxisAngle => 3,
    }
}

fn to_axis_angle(rotation: Rotation, values: &[f32], out: &mut Vec<f32>) {
    let aa = match rotation {
        Rotation::Matrix => axis_angle(&matrix_from_rows(values)),
        Rotation::SixD => axis_angle(&matrix_from_6d(values)),
        Rotation::AxisAngle => {
            out.extend_from_slice(&values[..3]);
            return;
        }
    };
    out.extend([aa.x as f32, aa.y as f32, aa.z as f32]);
}

/// Per-item values of a `[N, ...]` output.
fn items<'a>(outputs: &'a Outputs, role: &str, n: usize) -> Result<Vec<&'a [f32]>, PerceiveError> {
    let (_, t) = outputs.get(role)?;
    if t.shape.first().copied().unwrap_or(0) < n || t.data.is_empty() {
        return Err(outputs.error(role, format!("has shape {:?}; expected a batch of {n}", t.shape)));
    }
    let per = t.data.len() / t.shape[0];
    Ok(t.data.chunks_exact(per).take(n).collect())
}

/// Crop regressor outputs for `boxes` (the person boxes) whose crops were `crops` (square
/// regions in video pixels, the camera's reference).
pub fn decode_crop_regressor(
    outputs: &Outputs,
    rotation: Rotation,
    has_global_orient: bool,
    boxes: &[PersonBox],
    crops: &[[f64; 4]],
) -> Result<Vec<BodyEstimate>, PerceiveError> {
    let n = boxes.len();
    let width = rotation_width(rotation);
    let body = items(outputs, "body_pose", n)?;
    let global = if has_global_orient { Some(items(outputs, "global_orient", n)?) } else { None };
    let betas = items(outputs, "betas", n)?;
    let camera = items(outputs, "camera", n)?;
    let mut bodies = Vec::with_capacity(n);
    for i in 0..n {
        let mut rotations: Vec<&[f32]> = Vec::new();
        if let Some(global) = &global {
            if global[i].len() != width {
                return Err(outputs.error(
                    "global_orient",
                    format!("has {} values per person; one rotation is {width}", global[i].len()),
                ));
            }
            rotations.push(global[i]);
        }
        if body[i].len() % width != 0 {
            return Err(outputs.error(
                "body_pose",
                format!("has {} values per person, not a multiple of {width}", body[i].len()),
            ));
        }
        rotations.extend(body[i].chunks_exact(width));
        if rotations.len() != SMPL_JOINTS {
            return Err(outputs.error(
                "body_pose",
                format!(
                    "gives {} joint rotations{}; SMPL needs 24 (23 body + the global orientation)",
                    rotations.len(),
                    if has_global_orient { " with global_orient" } else { "" }
                ),
            ));
        }
        let mut pose = Vec::with_capacity(NUM_POSE_PARAMS);
        for r in rotations {
            to_axis_angle(rotation, r, &mut pose);
        }
        if betas[i].len() < NUM_BETAS {
            return Err(
                outputs.error("betas", format!("has {} values per person; 10 are needed", betas[i].len()))
            );
        }
        let [s, tx, ty] = camera[i][..] else {
            return Err(outputs.error(
                "camera",
                format!("has {} values per person; expected (s, tx, ty)", camera[i].len()),
            ));
        };
        bodies.push(BodyEstimate {
            pose,
            betas: betas[i][..NUM_BETAS].to_vec(),
            camera: BodyCamera::Crop { s, tx, ty, bbox: f32_box(crops[i]) },
            bbox: f32_box(boxes[i].bbox),
            score: boxes[i].score,
            pose_index: boxes[i].pose_index,
        });
    }
    Ok(bodies)
}

/// Whole-image slots: `pose [1, N, 72]` axis-angle, `betas [1, N, 10]`, `camera [1, N, 3]`
/// (s, tx, ty over the frame padded to a square), `score [1, N]`. Without a box output, each
/// body's bbox is the whole frame.
pub fn decode_slot_regressor(
    outputs: &Outputs,
    min_score: f32,
    frame_box: [f64; 4],
) -> Result<Vec<BodyEstimate>, PerceiveError> {
    let (_, score) = outputs.get("score")?;
    let n = score.data.len();
    let rows = |role: &str, width: usize| -> Result<Vec<&[f32]>, PerceiveError> {
        let (_, t) = outputs.get(role)?;
        if t.data.len() != n * width {
            return Err(outputs.error(role, format!("has shape {:?}; expected [1, {n}, {width}]", t.shape)));
        }
        Ok(t.data.chunks_exact(width).collect())
    };
    let (pose, betas, camera) =
        (rows("pose", NUM_POSE_PARAMS)?, rows("betas", NUM_BETAS)?, rows("camera", 3)?);
    let mut bodies: Vec<BodyEstimate> = (0..n)
        .filter(|&i| score.data[i] >= min_score)
        .map(|i| BodyEstimate {
            pose: pose[i].to_vec(),
            betas: betas[i].to_vec(),
            camera: BodyCamera::WeakPerspective {
                s: camera[i][0],
                tx: camera[i][1],
                ty: camera[i][2],
                origin: CameraOrigin::Model,
            },
            bbox: f32_box(frame_box),
            score: score.data[i],
            pose_index: None,
        })
        .collect();
    bodies.sort_by(|a, b| b.score.total_cmp(&a.score));
    Ok(bodies)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_formats_agree() {
        let r = crate::body::rotation::rodrigues(DVec3::new(0.3, -0.5, 0.2));
        let rows: Vec<f32> = (0..3).flat_map(|i| (0..3).map(move |j| r.col(j)[i] as f32)).collect();
        let six: Vec<f32> = (0..3).flat_map(|i| [r.col(0)[i] as f32, r.col(1)[i] as f32]).collect();
        for (format, values) in [(Rotation::Matrix, rows), (Rotation::SixD, six)] {
            let mut out = Vec::new();
            to_axis_angle(format, &values, &mut out);
            for (got, want) in out.iter().zip([0.3, -0.5, 0.2]) {
                assert!((f64::from(*got) - want).abs() < 1e-6, "{format:?}: {out:?}");
            }
        }
    }
}
