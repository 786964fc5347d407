//! How far the fitted feet are from the fitted floor: per person-frame, the lowest point of the
//! body's feet above the floor plane, summarised over the whole capture. A check a user can read
//! on real footage, where no truth exists (feet that float or sink say the floor or the sizes are
//! off), and what `result.json`'s provenance carries as `feet_above_floor`.
//!
//! "The feet" are the mesh vertices skinned mostly to the ankles and feet (SMPL joints 7, 8, 10,
//! 11): their lowest along the floor's normal is the sole's lowest point, unlike the foot joints,
//! which sit a few centimetres above it.

use serde::{Deserialize, Serialize};

use crate::body::{BodyModel, BodyParams, Vertices};
use crate::export::PersonResult;
use crate::fit::scene::Plane;

/// SMPL's left and right ankle and foot joints.
const FOOT_JOINTS: [usize; 4] = [7, 8, 10, 11];

/// The feet's height above the floor over a capture, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SoleHeights {
    pub median_m: f64,
    /// 90 % of the person-frames have their feet at most this far from the floor (either side).
    pub p90_abs_m: f64,
    pub person_frames: usize,
}

/// The model's vertices whose largest skinning weight is on an ankle or a foot joint.
pub fn foot_region(model: &BodyModel) -> Vec<u32> {
    (0..model.num_vertices())
        .filter(|&v| {
            let strongest =
                model.skinning().row(v).max_by(|a, b| a.1.total_cmp(&b.1)).map(|(joint, _)| joint);
            strongest.is_some_and(|j| FOOT_JOINTS.contains(&j))
        })
        .map(|v| v as u32)
        .collect()
}

/// The lowest foot point of every person-frame of `people` above `floor` (signed: below is
/// negative), summarised; `None` without any person-frame.
pub fn soles_above_floor(people: &[PersonResult], model: &BodyModel, floor: &Plane) -> Option<SoleHeights> {
    let feet = foot_region(model);
    let mut heights: Vec<f64> = Vec::new();
    for p in people {
        let params: Vec<BodyParams<'_>> = p
            .pose
            .iter()
            .zip(&p.transl)
            .map(|(pose, t)| BodyParams { betas: &p.betas, pose, scale: p.scale, transl: (*t).into() })
            .collect();
        for body in model.forward_batch(&params, Vertices::Subset(&feet)) {
            let lowest = body.vertices.iter().map(|v| floor.height(*v)).min_by(f64::total_cmp);
            heights.extend(lowest);
        }
    }
    if heights.is_empty() {
        return None;
    }
    let quantile = |sorted: &[f64], q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
    let mut signed = heights.clone();
    signed.sort_by(f64::total_cmp);
    let mut magnitude: Vec<f64> = heights.iter().map(|h| h.abs()).collect();
    magnitude.sort_by(f64::total_cmp);
    Some(SoleHeights {
        median_m: quantile(&signed, 0.5),
        p90_abs_m: quantile(&magnitude, 0.9),
        person_frames: heights.len(),
    })
}

impl std::fmt::Display for SoleHeights {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let side = if self.median_m < 0.0 { "below" } else { "above" };
        write!(
            f,
            "feet a median {:.1} cm {side} it (90 % within {:.1} cm)",
            100.0 * self.median_m.abs(),
            100.0 * self.p90_abs_m
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn open_body() -> BodyModel {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
        BodyModel::load(&path).expect("the open body model ships with mocap")
    }

    #[test]
    fn the_feet_are_the_lowest_part_of_a_standing_body() {
        let model = open_body();
        let feet = foot_region(&model);
        assert!(feet.len() > 50 && feet.len() < model.num_vertices() / 5, "{} foot vertices", feet.len());
        let rest = model.shaped_vertices(&[0.0; 10]);
        let lowest = rest.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
        let feet_lowest = feet.iter().map(|&v| rest[v as usize].y).fold(f64::INFINITY, f64::min);
        assert_eq!(lowest, feet_lowest, "the body's lowest point is on its feet");
    }

    #[test]
    fn feet_three_centimetres_above_the_floor_read_so() {
        let model = open_body();
        // Camera frame (y down): the body upright (rotated π about x), 4 m ahead, its soles 3 cm
        // above the floor plane y = floor_y.
        let mut pose = vec![0.0; 72];
        pose[0] = std::f64::consts::PI;
        let transl = DVec3::new(0.0, 0.5, 4.0);
        let person = |frames: usize| PersonResult {
            id: 0,
            scale: 1.0,
            betas: vec![0.0; 10],
            frames: (0..frames).collect(),
            pose: vec![pose.clone(); frames],
            transl: vec![transl.to_array(); frames],
            joints: Vec::new(),
            scores: vec![1.0; frames],
            observed: vec![true; frames],
        };
        let posed =
            model.forward(&BodyParams { betas: &[0.0; 10], pose: &pose, scale: 1.0, transl }, Vertices::All);
        let sole_y = posed.vertices.iter().map(|v| v.y).fold(f64::NEG_INFINITY, f64::max);
        // Up is −y: height = −y + offset, zero at y = offset.
        let floor = Plane { normal: DVec3::NEG_Y, offset: sole_y + 0.03 };
        let found = soles_above_floor(&[person(3)], &model, &floor).unwrap();
        assert!((found.median_m - 0.03).abs() < 1e-9, "{found:?}");
        assert!((found.p90_abs_m - 0.03).abs() < 1e-9, "{found:?}");
        assert_eq!(found.person_frames, 3);
        assert!(soles_above_floor(&[person(0)], &model, &floor).is_none());
    }
}
