//! Joint sets on real bodies: COCO-17 from the open model's own regressor and from SMPL topology,
//! MuPoTS-17, anatomy checks, and gradients through a keypoint loss.

use std::path::Path;

use glam::DVec3;
use mocap::body::synthetic::{synthetic_smpl, uniform};
use mocap::body::{BodyError, BodyModel, BodyParams, COCO17_NAMES, JointSet, Vertices, named_pose};

fn open_body() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

fn keypoints(model: &BodyModel, set: &JointSet, betas: &[f64], pose: &[f64]) -> Vec<DVec3> {
    let params = BodyParams { betas, pose, scale: 1.0, transl: DVec3::ZERO };
    let posed = model.forward(&params, Vertices::Subset(&set.support));
    set.evaluate(&posed.joints, &posed.vertices)
}

fn index(name: &str) -> usize {
    COCO17_NAMES.iter().position(|n| *n == name).unwrap()
}

#[test]
fn open_body_coco17_keypoints_sit_where_anatomy_says() {
    let model = open_body();
    let coco = JointSet::coco17(&model).unwrap();
    assert_eq!(coco.len(), 17);
    for preset in ["infant_1y", "girl_6y", "adult_male", "elder_female"] {
        let betas = &model.preset(preset).unwrap().betas;
        let k = keypoints(&model, &coco, betas, &named_pose("tpose").unwrap());
        let y = |n: &str| k[index(n)].y;
        // Top to bottom.
        assert!(y("left_eye") > y("nose") && y("nose") > y("left_shoulder"), "{preset}");
        assert!(y("left_shoulder") > y("left_hip") && y("left_hip") > y("left_knee"), "{preset}");
        assert!(y("left_knee") > y("left_ankle"), "{preset}");
        // The body's left is +x; the face is at the front (+z).
        for side in ["eye", "ear", "shoulder", "elbow", "wrist", "hip", "knee", "ankle"] {
            assert!(k[index(&format!("left_{side}"))].x > 0.0, "{preset}: left_{side}");
            assert!(k[index(&format!("right_{side}"))].x < 0.0, "{preset}: right_{side}");
        }
        assert!(k[index("nose")].z > k[index("left_ear")].z, "{preset}: the nose is in front of the ears");
        // In the T-pose the arms are level with the shoulders.
        assert!((y("left_wrist") - y("left_shoulder")).abs() < 0.1, "{preset}");
        // Symmetric rest pose.
        let (l, r) = (k[index("left_wrist")], k[index("right_wrist")]);
        assert!((l.x + r.x).abs() < 0.01 && (l.y - r.y).abs() < 0.01, "{preset}: {l} vs {r}");
    }
    // Children are smaller: ankle-to-eye span grows with age.
    let span = |p: &str| {
        let k = keypoints(&model, &coco, &model.preset(p).unwrap().betas, &named_pose("tpose").unwrap());
        k[index("left_eye")].y - k[index("left_ankle")].y
    };
    assert!(span("infant_1y") < span("girl_6y") && span("girl_6y") < span("adult_male"));
}

#[test]
fn smpl_topology_coco17_uses_named_face_vertices_and_joints() {
    let model = synthetic_smpl();
    let coco = JointSet::coco17(&model).unwrap();
    assert_eq!(coco.support, [332, 2800, 6260, 583, 4071]);
    let betas = vec![0.0; 10];
    let pose: Vec<f64> = (0..72).map(|i| 0.5 * (2.0 * uniform(30, i) - 1.0)).collect();
    let params = BodyParams { betas: &betas, pose: &pose, scale: 1.0, transl: DVec3::ZERO };
    let full = model.forward(&params, Vertices::All);
    let k = keypoints(&model, &coco, &betas, &pose);
    assert_eq!(k[0], full.vertices[332]);
    assert_eq!(k[index("left_wrist")], full.joints[20]);
    assert_eq!(k[index("right_ankle")], full.joints[8]);
}

#[test]
fn models_without_keypoint_sources_are_refused() {
    // The open model's mesh without its keypoint arrays (write_npz keeps only the SMPL layout):
    // not SMPL's topology, no regressor, no keypoint vertices.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bare.npz");
    open_body().write_npz(&path, mocap::body::NpzPrecision::F32, true).unwrap();
    let bare = BodyModel::load(&path).unwrap();
    assert!(bare.keypoint_regressor().is_none());
    let error = JointSet::coco17(&bare).unwrap_err();
    assert!(matches!(&error, BodyError::Unsupported { what } if what.contains("COCO-17")), "{error}");
    // Joint sets that need only joints and the skinning still work.
    assert_eq!(JointSet::mupots17(&bare).unwrap().len(), 17);
}

#[test]
fn mupots17_head_top_is_the_highest_point_and_limbs_follow_smpl() {
    let model = open_body();
    let set = JointSet::mupots17(&model).unwrap();
    let betas = &model.preset("adult_female").unwrap().betas;
    let pose = named_pose("tpose").unwrap();
    let k = keypoints(&model, &set, betas, &pose);
    let top = model.shaped_vertices(betas).iter().map(|v| v.y).fold(f64::NEG_INFINITY, f64::max);
    assert!((k[0].y - top).abs() < 0.02, "head top {} vs mesh top {top}", k[0].y);
    assert!(k[0].y > k[16].y && k[16].y > k[1].y && k[1].y > k[15].y && k[15].y > k[14].y);
}

#[test]
fn keypoint_gradients_flow_through_the_joint_set_and_lbs() {
    let model = open_body();
    let coco = JointSet::coco17(&model).unwrap();
    let betas: Vec<f64> = (0..10).map(|i| 0.5 * (2.0 * uniform(31, i) - 1.0)).collect();
    let pose: Vec<f64> = (0..72).map(|i| 0.6 * (2.0 * uniform(32, i) - 1.0)).collect();
    let weights: Vec<DVec3> = (0..17)
        .map(|i| DVec3::new(uniform(33, 3 * i), uniform(33, 3 * i + 1), uniform(33, 3 * i + 2)))
        .collect();
    let loss = |pose: &[f64], scale: f64| -> f64 {
        let params = BodyParams { betas: &betas, pose, scale, transl: DVec3::new(0.1, 0.2, 3.0) };
        let posed = model.forward(&params, Vertices::Subset(&coco.support));
        coco.evaluate(&posed.joints, &posed.vertices).iter().zip(&weights).map(|(k, w)| k.dot(*w)).sum()
    };
    let params = BodyParams { betas: &betas, pose: &pose, scale: 1.1, transl: DVec3::new(0.1, 0.2, 3.0) };
    let mut d_joints = vec![DVec3::ZERO; 24];
    let mut d_support = vec![DVec3::ZERO; coco.support.len()];
    coco.backward(&weights, &mut d_joints, &mut d_support);
    let grad = model.backward(&params, Vertices::Subset(&coco.support), &d_support, &d_joints);
    let h = 1e-6;
    for i in [0, 1, 2, 3 * 16 + 2, 3 * 18, 3 * 4 + 1, 3 * 7] {
        let (mut plus, mut minus) = (pose.clone(), pose.clone());
        plus[i] += h;
        minus[i] -= h;
        let numeric = (loss(&plus, 1.1) - loss(&minus, 1.1)) / (2.0 * h);
        assert!(
            (grad.pose[i] - numeric).abs() < 1e-6 * (1.0 + numeric.abs()),
            "dθ[{i}]: {} vs {numeric}",
            grad.pose[i]
        );
    }
    let numeric = (loss(&pose, 1.1 + h) - loss(&pose, 1.1 - h)) / (2.0 * h);
    assert!((grad.scale - numeric).abs() < 1e-6 * (1.0 + numeric.abs()));
}

#[test]
fn a_sparsified_keypoint_regressor_puts_the_points_where_the_dense_one_does() {
    let model = open_body();
    let dense = JointSet::coco17(&model).unwrap();
    let sparse = dense.sparsified(32);
    assert!(sparse.support.len() <= 17 * 32, "{} support vertices", sparse.support.len());
    assert!(
        sparse.support.len() * 10 < dense.support.len(),
        "{} vs {}",
        sparse.support.len(),
        dense.support.len()
    );
    let mut worst: f64 = 0.0;
    for preset in ["adult_male", "girl_6y", "tall_male"] {
        let betas = model.preset(preset).unwrap().betas.clone();
        for pose in ["tpose", "walk", "sit", "arms_up"] {
            let pose = named_pose(pose).unwrap();
            let a = keypoints(&model, &dense, &betas, &pose);
            let b = keypoints(&model, &sparse, &betas, &pose);
            for (p, q) in a.iter().zip(&b) {
                worst = worst.max((*p - *q).length());
            }
        }
    }
    println!("worst keypoint shift {:.2} mm", worst * 1000.0);
    assert!(worst < 0.01, "sparsifying moved a keypoint by {:.1} mm", worst * 1000.0);
}
