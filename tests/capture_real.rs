//! `mocap VIDEO` on real footage with the built-in open models and nothing else: a 40-frame cut
//! of the shared street clip (tests/fixtures/video/street-40.mp4, OpenCV sample data, 768×576,
//! 10 fps, three to four pedestrians of 80–110 px). No ground truth exists: this checks that it
//! runs, finds, tracks and places people plausibly, with real ONNX Runtime and real decoding.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn capture(video: &Path, out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mocap"))
        .arg(video)
        .arg("--out")
        .arg(out)
        .output()
        .expect("the mocap binary runs")
}

#[test]
fn the_street_clip_gives_tracked_people_with_a_lifted_start_and_adult_sizes() {
    let video = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/video/street-40.mp4");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("street");
    let first = capture(&video, &out);
    let err = String::from_utf8_lossy(&first.stderr).into_owned();
    assert!(first.status.success(), "{err}");
    // Every export of a real capture, the overlay on the clip itself among them.
    for file in ["result.json", "motion.glb", "person_0.bvh", "capture.npz", "topview.png", "overlay.mp4"] {
        assert!(out.join(file).is_file(), "{file} missing: {err}");
    }
    let overlay = mocap::video::probe(&out.join("overlay.mp4")).unwrap();
    assert_eq!((overlay.width, overlay.height, overlay.frame_count), (768, 576, 40));

    // Perception with the default manifest: every frame has poses, masks and lifted bodies.
    let detections: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("obs/detections.json")).unwrap()).unwrap();
    let frames = detections["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 40);
    let median = |key: &str| {
        let mut n: Vec<usize> = frames.iter().map(|f| f[key].as_array().map_or(0, Vec::len)).collect();
        n.sort_unstable();
        n[n.len() / 2]
    };
    // Three people walk in the first frames, a fourth joins: at 256×192 MoveNet found one.
    assert!(median("poses") >= 3, "{}", median("poses"));
    assert!(median("bodies") >= 3, "a 3D start for each pose from BlazePose's landmarks");
    assert!(median("instances") >= 3);
    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("obs/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["models"]["regressor"]["id"], "blazepose-full");
    assert_eq!(meta["pose_calibration"]["family"], "movenet-multipose");

    // The fit: at least four people, each with a body start, adult sizes, nothing non-finite.
    let result: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    let people = result["people"].as_array().unwrap();
    assert!(people.len() >= 4, "{err}");
    let model = mocap::body::BodyModel::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz"),
    )
    .unwrap();
    for p in people {
        let betas: Vec<f64> = p["betas"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let height = p["scale"].as_f64().unwrap() * model.height_m(&betas);
        assert!((1.45..=2.0).contains(&height), "person {}: {height:.2} m", p["id"]);
        // Only frames in view: no one is invented before they walk in or after they leave.
        assert!(p["frames"].as_array().unwrap().len() <= 40);
        for joints in p["joints"].as_array().unwrap() {
            for j in joints.as_array().unwrap() {
                assert!(j.as_array().unwrap().iter().all(|v| v.as_f64().is_some_and(f64::is_finite)));
            }
        }
    }

    // A second run with the same inputs starts at the fit.
    let second = capture(&video, &out);
    let err = String::from_utf8_lossy(&second.stderr).into_owned();
    assert!(second.status.success(), "{err}");
    assert!(err.contains("observations reused"), "{err}");
    assert!(!err.contains("perceived"), "{err}");
}

#[test]
fn an_altered_default_model_is_named() {
    // A copy of the default models with one byte of MoveNet changed: the sha256 check names it.
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default");
    let dir = tempfile::tempdir().unwrap();
    for entry in std::fs::read_dir(&models).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, dir.path().join(path.file_name().unwrap())).unwrap();
    }
    let movenet = dir.path().join("movenet-multipose.onnx");
    let mut bytes = std::fs::read(&movenet).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&movenet, bytes).unwrap();
    let video = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/video/street-40.mp4");
    let output = Command::new(env!("CARGO_BIN_EXE_mocap"))
        .arg(&video)
        .arg("--models")
        .arg(dir.path().join("manifest.toml"))
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("movenet-multipose.onnx") && err.contains("sha256"), "{err}");
}

/// The basketball pair (two consecutive real frames, 640×480, two players: one whole, one close
/// to the camera and cut by the frame's edge) through the default models and association: both
/// players are tracked, and no pose is turned away by the size or confidence filters — those
/// rejected are only MoveNet's second detections of a player.
#[test]
fn the_basketball_pair_tracks_both_players_and_rejects_nobody_for_being_small() {
    let media = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/media");
    let dir = tempfile::tempdir().unwrap();
    for n in [1, 2] {
        std::fs::copy(media.join(format!("basketball{n}.png")), dir.path().join(format!("b{n}.png")))
            .unwrap();
    }
    let clip = dir.path().join("pair.mkv");
    let made = Command::new("ffmpeg")
        .args(["-v", "error", "-framerate", "10", "-i"])
        .arg(dir.path().join("b%d.png"))
        .args(["-c:v", "ffv1"])
        .arg(&clip)
        .status()
        .unwrap();
    assert!(made.success());
    let obs = dir.path().join("obs");
    let run = Command::new(env!("CARGO_BIN_EXE_mocap"))
        .args(["perceive", "-q", "--out"])
        .arg(&obs)
        .arg(&clip)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let cache = mocap::observe::read_cache(&obs).unwrap();
    assert_eq!(cache.meta.num_frames, 2);
    let model = mocap::body::BodyModel::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz"),
    )
    .unwrap();
    let config = mocap::associate::AssociateConfig::for_cache(&cache.meta);
    let tracks = mocap::associate::associate(&cache, &model, &config).unwrap();
    assert_eq!(tracks.people.len(), 2, "{}", tracks.summary());
    // The same cache with the pose filters off rejects exactly as many: the duplicates only.
    let unfiltered = mocap::associate::AssociateConfig {
        joint_confidence: 0.0,
        min_confident_joints: 0,
        min_pose_extent: 0.0,
        ..config.clone()
    };
    let all = mocap::associate::associate(&cache, &model, &unfiltered).unwrap();
    assert_eq!(tracks.counts.poses_rejected, all.counts.poses_rejected, "{}", tracks.summary());
}
