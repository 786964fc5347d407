//! Every supported family on the tiny synthetic graphs of models/test/ (scripts/make_test_onnx.py):
//! their outputs are known functions of the input, so pre-processing, the inverse letterbox/crop
//! mapping and decoding are checked exactly.

use std::path::{Path, PathBuf};
use std::process::Command;

use image::{Rgb, RgbImage};
use mocap::observe::{BodyCamera, CameraOrigin, Pose2d};
use mocap::perceive::families::{FrameInput, FrameState, Grid, run_model};
use mocap::perceive::manifest::{Kind, Manifest};
use mocap::perceive::model::Model;
use mocap::perceive::runtime::resolve_library;
use mocap::perceive::{PerceiveConfig, PerceiveError, RuntimeOptions, check_models, perceive};

fn test_model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models/test").join(name)
}

/// A one-model manifest: `[kind]` with `body` (family etc.), the model file by absolute path.
fn manifest(text: &str) -> Manifest {
    let text = text.replace("@", &test_model("").display().to_string());
    Manifest::parse(&text, Path::new("/synthetic/models.toml")).unwrap_or_else(|e| panic!("{e}"))
}

fn model(manifest: &Manifest, kind: Kind) -> Model {
    Model::load(manifest.get(kind).unwrap(), &RuntimeOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn run(
    models: &mut [Model],
    image: &RgbImage,
    scale: f64,
    state: &mut FrameState,
) -> Result<(), PerceiveError> {
    let video = image.dimensions();
    let frame =
        FrameInput { index: 0, image, video, grid: Grid::new(video, scale), max_people: 8, lifter: None };
    models.iter_mut().try_for_each(|m| run_model(m, &frame, state))
}

fn pose_with_box(bbox: [f32; 4]) -> Pose2d {
    Pose2d { keypoints: vec![[0.0, 0.0, 1.0]; 17], bbox, score: 0.9, track: None, appearance: None }
}

/// 64x48, grey levels 4·x.
fn gradient() -> RgbImage {
    RgbImage::from_fn(64, 48, |x, _| Rgb([4 * x as u8; 3]))
}

const DEPTH_INVERSE: &str = r#"
[depth]
family = "inverse-depth"
file = "@/depth_mean_nchw.onnx"
[depth.input]
size = [32, 32]
resize = "letterbox"
scale = 1.0
"#;

#[test]
fn inverse_depth_is_letterboxed_mapped_back_and_normalised() {
    let m = manifest(DEPTH_INVERSE);
    let mut models = [model(&m, Kind::Depth)];
    let mut state = FrameState::default();
    run(&mut models, &gradient(), 0.25, &mut state).unwrap();
    let depth = state.depth.unwrap();
    assert_eq!(depth.dim(), (12, 16));
    // Tensor column j holds 8j + 2; grid cell u samples tensor x = 2u + 1, i.e. 16u + 6: linear in u,
    // so min-max normalisation gives u / 15 in every row.
    for ((_, u), &d) in depth.indexed_iter() {
        assert!((d - u as f32 / 15.0).abs() < 1e-5, "cell {u}: {d}");
    }
}

#[test]
fn metric_depth_becomes_normalised_disparity() {
    let m = manifest(
        r#"
[depth]
family = "metric-depth"
file = "@/depth_metric_nhwc.onnx"
[depth.input]
size = [32, 32]
layout = "nhwc"
scale = 1.0
"#,
    );
    let mut models = [model(&m, Kind::Depth)];
    let mut state = FrameState::default();
    run(&mut models, &gradient(), 0.25, &mut state).unwrap();
    let depth = state.depth.unwrap();
    // Tensor column j has depth 1 + 8j + 2; it becomes disparity 1/depth at the model's resolution,
    // then cell u samples halfway between columns 2u and 2u + 1. Nearest (u = 0) → 1.
    let disparity = |u: f32| 0.5 / (3.0 + 16.0 * u) + 0.5 / (11.0 + 16.0 * u);
    for ((_, u), &d) in depth.indexed_iter() {
        let want = (disparity(u as f32) - disparity(15.0)) / (disparity(0.0) - disparity(15.0));
        assert!((d - want).abs() < 1e-5, "cell {u}: {d} vs {want}");
    }
}

#[test]
fn yolo_pose_nms_and_letterbox_inverse() {
    let m = manifest(
        r#"
[pose2d]
family = "yolo-pose"
file = "@/yolo_pose.onnx"
min_score = 0.25
iou = 0.5
[pose2d.input]
size = [64, 64]
pad = 114
"#,
    );
    let mut models = [model(&m, Kind::Pose2d)];
    let mut state = FrameState::default();
    // 128x96 → 64x48 content with 8-px bands: video = (2·x, 2·(y − 8)).
    run(&mut models, &RgbImage::new(128, 96), 0.125, &mut state).unwrap();
    let poses = &state.detections.poses;
    assert_eq!(poses.len(), 2, "anchor 1 is suppressed by anchor 0, anchor 3 scores too low");
    assert_eq!(poses[0].score, 0.9);
    assert_eq!(poses[0].bbox, [24.0, 4.0, 56.0, 84.0]);
    assert_eq!(poses[1].score, 0.8);
    assert_eq!(poses[1].bbox, [84.0, 18.0, 108.0, 78.0]);
    for (k, kp) in poses[0].keypoints.iter().enumerate() {
        let k = k as f32;
        assert_eq!(kp[0], 24.0 + 2.0 * k);
        assert_eq!(kp[1], 4.0 + 4.0 * k);
        assert!((kp[2] - (0.5 + k / 100.0)).abs() < 1e-6);
    }
}

#[test]
fn yolo_seg_masks_are_prototype_combinations_inside_boxes() {
    let m = manifest(
        r#"
[segment]
family = "yolo-seg"
file = "@/yolo_seg.onnx"
classes = 1
[segment.input]
size = [64, 64]
[segment.outputs]
predictions = "output0"
protos = "output1"
"#,
    );
    let mut models = [model(&m, Kind::Segment)];
    let mut state = FrameState::default();
    run(&mut models, &RgbImage::new(64, 64), 0.25, &mut state).unwrap();
    let labels = state.masks.unwrap();
    let mut expected = ndarray::Array2::<u8>::zeros((16, 16));
    expected.slice_mut(ndarray::s![2..14, 1..7]).fill(1); // anchor 0: its box, left half
    expected.slice_mut(ndarray::s![1..8, 9..15]).fill(2); // anchor 1: its box, top half
    assert_eq!(labels, expected);
    let instances = &state.detections.instances;
    assert_eq!(instances.len(), 2);
    assert_eq!(instances[0].bbox, [4.0, 8.0, 28.0, 56.0]);
    assert_eq!(instances[1].score, 0.8);
}

#[test]
fn label_maps_are_renumbered_with_boxes() {
    let m = manifest(
        r#"
[segment]
family = "label-map"
file = "@/label_map.onnx"
[segment.input]
size = [32, 32]
resize = "stretch"
scale = 1.0
"#,
    );
    let mut models = [model(&m, Kind::Segment)];
    let image = RgbImage::from_fn(32, 32, |x, y| {
        Rgb([
            if x < 16 {
                0
            } else if y < 16 {
                5
            } else {
                9
            },
            0,
            0,
        ])
    });
    let mut state = FrameState::default();
    run(&mut models, &image, 0.25, &mut state).unwrap();
    let labels = state.masks.unwrap();
    assert_eq!(labels[[0, 0]], 0);
    assert_eq!(labels[[1, 5]], 1);
    assert_eq!(labels[[6, 7]], 2);
    assert_eq!(state.detections.instances[0].bbox, [16.0, 0.0, 32.0, 16.0]);
    assert_eq!(state.detections.instances[1].bbox, [16.0, 16.0, 32.0, 32.0]);
}

#[test]
fn top_down_masks_are_pasted_back_through_the_crop() {
    let m = manifest(
        r#"
[pose2d]
family = "yolo-pose"
file = "@/yolo_pose.onnx"
[pose2d.input]
size = [64, 64]
[segment]
family = "topdown-mask"
file = "@/mask_topdown.onnx"
boxes = "pose2d"
expand = 1.0
[segment.input]
size = [32, 32]
layout = "nhwc"
"#,
    );
    let mut segment = [model(&m, Kind::Segment)];
    // A red rectangle x 16..32, y 16..48; the person's box is that rectangle.
    let image = RgbImage::from_fn(64, 64, |x, y| {
        Rgb([if (16..32).contains(&x) && (16..48).contains(&y) { 255 } else { 0 }, 0, 0])
    });
    let mut state = FrameState::default();
    state.detections.poses = vec![pose_with_box([16.0, 16.0, 32.0, 48.0])];
    run(&mut segment, &image, 0.25, &mut state).unwrap();
    let mut expected = ndarray::Array2::<u8>::zeros((16, 16));
    expected.slice_mut(ndarray::s![4..12, 4..8]).fill(1);
    assert_eq!(state.masks.unwrap(), expected);
    assert_eq!(state.detections.instances.len(), 1);
}

#[test]
fn crop_regressor_gives_axis_angle_betas_and_crop_camera_per_person() {
    let m = manifest(
        r#"
[pose2d]
family = "yolo-pose"
file = "@/yolo_pose.onnx"
[pose2d.input]
size = [64, 64]
[regressor]
family = "crop-regressor"
file = "@/regressor_crop_rotmat.onnx"
rotation = "matrix"
expand = 1.0
[regressor.input]
size = [32, 32]
[regressor.outputs]
global_orient = "global_orient"
body_pose = "body_pose"
betas = "betas"
camera = "pred_cam"
"#,
    );
    let mut regressor = [model(&m, Kind::Regressor)];
    // Left half grey 51 (0.2 after /255), right half 102 (0.4): the crop mean m differs per person.
    let image = RgbImage::from_fn(64, 32, |x, _| Rgb([if x < 32 { 51 } else { 102 }; 3]));
    let mut state = FrameState::default();
    state.detections.poses =
        vec![pose_with_box([2.0, 2.0, 30.0, 30.0]), pose_with_box([34.0, 2.0, 62.0, 30.0])];
    run(&mut regressor, &image, 0.25, &mut state).unwrap();
    let bodies = &state.detections.bodies;
    assert_eq!(bodies.len(), 2);
    for (i, (body, m)) in bodies.iter().zip([0.2f32, 0.4]).enumerate() {
        assert_eq!(body.pose_index, Some(i));
        // global orientation Rx(m) → axis-angle (m, 0, 0); the body joints are identities.
        assert!((body.pose[0] - m).abs() < 1e-5 && body.pose[1].abs() < 1e-6, "{:?}", &body.pose[..3]);
        assert!(body.pose[3..].iter().all(|v| v.abs() < 1e-6));
        for (k, b) in body.betas.iter().enumerate() {
            assert!((b - m * (k + 1) as f32).abs() < 1e-5);
        }
        let BodyCamera::Crop { s, tx, ty, bbox } = &body.camera else { panic!("{:?}", body.camera) };
        assert!((s - m).abs() < 1e-5 && (tx - 0.1).abs() < 1e-6 && (ty + 0.2).abs() < 1e-6);
        assert_eq!(*bbox, state.detections.poses[i].bbox);
    }
}

#[test]
fn slot_regressor_keeps_confident_slots() {
    let m = manifest(
        r#"
[regressor]
family = "slot-regressor"
file = "@/regressor_slots.onnx"
min_score = 0.3
[regressor.input]
size = [64, 64]
[regressor.outputs]
pose = "smpl_thetas"
betas = "smpl_betas"
camera = "cam"
score = "scores"
"#,
    );
    let mut models = [model(&m, Kind::Regressor)];
    let mut state = FrameState::default();
    run(&mut models, &RgbImage::new(64, 64), 0.25, &mut state).unwrap();
    let bodies = &state.detections.bodies;
    assert_eq!(bodies.iter().map(|b| b.score).collect::<Vec<_>>(), vec![0.9, 0.7]);
    assert!((bodies[1].pose[5] - 0.205).abs() < 1e-6, "slot 2: (5 + 200) / 1000");
    assert!((bodies[1].betas[0] + 0.2).abs() < 1e-6);
    assert_eq!(
        bodies[1].camera,
        BodyCamera::WeakPerspective { s: 2.5, tx: 0.2, ty: -0.2, origin: CameraOrigin::Model }
    );
}

#[test]
fn perceive_streams_a_synthetic_clip_into_a_cache() {
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("test.mkv");
    let status = Command::new("ffmpeg")
        .args([
            "-loglevel",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=64x48:rate=10",
            "-frames:v",
            "5",
        ])
        .args(["-c:v", "ffv1"])
        .arg(&clip)
        .status()
        .expect("the ffmpeg CLI (scripts/setup.sh installs it)");
    assert!(status.success());
    let mut m = manifest(DEPTH_INVERSE);
    m.models.extend(
        manifest("[segment]\nfamily = \"label-map\"\nfile = \"@/label_map.onnx\"\n[segment.input]\nsize = [32, 32]\n")
            .models,
    );
    let out = dir.path().join("obs");
    let mut config = PerceiveConfig { working_scale: 0.25, ..PerceiveConfig::default() };
    config.decode.stride = 2;
    let summary = perceive(&clip, &m, &out, &config).unwrap();
    assert_eq!(summary.frames, 3, "frames 0, 2, 4");
    let cache = mocap::observe::read_cache(&out).unwrap();
    assert_eq!(cache.meta.fps, 5.0, "every second frame of a 10 fps clip");
    assert_eq!(cache.depth.as_ref().unwrap().dim(), (3, 12, 16));
    assert_eq!(cache.masks.as_ref().unwrap().dim(), (3, 12, 16));
    assert_eq!(cache.meta.models.depth.as_ref().unwrap().id, "depth_mean_nchw");
    assert_eq!(cache.meta.extra["perception"]["source_frames"]["stride"], 2);
}

// ---- bad input -------------------------------------------------------------------------------

fn load_error(text: &str) -> String {
    let m = manifest(text);
    match Model::load(&m.models[0], &RuntimeOptions::default()) {
        Ok(_) => panic!("loaded"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn missing_and_corrupt_files_name_the_model() {
    let e = load_error(
        "[depth]\nfamily = \"inverse-depth\"\nfile = \"@/nope.onnx\"\n[depth.input]\nsize = [8, 8]\n",
    );
    assert!(e.starts_with("model depth (") && e.contains("nope.onnx") && e.contains("cannot read"), "{e}");
    let e = load_error(
        "[depth]\nfamily = \"inverse-depth\"\nfile = \"@/corrupt.onnx\"\n[depth.input]\nsize = [8, 8]\n",
    );
    assert!(e.starts_with("model depth (") && e.contains("ONNX Runtime cannot load it"), "{e}");
    let e = load_error(
        "[depth]\nfamily = \"inverse-depth\"\nfile = \"@/depth_mean_nchw.onnx\"\nsha256 = \"00000000000000000000000000000000000000000000000000000000000000ff\"\n[depth.input]\nsize = [8, 8]\n",
    );
    assert!(e.contains("sha256 is") && e.contains("the manifest says 0000"), "{e}");
}

const WRONG_FAMILY: &str = r#"
[pose2d]
family = "movenet-multipose"
file = "@/yolo_pose.onnx"
[pose2d.input]
size = [64, 64]
layout = "nhwc"
dtype = "i32"
"#;

#[test]
fn a_model_that_does_not_fit_its_family_is_spelled_out() {
    let e = load_error(WRONG_FAMILY);
    assert!(e.starts_with("model pose2d: does not fit family movenet-multipose"), "{e}");
    assert!(e.contains("input images is Float32, the manifest's dtype is Int32"), "{e}");
    assert!(e.contains("has 64 channels where layout Nhwc puts them"), "{e}");
    assert!(e.contains("output output0 float32[1,56,8] (keypoints) has 8 values on its last axis"), "{e}");

    let reports = check_models(&manifest(WRONG_FAMILY), &RuntimeOptions::default()).unwrap();
    assert!(!reports[0].ok);
    let text = reports[0].to_string();
    assert!(text.contains("MISMATCH") && text.contains("in  images float32[1,3,64,64]"), "{text}");
    let good = check_models(&manifest(DEPTH_INVERSE), &RuntimeOptions::default()).unwrap();
    assert!(good[0].ok, "{}", good[0]);
}

#[test]
fn nan_outputs_name_model_and_frame() {
    let m = manifest(
        "[depth]\nfamily = \"inverse-depth\"\nfile = \"@/nan_depth.onnx\"\n[depth.input]\nsize = [8, 8]\n",
    );
    let mut models = [model(&m, Kind::Depth)];
    let e = run(&mut models, &gradient(), 0.25, &mut FrameState::default()).unwrap_err().to_string();
    assert!(e.starts_with("model depth: frame 0: output predicted_depth: holds non-finite values"), "{e}");
}

#[test]
fn a_missing_runtime_library_is_an_error_with_a_hint() {
    let e = resolve_library(Some(Path::new("/nonexistent/libonnxruntime.so"))).unwrap_err().to_string();
    assert!(
        e.contains("--ort-lib /nonexistent/libonnxruntime.so: no such file")
            && e.contains("scripts/setup.sh"),
        "{e}"
    );
    let empty = tempfile::tempdir().unwrap();
    let e = resolve_library(Some(empty.path())).unwrap_err().to_string();
    assert!(e.contains("the directory holds no libonnxruntime.so"), "{e}");
}

#[test]
fn every_example_manifest_parses() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            Manifest::load(&path).unwrap_or_else(|e| panic!("{e}"));
            count += 1;
        }
    }
    assert!(count >= 5, "models/*.toml: {count}");
}
