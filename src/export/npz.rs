//! `capture.npz`: the capture as SMPL-style arrays for Python users (`numpy.load`), in the world
//! frame of every export (`export::world`):
//!
//! ```text
//! person_<id>/poses   [T, 72]  axis-angle, global orientation first (world frame)
//! person_<id>/trans   [T, 3]   Γ: vertices = scale · SMPL(betas, poses, trans = 0) + trans
//! person_<id>/betas   [B]      the body model's shape coefficients
//! person_<id>/scale   []       the person's size relative to the shape
//! person_<id>/frames  [T]      0-based video frames
//! person_<id>/joints  [T, 24, 3] the posed SMPL-24 joints (world, metres)
//! ids [P], fps [], intrinsics [4] (fx, fy, cx, cy, pixels),
//! world_from_camera [4, 4], floor_normal [3] and floor_offset [] (camera frame; NaN without a floor)
//! ```
//! SMPL(·) turns the root about its rest joint (SMPL's convention), so a numpy SMPL layer gives
//! the same vertices from these arrays.

use std::io::Cursor;
use std::path::Path;

use glam::DVec3;
use ndarray::{Array0, Array1, Array2, Array3};
use ndarray_npy::NpzWriter;

use super::world::WorldFrame;
use super::{CaptureResult, ExportError};
use crate::body::BodyModel;

/// Writes `result` (made with `model`) to `path`, atomically.
pub fn write_npz(path: &Path, result: &CaptureResult, model: &BodyModel) -> Result<(), ExportError> {
    let world = WorldFrame::new(result.floor.as_ref());
    let npz_error = |e: ndarray_npy::WriteNpzError| ExportError::Write {
        path: path.to_owned(),
        source: std::io::Error::other(e.to_string()),
    };
    let mut npz = NpzWriter::new_compressed(Cursor::new(Vec::new()));
    for person in &result.people {
        let root = model.rest_joints(&person.betas)[0];
        let frames = person.frames.len();
        let mut poses = Array2::<f64>::zeros((frames, 72));
        let mut trans = Array2::<f64>::zeros((frames, 3));
        let mut joints = Array3::<f64>::zeros((frames, 24, 3));
        for i in 0..frames {
            let pose = &person.pose[i];
            let global = DVec3::new(pose[0], pose[1], pose[2]);
            let (g, t) = world.body(global, DVec3::from_array(person.transl[i]), person.scale, root);
            poses.row_mut(i).assign(&Array1::from(pose.clone()));
            for a in 0..3 {
                poses[[i, a]] = g[a];
                trans[[i, a]] = t[a];
            }
            for (j, p) in person.joints[i].iter().enumerate() {
                let w = world.point(DVec3::from_array(*p));
                for a in 0..3 {
                    joints[[i, j, a]] = w[a];
                }
            }
        }
        let name = |what: &str| format!("person_{}/{what}", person.id);
        npz.add_array(name("poses"), &poses).map_err(npz_error)?;
        npz.add_array(name("trans"), &trans).map_err(npz_error)?;
        npz.add_array(name("betas"), &Array1::from(person.betas.clone())).map_err(npz_error)?;
        npz.add_array(name("scale"), &Array0::from_elem((), person.scale)).map_err(npz_error)?;
        let indices: Array1<i64> = person.frames.iter().map(|&t| t as i64).collect();
        npz.add_array(name("frames"), &indices).map_err(npz_error)?;
        // Results written before the flags were recorded count as observed everywhere.
        let observed: Array1<bool> =
            (0..frames).map(|i| person.observed.get(i).copied().unwrap_or(true)).collect();
        npz.add_array(name("observed"), &observed).map_err(npz_error)?;
        npz.add_array(name("joints"), &joints).map_err(npz_error)?;
    }
    let ids: Array1<i64> = result.people.iter().map(|p| p.id as i64).collect();
    npz.add_array("ids", &ids).map_err(npz_error)?;
    npz.add_array("fps", &Array0::from_elem((), result.fps)).map_err(npz_error)?;
    let k = &result.intrinsics;
    npz.add_array("intrinsics", &Array1::from(vec![k.fx, k.fy, k.cx, k.cy])).map_err(npz_error)?;
    let mut world_from_camera = Array2::<f64>::eye(4);
    let shift = -(world.rotation * world.origin);
    for r in 0..3 {
        for c in 0..3 {
            world_from_camera[[r, c]] = world.rotation.row(r)[c];
        }
        world_from_camera[[r, 3]] = shift[r];
    }
    npz.add_array("world_from_camera", &world_from_camera).map_err(npz_error)?;
    let (normal, offset) = result.floor.map_or(([f64::NAN; 3], f64::NAN), |f| (f.normal, f.offset));
    npz.add_array("floor_normal", &Array1::from(normal.to_vec())).map_err(npz_error)?;
    npz.add_array("floor_offset", &Array0::from_elem((), offset)).map_err(npz_error)?;
    let bytes = npz.finish().map_err(npz_error)?.into_inner();
    crate::atomic::write(path, &bytes).map_err(|source| ExportError::Write { path: path.to_owned(), source })
}
