//! Real-model tests (MoveNet MultiPose, NanoDet, BlazePose: the in-repo copies in models/default/,
//! through models/real-models.toml) on real data in the repository: golden tensors
//! (tests/fixtures/golden/) and the basketball frames (tests/fixtures/media/). Every test always
//! runs: none can pass because its input is missing.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use image::RgbImage;
use mocap::perceive::families::{FrameInput, FrameState, Grid, detector, pose, run_model};
use mocap::perceive::manifest::{Family, Kind, Manifest};
use mocap::perceive::model::Model;
use mocap::perceive::preprocess::{Affine, TensorBatch};
use mocap::perceive::{PerceiveConfig, RuntimeOptions, perceive};
use serde_json::Value;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The folder of the basketball frames `basketball{1,2}.png`.
fn media() -> PathBuf {
    common::fixture("media/basketball1.png");
    common::fixture("media/basketball2.png");
    common::fixture("media")
}

fn manifest() -> Manifest {
    Manifest::load(&repo().join("models/real-models.toml")).expect("models/real-models.toml")
}

fn read_bin(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

fn read_bin_i32(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    bytes.chunks_exact(4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32).collect()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn load(kind: Kind) -> Model {
    let manifest = manifest();
    Model::load(manifest.get(kind).unwrap(), &RuntimeOptions::default()).unwrap()
}

#[test]
fn movenet_golden_tensor_decodes_to_the_recorded_people() {
    let expected = common::fixture("golden/movenet-multipose");
    let mut model = load(Kind::Pose2d);
    let input = read_bin_i32(&expected.join("in_input.bin"));
    let outputs = model.run(0, TensorBatch::from_values(vec![1, 384, 512, 3], input)).unwrap();
    // The raw output is ORT's recorded output exactly.
    let (_, raw) = outputs.get("keypoints").unwrap();
    let golden = read_bin(&expected.join("out_output_0.bin"));
    let worst = raw.data.iter().zip(&golden).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "raw output differs from the golden one by {worst}");
    // 512x384 tensor from the 768x576 frame: tensor px × 1.5.
    let to_video = Affine { sx: 1.5, sy: 1.5, ox: 0.0, oy: 0.0 };
    let poses = pose::decode_movenet(&outputs, (512, 384), &to_video, 0.2).unwrap();
    let decoded = json(&expected.join("decoded.json"));
    let people = decoded["people"].as_array().unwrap();
    assert_eq!(poses.len(), people.len());
    for person in people {
        let score = person["score"].as_f64().unwrap();
        let bbox: Vec<f64> =
            person["box_px_xyxy"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        // Scores tie to 1e-3, so each recorded person is matched by its box.
        let distance = |p: &mocap::observe::Pose2d| {
            (f64::from(p.bbox[0]) - bbox[0]).abs() + (f64::from(p.bbox[1]) - bbox[1]).abs()
        };
        let found = poses.iter().min_by(|a, b| distance(a).total_cmp(&distance(b))).unwrap();
        assert!(close(f64::from(found.score), score, 1e-3), "score {} vs {score}", found.score);
        for (got, want) in found.bbox.iter().zip(&bbox) {
            assert!(close(f64::from(*got), *want, 0.11), "box {:?} vs {bbox:?}", found.bbox);
        }
        for (got, want) in found.keypoints.iter().zip(person["keypoints_px_xy_score"].as_array().unwrap()) {
            let want: Vec<f64> = want.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            assert!(
                close(f64::from(got[0]), want[0], 0.11) && close(f64::from(got[1]), want[1], 0.11),
                "{got:?} vs {want:?}"
            );
            assert!(close(f64::from(got[2]), want[2], 1.1e-3));
        }
    }
}

#[test]
fn nanodet_golden_tensor_decodes_to_the_recorded_people() {
    let expected = common::fixture("golden/nanodet");
    let mut model = load(Kind::Detector);
    let input = read_bin(&expected.join("in_input_1_0.bin"));
    let outputs = model.run(0, TensorBatch::from_values(vec![1, 3, 416, 416], input)).unwrap();
    let Family::Nanodet { strides, bins, class, min_score, iou, .. } = &model.spec.family else { panic!() };
    let names: Vec<String> = model.roles.iter().map(|(r, _)| r.clone()).collect();
    let params = detector::NanodetParams {
        strides,
        bins: *bins,
        class: *class,
        min_score: *min_score,
        iou: *iou,
        names: &names,
    };
    let to_video = Affine { sx: 768.0 / 416.0, sy: 576.0 / 416.0, ox: 0.0, oy: 0.0 };
    let boxes = detector::decode_nanodet(&outputs, &params, (416, 416), &to_video).unwrap();
    let decoded = json(&expected.join("decoded.json"));
    let people: Vec<&Value> =
        decoded["detections"].as_array().unwrap().iter().filter(|d| d["class_id"] == 0).collect();
    assert_eq!(boxes.len(), people.len(), "{boxes:?}");
    for (found, want) in boxes.iter().zip(people) {
        assert!(close(f64::from(found.score), want["score"].as_f64().unwrap(), 1e-3));
        for (got, w) in found.bbox.iter().zip(want["box_px_xyxy"].as_array().unwrap()) {
            assert!(close(*got, w.as_f64().unwrap(), 0.11), "{:?} vs {}", found.bbox, want["box_px_xyxy"]);
        }
    }
}

fn basketball(media: &Path, n: u32) -> RgbImage {
    image::open(media.join(format!("basketball{n}.png"))).unwrap().to_rgb8()
}

#[test]
fn blazepose_masks_give_one_instance_per_person() {
    let media = media();
    let mut pose2d = load(Kind::Pose2d);
    let mut segment = load(Kind::Segment);
    let image = basketball(&media, 1);
    let grid = Grid::new((640, 480), 0.125);
    let frame = FrameInput { index: 0, image: &image, video: (640, 480), grid, max_people: 8, lifter: None };
    let mut state = FrameState::default();
    run_model(&mut pose2d, &frame, &mut state).unwrap();
    run_model(&mut segment, &frame, &mut state).unwrap();
    let poses = &state.detections.poses;
    assert_eq!(poses.len(), 2, "MODELS.md: basketball1 at 256x192 holds 2 people: {poses:?}");
    let labels = state.masks.expect("a label map");
    assert_eq!(labels.dim(), (60, 80));
    assert_eq!(state.detections.instances.len(), 2);
    for (k, pose) in poses.iter().enumerate() {
        // Instance k+1 is pose k's: most of its cells lie inside the pose's box (expanded a little).
        let cells: Vec<(f64, f64)> = labels
            .indexed_iter()
            .filter(|(_, l)| **l as usize == k + 1)
            .map(|((v, u), _)| grid.centre(u, v))
            .collect();
        assert!(cells.len() >= 20, "instance {} has only {} cells", k + 1, cells.len());
        let [x0, y0, x1, y1] = pose.bbox.map(f64::from);
        let (mx, my) = ((x1 - x0) * 0.1, (y1 - y0) * 0.1);
        let inside = cells
            .iter()
            .filter(|(x, y)| *x >= x0 - mx && *x <= x1 + mx && *y >= y0 - my && *y <= y1 + my)
            .count();
        assert!(
            inside as f64 >= 0.9 * cells.len() as f64,
            "instance {}: {inside}/{} cells in its box",
            k + 1,
            cells.len()
        );
    }
}

#[test]
fn perceive_writes_a_valid_cache_for_the_basketball_clip() {
    let media = media();
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("basketball.mkv");
    let status = Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-framerate", "5", "-start_number", "1", "-i"])
        .arg(media.join("basketball%d.png"))
        .args(["-frames:v", "2", "-c:v", "ffv1", "-pix_fmt", "rgb24"])
        .arg(&clip)
        .status()
        .expect("the ffmpeg CLI (scripts/setup.sh installs it)");
    assert!(status.success());
    let out = dir.path().join("obs");
    let config = PerceiveConfig::default();
    let summary = perceive(&clip, &manifest(), &out, &config).unwrap();
    eprintln!("{summary}");
    assert_eq!(summary.frames, 2);
    let cache = mocap::observe::read_cache(&out).unwrap();
    assert_eq!((cache.meta.width, cache.meta.height), (640, 480));
    assert_eq!(cache.detections.len(), 2);
    let models = &cache.meta.models;
    assert_eq!(models.pose2d.as_ref().unwrap().id, "movenet-multipose");
    assert_eq!(
        models.segment.as_ref().unwrap().sha256.as_deref(),
        Some("b6caea86121ef2a7625420d1be54f8ca1c1cf9e6dc9d261d879b5f361c3259b1")
    );
    let timings = &cache.meta.extra["perception"]["timings_ms_per_frame"];
    assert_eq!(timings.as_array().unwrap().len(), 3, "{timings}");
    assert!(timings[1]["infer_ms"].as_f64().unwrap() > 0.0);
    let masks = cache.masks.as_ref().unwrap();
    assert_eq!(masks.dim(), (2, 60, 80));
    for (t, frame) in cache.detections.iter().enumerate() {
        assert_eq!(frame.poses.len(), 2, "frame {t}");
        assert_eq!(frame.instances.len(), 2, "frame {t}");
    }
    // Tracked-looking: each person moves little between the two consecutive frames.
    for p in &cache.detections[0].poses {
        let centre = |b: [f32; 4]| ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
        let (x, y) = centre(p.bbox);
        let nearest = cache.detections[1]
            .poses
            .iter()
            .map(|q| {
                let (qx, qy) = centre(q.bbox);
                ((qx - x).powi(2) + (qy - y).powi(2)).sqrt()
            })
            .fold(f32::INFINITY, f32::min);
        assert!(nearest < 30.0, "a person jumped {nearest} px between consecutive frames");
    }
}

/// Throughput of MoveNet-multipose + BlazePose masks (and NanoDet) on this machine:
/// `cargo test --release --test perceive_real -- --ignored --nocapture throughput`.
#[test]
#[ignore = "a timing run, not a check"]
fn throughput() {
    let media = media();
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("basketball-loop.mkv");
    // 40 frames: the two basketball frames alternating.
    let status = Command::new("ffmpeg")
        .args([
            "-loglevel",
            "error",
            "-y",
            "-stream_loop",
            "19",
            "-framerate",
            "25",
            "-start_number",
            "1",
            "-i",
        ])
        .arg(media.join("basketball%d.png"))
        .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"])
        .arg(&clip)
        .status()
        .unwrap();
    assert!(status.success());
    let manifest = manifest();
    for kinds in [vec![Kind::Pose2d, Kind::Segment], vec![Kind::Detector, Kind::Pose2d, Kind::Segment]] {
        let mut m = manifest.clone();
        m.models.retain(|spec| kinds.contains(&spec.kind));
        let summary = perceive(&clip, &m, &dir.path().join("obs"), &PerceiveConfig::default()).unwrap();
        println!("{summary}");
    }
}

#[test]
fn nanodet_boxes_and_blazepose_landmarks_give_top_down_poses() {
    let media = media();
    let manifest = Manifest::load(&repo().join("models/detector-topdown-pose.toml")).unwrap();
    let mut models: Vec<Model> =
        manifest.models.iter().map(|s| Model::load(s, &RuntimeOptions::default()).unwrap()).collect();
    let image = basketball(&media, 1);
    let frame = FrameInput {
        index: 0,
        image: &image,
        video: (640, 480),
        grid: Grid::new((640, 480), 0.125),
        max_people: 8,
        lifter: None,
    };
    let mut state = FrameState::default();
    for model in &mut models {
        run_model(model, &frame, &mut state).unwrap();
    }
    assert_eq!(state.boxes.len(), 2, "{:?}", state.boxes);
    assert_eq!(state.detections.poses.len(), 2);
    assert_eq!(state.detections.instances.len(), 2);
    for (pose, person) in state.detections.poses.iter().zip(&state.boxes) {
        // Landmarks can reach past a loose detector box, not past the crop the model saw.
        let [x0, y0, x1, y1] = mocap::perceive::preprocess::square_around(person.bbox, 1.25);
        let (nose, ankle) = (pose.keypoints[0], pose.keypoints[15]);
        assert!(nose[1] < ankle[1], "the nose is above the ankle: {pose:?}");
        for k in [nose, ankle] {
            let (x, y) = (f64::from(k[0]), f64::from(k[1]));
            assert!(x > x0 && x < x1 && y > y0 && y < y1, "{k:?} outside the crop of {:?}", person.bbox);
        }
    }
}

/// The default models keep the people MoveNet drops, on frames 100–109 of the shared street clip
/// (tests/fixtures/video/street-pair.mp4: seven pedestrians, two of them a couple at the top right
/// 50–60 px tall, one a far walker of 30 px). MoveNet poses a different subset on each frame (two
/// on one, six on the next); NanoDet (every 5th frame) boxes the people no pose accounts for, and
/// everyone posed in a frame is looked for again in the next by a BlazePose crop — in the run that
/// gives the masks and 3D starts — and posed from BlazePose's own landmarks when MoveNet dropped them.
#[test]
fn the_default_models_keep_the_people_movenet_drops_from_frame_to_frame() {
    let video = repo().join("tests/fixtures/video/street-pair.mp4");
    let default = Manifest::load(&repo().join("models/default/manifest.toml")).unwrap();
    let config = PerceiveConfig {
        body_model: Some(repo().join("models/body/open-body.npz")),
        ..PerceiveConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let summary = perceive(&video, &default, &dir.path().join("all"), &config).unwrap();
    eprintln!("{summary}");
    let mut movenet_only = default.clone();
    movenet_only.models.retain(|m| m.kind == Kind::Pose2d);
    perceive(&video, &movenet_only, &dir.path().join("movenet"), &config).unwrap();
    let all = mocap::observe::read_cache(&dir.path().join("all")).unwrap();
    let movenet = mocap::observe::read_cache(&dir.path().join("movenet")).unwrap();
    assert_eq!(all.detections.len(), 10);

    let iou = |a: [f32; 4], b: [f32; 4]| mocap::perceive::nms::iou(&a.map(f64::from), &b.map(f64::from));
    for (t, (frame, alone)) in all.detections.iter().zip(&movenet.detections).enumerate() {
        // MoveNet's poses come first, unchanged; the people it dropped after them.
        let n = alone.poses.len();
        assert!(frame.poses.len() >= n, "frame {t}");
        for (a, b) in frame.poses.iter().zip(&alone.poses) {
            assert_eq!(a.bbox, b.bbox, "frame {t}");
        }
        let extras = &frame.poses[n..];
        for pose in extras {
            let seen = pose.keypoints.iter().filter(|k| k[2] >= 0.5).count();
            assert!(seen >= 8, "frame {t}: a dropped person posed from {seen} keypoints");
            // Upright and person-sized, not a cone's collapsed landmarks.
            let [x0, y0, x1, y1] = pose.bbox;
            assert!(
                y1 - y0 >= 20.0 && y1 - y0 >= 1.2 * (x1 - x0),
                "frame {t}: {:?} is no standing person",
                pose.bbox
            );
            // Not a second box on someone MoveNet posed. (Boxes may overlap much: on frame 4 a
            // woman walks in front of a man, and MoveNet's one box spans both.)
            for other in &frame.poses[..n] {
                assert!(
                    iou(pose.bbox, other.bbox) < 0.8,
                    "frame {t}: {:?} repeats a MoveNet pose",
                    pose.bbox
                );
            }
        }
        // Everyone, dropped or not, has a 3D start named by its pose, and a mask unless someone
        // in front hides every cell of it on the 1/8 grid (the painter drops such instances).
        assert!(frame.instances.len() <= frame.poses.len(), "frame {t}");
        for k in n..frame.poses.len() {
            assert!(
                frame.bodies.iter().any(|b| b.pose_index == Some(k)),
                "frame {t}: pose {k} has no 3D start"
            );
        }
    }
    // Continuity: of the people posed in a frame, the share posed again in the next (a pose
    // centred inside their box: an overlap test would miss the far walker, 10 px wide).
    let continuity = |cache: &mocap::observe::Observations| {
        let (mut kept, mut total) = (0, 0);
        for pair in cache.detections.windows(2) {
            for p in &pair[0].poses {
                let [x0, y0, x1, y1] = p.bbox;
                let inside = |q: &mocap::observe::Pose2d| {
                    let (cx, cy) = ((q.bbox[0] + q.bbox[2]) / 2.0, (q.bbox[1] + q.bbox[3]) / 2.0);
                    (x0..=x1).contains(&cx) && (y0..=y1).contains(&cy)
                };
                total += 1;
                kept += usize::from(pair[1].poses.iter().any(inside));
            }
        }
        kept as f64 / total.max(1) as f64
    };
    let poses: usize = all.detections.iter().map(|f| f.poses.len()).sum();
    let instances: usize = all.detections.iter().map(|f| f.instances.len()).sum();
    assert!(instances as f64 >= 0.9 * poses as f64, "{instances} masks for {poses} poses");
    let (with, without) = (continuity(&all), continuity(&movenet));
    let count = |cache: &mocap::observe::Observations| {
        cache.detections.iter().map(|f| f.poses.len()).collect::<Vec<_>>()
    };
    eprintln!(
        "poses per frame {:?} (MoveNet alone {:?}); continuity {with:.2} ({without:.2})",
        count(&all),
        count(&movenet)
    );
    // Measured 0.94 against 0.74; the rest are a 10 px walker whose next box is centred a pixel
    // outside this one's, and MoveNet's one box over a woman passing in front of a man.
    assert!(with >= 0.9 && with > without + 0.1, "continuity {with:.2} against MoveNet's {without:.2}");
    let movenet_poses: usize = movenet.detections.iter().map(|f| f.poses.len()).sum();
    assert!(poses as f64 >= 1.25 * movenet_poses as f64, "{poses} poses against MoveNet's {movenet_poses}");
}
