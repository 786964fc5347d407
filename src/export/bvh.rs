//! `person_<id>.bvh`: one person's fitted skeleton and motion as Biovision Hierarchy, in the world
//! frame of every export (`export::world`: Y up, the floor at y = 0).
//!
//! - Offsets are in metres: the person's rest joints at their fitted β and scale, the root's
//!   offset 0 (its position channels carry the pelvis's world position, as importers expect).
//! - Channels: the root has `Xposition Yposition Zposition Zrotation Xrotation Yrotation`, every
//!   other joint `Zrotation Xrotation Yrotation` (degrees; the rotation is Rz·Rx·Ry, each angle
//!   unwrapped against the previous frame so curves do not jump by 360°).
//! - One frame per video frame at the video's fps, so every person's file lines up with the
//!   others and with motion.glb; where the person is not in a frame the nearest earlier pose is
//!   held (the first before they appear). BVH cannot hide a skeleton: motion.glb can.
//! - Leaf joints (head, hands, feet) end in an `End Site` half their bone's length further on.

use std::fmt::Write as _;
use std::path::Path;

use glam::{DMat3, DQuat, DVec3, EulerRot};

use super::world::WorldFrame;
use super::{CaptureResult, ExportError, PersonResult};
use crate::body::rotation::rodrigues;
use crate::body::{BodyModel, NUM_JOINTS, SMPL_JOINT_NAMES};

/// The file name of person `id`'s BVH.
pub fn bvh_file_name(id: usize) -> String {
    format!("person_{id}.bvh")
}

/// Writes `person` of `result` (made with `model`) to `path`, atomically.
pub fn write_bvh(
    path: &Path,
    result: &CaptureResult,
    person: &PersonResult,
    model: &BodyModel,
) -> Result<(), ExportError> {
    let text = bvh_text(result, person, model);
    crate::atomic::write(path, text.as_bytes())
        .map_err(|source| ExportError::Write { path: path.to_owned(), source })
}

/// The whole file.
pub fn bvh_text(result: &CaptureResult, person: &PersonResult, model: &BodyModel) -> String {
    let world = WorldFrame::new(result.floor.as_ref());
    let unscaled = model.rest_joints(&person.betas);
    let rest: Vec<DVec3> = unscaled.iter().map(|j| *j * person.scale).collect();
    let parents = model.parents();
    let children: Vec<Vec<usize>> =
        (0..NUM_JOINTS).map(|j| (0..NUM_JOINTS).filter(|&c| c > 0 && parents[c] == j).collect()).collect();

    let mut out = String::from("HIERARCHY\n");
    hierarchy(&mut out, 0, 0, &rest, parents, &children);

    let frames = result.frames.len().max(person.frames.last().map_or(0, |t| t + 1));
    let _ = writeln!(out, "MOTION\nFrames: {frames}\nFrame Time: {:.9}", 1.0 / result.fps);
    let mut previous: Option<Vec<DVec3>> = None;
    let mut k = 0;
    for t in 0..frames {
        while k + 1 < person.frames.len() && person.frames[k + 1] <= t {
            k += 1;
        }
        let (pelvis, rotations) = frame_pose(person, k, &world, unscaled[0]);
        let mut angles: Vec<DVec3> = rotations.iter().map(|r| zxy_degrees(*r)).collect();
        if let Some(previous) = &previous {
            for (a, p) in angles.iter_mut().zip(previous) {
                *a = unwrapped(*a, *p);
            }
        }
        let mut values = vec![pelvis.x, pelvis.y, pelvis.z];
        for j in depth_first(&children) {
            values.extend([angles[j].x, angles[j].y, angles[j].z]);
        }
        let line: Vec<String> = values.iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(out, "{}", line.join(" "));
        previous = Some(angles);
    }
    out
}

fn hierarchy(
    out: &mut String,
    j: usize,
    depth: usize,
    rest: &[DVec3],
    parents: &[usize],
    children: &[Vec<usize>],
) {
    let pad = "  ".repeat(depth);
    let offset = if j == 0 { DVec3::ZERO } else { rest[j] - rest[parents[j]] };
    let kind = if j == 0 { "ROOT" } else { "JOINT" };
    let _ = writeln!(out, "{pad}{kind} {}\n{pad}{{", SMPL_JOINT_NAMES[j]);
    let _ = writeln!(out, "{pad}  OFFSET {:.6} {:.6} {:.6}", offset.x, offset.y, offset.z);
    if j == 0 {
        let _ =
            writeln!(out, "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation");
    } else {
        let _ = writeln!(out, "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation");
    }
    for &c in &children[j] {
        hierarchy(out, c, depth + 1, rest, parents, children);
    }
    if children[j].is_empty() {
        let tip = offset * 0.5;
        let _ = writeln!(
            out,
            "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET {:.6} {:.6} {:.6}\n{pad}  }}",
            tip.x, tip.y, tip.z
        );
    }
    let _ = writeln!(out, "{pad}}}");
}

/// Joints in the order the hierarchy lists them (and so the order of their channels).
fn depth_first(children: &[Vec<usize>]) -> Vec<usize> {
    let mut order = Vec::with_capacity(children.len());
    let mut stack = vec![0];
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend(children[j].iter().rev());
    }
    order
}

/// The pelvis's world position and every joint's local rotation (the root's in the world) at the
/// person's `i`-th frame (`root`: the pelvis's rest joint at the person's β, unscaled).
fn frame_pose(person: &PersonResult, i: usize, world: &WorldFrame, root: DVec3) -> (DVec3, Vec<DMat3>) {
    let pose = &person.pose[i];
    let axis = |j: usize| DVec3::new(pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]);
    let (global, transl) = world.body(axis(0), DVec3::from_array(person.transl[i]), person.scale, root);
    let mut rotations: Vec<DMat3> = (0..NUM_JOINTS).map(|j| rodrigues(axis(j))).collect();
    rotations[0] = rodrigues(global);
    (root * person.scale + transl, rotations)
}

/// (z, x, y) in degrees with R = Rz(z)·Rx(x)·Ry(y), the order BVH's channels list them in.
fn zxy_degrees(r: DMat3) -> DVec3 {
    let (z, x, y) = DQuat::from_mat3(&r).normalize().to_euler(EulerRot::ZXY);
    DVec3::new(z, x, y) * (180.0 / std::f64::consts::PI)
}

/// Each angle moved by whole turns to lie within half a turn of the previous frame's.
fn unwrapped(angles: DVec3, previous: DVec3) -> DVec3 {
    let turn = |a: f64, p: f64| a - 360.0 * ((a - p) / 360.0).round();
    DVec3::new(turn(angles.x, previous.x), turn(angles.y, previous.y), turn(angles.z, previous.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zxy_angles_rebuild_the_rotation_in_bvh_order() {
        let r = rodrigues(DVec3::new(0.4, -1.1, 0.7));
        let a = zxy_degrees(r) * (std::f64::consts::PI / 180.0);
        let rebuilt = DMat3::from_rotation_z(a.x) * DMat3::from_rotation_x(a.y) * DMat3::from_rotation_y(a.z);
        assert!((rebuilt - r).to_cols_array().iter().all(|d| d.abs() < 1e-12), "{rebuilt} vs {r}");
    }

    #[test]
    fn unwrapping_keeps_neighbouring_frames_close() {
        let a = unwrapped(DVec3::new(-179.0, 10.0, 179.0), DVec3::new(178.0, 12.0, -178.0));
        assert!((a - DVec3::new(181.0, 10.0, 179.0 - 360.0)).length() < 1e-9, "{a}");
    }
}
