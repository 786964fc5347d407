//! `mocap export` and `export::npz`: a fitted synthetic scene written as capture.npz, read back
//! as a Python user would (the arrays by name), and posed again from those arrays in the world
//! frame: the same joints as the result's, moved into the world.

use std::path::Path;

use glam::DVec3;
use mocap::associate::{AssociateConfig, associate};
use mocap::body::{BodyModel, BodyParams, Vertices};
use mocap::export::world::WorldFrame;
use mocap::export::{CaptureResult, Format, write_exports};
use mocap::fit::{FitConfig, fit};
use mocap::observe::read_cache;
use mocap::synth::{SynthConfig, synthesize};
use ndarray::{Array0, Array1, Array2, Array3};
use ndarray_npy::NpzReader;

fn model() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

/// A short fit of the family scene (with depth, so it has a floor from the scene cloud).
fn fitted_result(model: &BodyModel) -> CaptureResult {
    let dir = tempfile::tempdir().unwrap();
    synthesize(dir.path(), &SynthConfig { frames: 24, ..SynthConfig::default() }, model).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let tracks = associate(&obs, model, &AssociateConfig::for_cache(&obs.meta)).unwrap();
    let mut config = FitConfig::default();
    config.optimize.iterations = 20;
    fit(&obs, &tracks, model, &config).unwrap().result
}

#[test]
fn capture_npz_poses_the_same_bodies_in_the_world_frame() {
    let model = model();
    let result = fitted_result(&model);
    assert!(!result.people.is_empty());
    let out = tempfile::tempdir().unwrap();
    let written = write_exports(&result, &model, &[Format::Npz], out.path()).unwrap();
    assert_eq!(written, vec![out.path().join("capture.npz")]);
    let leftovers: Vec<_> = std::fs::read_dir(out.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 1, "no staging directory left behind: {leftovers:?}");

    let mut npz = NpzReader::new(std::fs::File::open(&written[0]).unwrap()).unwrap();
    let ids: Array1<i64> = npz.by_name("ids").unwrap();
    assert_eq!(ids.len(), result.people.len());
    let world = WorldFrame::new(result.floor.as_ref());
    assert!(world.on_floor, "the scene cloud gives a floor");
    let transform: Array2<f64> = npz.by_name("world_from_camera").unwrap();
    let camera = DVec3::new(transform[[0, 3]], transform[[1, 3]], transform[[2, 3]]);
    assert!(camera.distance(world.camera_position()) < 1e-9);
    assert!(
        camera.x.abs() < 1e-9 && camera.z.abs() < 1e-9 && camera.y > 0.5,
        "camera above the origin: {camera}"
    );

    for person in &result.people {
        let name = |what: &str| format!("person_{}/{what}", person.id);
        let poses: Array2<f64> = npz.by_name(&name("poses")).unwrap();
        let trans: Array2<f64> = npz.by_name(&name("trans")).unwrap();
        let betas: Array1<f64> = npz.by_name(&name("betas")).unwrap();
        let scale: Array0<f64> = npz.by_name(&name("scale")).unwrap();
        let frames: Array1<i64> = npz.by_name(&name("frames")).unwrap();
        let joints: Array3<f64> = npz.by_name(&name("joints")).unwrap();
        let count = person.frames.len();
        assert_eq!((poses.dim(), trans.dim(), joints.dim()), ((count, 72), (count, 3), (count, 24, 3)));
        assert_eq!(frames.to_vec(), person.frames.iter().map(|&t| t as i64).collect::<Vec<_>>());
        assert_eq!(betas.to_vec(), person.betas);
        for i in 0..count {
            let pose = poses.row(i).to_vec();
            let params = BodyParams {
                betas: betas.as_slice().unwrap(),
                pose: &pose,
                scale: *scale.first().unwrap(),
                transl: DVec3::new(trans[[i, 0]], trans[[i, 1]], trans[[i, 2]]),
            };
            let posed = model.forward(&params, Vertices::None);
            for (j, p) in posed.joints.iter().enumerate() {
                let expected = world.point(DVec3::from_array(person.joints[i][j]));
                let stored = DVec3::new(joints[[i, j, 0]], joints[[i, j, 1]], joints[[i, j, 2]]);
                assert!(
                    p.distance(expected) < 1e-6,
                    "person {} frame {i} joint {j}: {p} vs {expected}",
                    person.id
                );
                assert!(stored.distance(expected) < 1e-9);
            }
        }
    }
}

#[test]
fn a_result_of_another_body_model_is_refused_before_anything_is_written() {
    let model = model();
    let mut result = fitted_result(&model);
    result.body_model.sha256 = "0".repeat(64);
    let out = tempfile::tempdir().unwrap();
    let err = write_exports(&result, &model, &[Format::Npz], &out.path().join("exports")).unwrap_err();
    assert!(err.to_string().contains("sha256"), "{err}");
    assert!(!out.path().join("exports").exists(), "nothing written");
}

#[test]
fn export_formats_not_built_yet_are_named_as_such() {
    assert_eq!(Format::parse("npz"), Ok(Format::Npz));
    assert!(Format::parse("glb").unwrap_err().contains("not implemented yet"));
    assert!(Format::parse("fbx").unwrap_err().contains("unknown"));
}
