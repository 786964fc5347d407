//! LBS forward against golden outputs of an independent numpy implementation
//! (`scripts/lbs_reference.py golden`), for the synthetic SMPL-size model (rebuilt here
//! bit-identically from its spec) and for the open body model.

use std::fs::File;
use std::path::{Path, PathBuf};

use glam::DVec3;
use ndarray::{Array1, Array2, Array3, ArrayD};
use ndarray_npy::NpzReader;
use serde_json::Value;

use mocap::body::synthetic::{synthetic_smpl, uniform};
use mocap::body::{BodyModel, BodyParams, NpzPrecision, Vertices};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/body").join(name)
}

fn hex_bits(v: &Value) -> u64 {
    u64::from_str_radix(v.as_str().unwrap().trim_start_matches("0x"), 16).unwrap()
}

/// Σ of the IEEE-754 bit patterns mod 2⁶⁴: an exact fingerprint of an array.
fn bits_wrapping_sum(values: impl Iterator<Item = f64>) -> u64 {
    values.fold(0u64, |acc, v| acc.wrapping_add(v.to_bits()))
}

#[test]
fn synthetic_model_is_bit_identical_to_the_numpy_generator() {
    let checks: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("synthetic-smpl-checksums.json")).unwrap())
            .unwrap();
    let samples = &checks["generator_samples"]["u(1, n) for n = 0..3"]["bits"];
    for n in 0..4 {
        assert_eq!(uniform(1, n).to_bits(), hex_bits(&samples[n as usize]), "u(1, {n})");
    }

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic.npz");
    synthetic_smpl().write_npz(&path, NpzPrecision::F64, false).unwrap();
    let mut npz = NpzReader::new(File::open(&path).unwrap()).unwrap();
    for key in ["v_template", "shapedirs", "posedirs", "weights", "J_regressor"] {
        let array: ArrayD<f64> = npz.by_name(key).unwrap();
        let expected = hex_bits(&checks["sums"][key]["bits_wrapping_sum"]);
        assert_eq!(bits_wrapping_sum(array.iter().copied()), expected, "{key}");
    }
    let faces: Array2<u32> = npz.by_name("f").unwrap();
    assert_eq!(
        faces.iter().map(|&i| u64::from(i)).sum::<u64>(),
        checks["sums"]["f"]["sum"].as_u64().unwrap()
    );
}

/// Poses every golden body and compares vertices and joints.
fn check_golden(model: &BodyModel, golden: &Path, tolerance: f64) {
    let mut npz = NpzReader::new(File::open(golden).unwrap()).unwrap();
    let betas: Array2<f64> = npz.by_name("betas").unwrap();
    let thetas: Array2<f64> = npz.by_name("thetas").unwrap();
    let ids: Array1<i64> = npz.by_name("vertex_ids").unwrap();
    let vertices: Array3<f64> = npz.by_name("vertices").unwrap();
    let joints: Array3<f64> = npz.by_name("joints").unwrap();
    let ids: Vec<u32> = ids.iter().map(|&i| i as u32).collect();
    assert!(betas.nrows() >= 4);
    for n in 0..betas.nrows() {
        let b = betas.row(n).to_vec();
        let t = thetas.row(n).to_vec();
        let params = BodyParams { betas: &b, pose: &t, scale: 1.0, transl: DVec3::ZERO };
        let posed = model.forward(&params, Vertices::Subset(&ids));
        let mut worst = 0.0f64;
        for (k, v) in posed.vertices.iter().enumerate() {
            let g = DVec3::new(vertices[[n, k, 0]], vertices[[n, k, 1]], vertices[[n, k, 2]]);
            worst = worst.max((*v - g).length());
        }
        for (j, p) in posed.joints.iter().enumerate() {
            let g = DVec3::new(joints[[n, j, 0]], joints[[n, j, 1]], joints[[n, j, 2]]);
            worst = worst.max((*p - g).length());
        }
        assert!(worst < tolerance, "body {n}: worst difference {worst} m");
    }
}

#[test]
fn synthetic_smpl_forward_matches_numpy() {
    check_golden(&synthetic_smpl(), &fixture("golden-synthetic-smpl.npz"), 1e-10);
}

#[test]
fn open_body_forward_matches_numpy() {
    let model =
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap();
    let about: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("golden-open-body.json")).unwrap()).unwrap();
    // A golden made from another version of the model says nothing about this one.
    assert_eq!(
        about["model_sha256"].as_str(),
        Some(model.sha256.as_str()),
        "stale golden: rerun lbs_reference.py golden"
    );
    // The model stores float32; numpy widened the same values to float64, as the loader does.
    check_golden(&model, &fixture("golden-open-body.npz"), 1e-9);
}
