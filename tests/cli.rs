//! The real `mocap` binary on good and bad input: exit codes, one-line messages, never a panic.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::file_names;
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/video").join(name)
}

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("the mocap binary runs")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// A failure: the exit code, one line on stderr that mentions `needle`, and no panic.
fn assert_fails(output: &Output, code: i32, needle: &str) {
    let err = stderr(output);
    assert_eq!(output.status.code(), Some(code), "stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected, got: {err}");
    assert!(err.contains(needle), "{needle:?} not in: {err}");
}

#[test]
fn info_on_every_fixture() {
    for (name, size, frames) in [
        ("square-h264.mp4", "64x48", "25 (from the container)"),
        ("square-mpeg4.avi", "64x48", "25 (from the container)"),
        ("square-ffv1.mkv", "64x48", "25 (counted"),
        ("square-rot90.mp4", "48x64 (stored 64x48)", "25 (from the container)"),
        ("square-truncated.mp4", "64x48", "25 (from the container)"),
    ] {
        let out = mocap(&["info", fixture(name).to_str().unwrap()]);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        let text = stdout(&out);
        assert!(text.contains(&format!("size       {size}")), "{name}: {text}");
        assert!(text.contains(&format!("frames     {frames}")), "{name}: {text}");
        assert!(text.contains("fps        25.000"), "{name}: {text}");
        assert!(text.contains("assumed: 60° over the shorter side"), "{name}: {text}");
    }
}

#[test]
fn info_json_with_verify_and_given_intrinsics() {
    let video = fixture("square-rot90.mp4");
    let out = mocap(&["info", "--json", "--verify", "--intrinsics", "50,51,24,32", video.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let info: Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(info["width"], 48);
    assert_eq!(info["height"], 64);
    assert_eq!(info["rotation_deg"], 90);
    assert_eq!(info["frame_count"], 25);
    assert_eq!(info["fps"], 25.0);
    assert_eq!(info["intrinsics"]["fy"], 51.0);
    assert_eq!(info["intrinsics_source"], "user");
    assert_eq!(info["verify"]["decoded_frames"], 25);
    assert_eq!(info["verify"]["error"], Value::Null);

    let out = mocap(&["info", "--json", "--focal", "100", fixture("square-h264.mp4").to_str().unwrap()]);
    let info: Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(info["intrinsics"]["fx"], 100.0);
    assert_eq!(info["intrinsics"]["cx"], 32.0);
    assert_eq!(info["streams"].as_array().unwrap().len(), 2);
}

#[test]
fn info_verify_with_selection_and_scale() {
    let video = fixture("square-ffv1.mkv");
    let args =
        ["info", "--verify", "--frames", "2:20", "--stride", "3", "--scale", "0.5", video.to_str().unwrap()];
    let out = mocap(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("decoded 6 frame(s) at 32x24, frames 2..=17"), "{}", stdout(&out));
}

#[test]
fn verify_on_a_truncated_file_names_the_frame() {
    let out = mocap(&["info", "--verify", fixture("square-truncated.mp4").to_str().unwrap()]);
    assert_fails(&out, 1, "the video ends early");
    let err = stderr(&out);
    let frame: usize = err.split("frame ").nth(1).and_then(|s| s.split(':').next()).unwrap().parse().unwrap();
    // The frames before the damage were decoded and are reported.
    assert!(stdout(&out).contains(&format!("decoded {frame} frame(s)")), "{}", stdout(&out));
}

#[test]
fn missing_file() {
    assert_fails(&mocap(&["info", "no/such/video.mp4"]), 1, "no/such/video.mp4: no such file");
    assert_fails(&mocap(&["no/such/video.mp4"]), 1, "no such file");
}

#[test]
fn not_a_video() {
    assert_fails(
        &mocap(&["info", fixture("not-a-video.mp4").to_str().unwrap()]),
        1,
        "cannot open as a video",
    );
    assert_fails(&mocap(&["info", fixture("audio-only.m4a").to_str().unwrap()]), 1, "no video stream");
    let dir = fixture("");
    assert_fails(&mocap(&["info", dir.to_str().unwrap()]), 1, "is not a file");
}

#[test]
fn bad_flags_are_usage_errors() {
    let video = fixture("square-h264.mp4");
    let video = video.to_str().unwrap();
    for args in [
        vec!["info", "--no-such-flag", video],
        vec!["info", "--focal", "-3", video],
        vec!["info", "--focal", "100", "--intrinsics", "1,1,1,1", video],
        vec!["info", "--intrinsics", "1,2,3", video],
        vec!["info", "--verify", "--frames", "9:3", video],
        vec!["info", "--verify", "--stride", "0", video],
        vec!["info", "--verify", "--size", "0x5", video],
        // Once a panic in FFmpeg's bindings (exit 101), and a NaN result with exit 0.
        vec!["info", "--verify", "--size", "20000x20000", video],
        vec!["info", "--focal", "1e308", video],
        vec!["info", "--intrinsics", "1e308,1e308,10,10", video],
        vec!["frobnicate"],
        vec!["--focal", "100", "info", video],
    ] {
        let out = mocap(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(!stderr(&out).contains("panicked"), "{args:?}");
        assert!(stderr(&out).contains("error"), "{args:?}: {}", stderr(&out));
    }
    assert_fails(&mocap(&["info", "--verify", "--scale", "nan", video]), 2, "scale");
    // Once minutes of thread start-up, or "std::bad_alloc".
    for threads in ["2000", "99999999999", "0"] {
        // clap's own usage error (with its "try --help" lines).
        let run = mocap(&["perceive", video, "--out", "x", "--threads", threads]);
        assert_eq!(run.status.code(), Some(2), "--threads {threads}");
        assert!(stderr(&run).contains("from 1 to 256"), "{}", stderr(&run));
    }
    // Once an abort out of memory; once exit 1 and an empty directory left behind.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scene");
    let o = out.to_str().unwrap();
    assert_fails(&mocap(&["synth", "--out", o, "--frames", "99999999999"]), 2, "would need about");
    assert_fails(&mocap(&["synth", "--out", o, "--size", "63x35", "--video"]), 2, "must be even");
    // Once accepted: scenes at 1e308 and 1e-300 frames a second.
    assert_fails(&mocap(&["synth", "--out", o, "--fps", "1e308"]), 2, "1e308 is not a frame rate");
    assert_fails(&mocap(&["synth", "--out", o, "--fps", "1e-300"]), 2, "is not a frame rate");
    assert!(!out.exists(), "nothing created for a refused synth");
    // Once an abort allocating the energy history for 10¹¹ iterations.
    assert_fails(&mocap(&["fit", o, "--out", o, "--iterations", "99999999999"]), 2, "more than 100000");
    assert_fails(&mocap(&["bench", "fit", "--out", o, "--iterations", "100001"]), 2, "more than 100000");
    // Once a 300-digit number in the message.
    assert_fails(
        &mocap(&["fit", o, "--out", o, "--camera-height", "1e308"]),
        2,
        "--camera-height 1e308 is not",
    );
    // Once an OBJ of vertices 10³⁰⁰ m away.
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
    let obj = dir.path().join("x.obj");
    let body = |betas: &str| {
        let betas = format!("--betas={betas}");
        mocap(&["body", "obj", model.to_str().unwrap(), "--out", obj.to_str().unwrap(), &betas])
    };
    assert_fails(&body("1e308,0"), 2, "within ±10");
    assert!(!obj.exists());
    assert!(body("-10,10").status.success(), "the limit itself is a body");
    assert_fails(&mocap(&["--quiet", "-v", "info", video]), 2, "contradict");
}

#[test]
fn a_frame_range_past_the_end_is_named_as_such() {
    let video = fixture("square-h264.mp4");
    let v = video.to_str().unwrap();
    // Once exit 0 having decoded nothing, and "no frames were written".
    assert_fails(
        &mocap(&["info", "--verify", "--frames", "100:200", v]),
        1,
        "no frame was decoded (the video has 25 frames",
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("obs");
    let run = mocap(&["perceive", v, "--frames", "100:200", "--out", out.to_str().unwrap()]);
    assert_fails(&run, 1, "starts at frame 100, but the video has 25 frames");
}

#[test]
fn a_stopped_perception_leaves_no_temporaries_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("obs");
    let video = fixture("street-40.mp4");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mocap"))
        .args(["--quiet", "perceive", video.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for its partial cache to appear (the default models take seconds per frame batch).
    let partial = dir.path().join(format!(".obs.partial-{}", child.id()));
    let started = std::time::Instant::now();
    while !partial.exists() && started.elapsed().as_secs() < 120 {
        assert!(child.try_wait().unwrap().is_none(), "perceive ended before it could be stopped");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(partial.exists(), "perceive started a partial cache");
    let kill = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(128 + 15), "{}", String::from_utf8_lossy(&output.stderr));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "nothing left: {left:?}");
}

#[test]
fn perception_errors_are_said_once() {
    // Once "X: cannot open as a video: X: cannot open as a video".
    let dir = tempfile::tempdir().unwrap();
    let video = fixture("not-a-video.mp4");
    for args in [
        vec!["perceive", video.to_str().unwrap(), "--out", dir.path().join("obs").to_str().unwrap()],
        vec![video.to_str().unwrap(), "--out", dir.path().join("run").to_str().unwrap()],
    ] {
        let run = mocap(&args);
        assert_eq!(run.status.code(), Some(1), "{args:?}");
        let text = stderr(&run);
        assert_eq!(text.matches("cannot open as a video").count(), 1, "{args:?}: {text}");
        assert_eq!(text.lines().count(), 1, "one line: {text}");
    }
}

#[test]
fn no_arguments_is_a_usage_error() {
    assert_fails(&mocap(&[]), 2, "give a video");
}

#[test]
fn help_and_version_succeed() {
    let out = mocap(&["--help"]);
    assert!(out.status.success());
    for command in ["info", "perceive", "fit", "synth", "demo", "models", "bench"] {
        assert!(stdout(&out).contains(command), "{command} missing from --help");
    }
    assert!(mocap(&["--version"]).status.success());
}

#[test]
fn bad_bench_options_are_usage_errors() {
    assert_fails(&mocap(&["bench", "fit", "--scenes", "moon"]), 2, "the scenes are");
    assert_fails(&mocap(&["bench", "fit", "--variants", "no-colour"]), 2, "no term");
    assert_fails(
        &mocap(&["bench", "fit", "--seeds", "1,2", "--held-out", "2,9"]),
        2,
        "--held-out 2 is also in --seeds",
    );
    assert_fails(&mocap(&["bench", "fit", "--start-scale", "0"]), 2, "not a positive number");
    assert_fails(&mocap(&["bench", "fit", "--start-scale", "NaN"]), 2, "not a positive number");
    assert_fails(&mocap(&["bench", "fit", "--start-scale", "1e300"]), 2, "not a positive number up to 10");
    assert_fails(&mocap(&["bench", "fit", "--outliers", "0.9"]), 2, "--outliers 0.9 is not a share");
    assert_fails(&mocap(&["bench", "fit", "--outliers", "NaN"]), 2, "is not a share");
    assert_fails(&mocap(&["fit", "obs", "--out", "x", "--camera-height", "0.01"]), 2, "not a camera height");
    assert_fails(&mocap(&["bench", "speed", "--scene", "moon"]), 2, "the scenes are");
    assert_fails(&mocap(&["bench", "speed", "--people", "0"]), 2, "at least 2 frames and 1 person");
    assert_fails(&mocap(&["bench", "speed", "--iterations", "100001"]), 2, "more than 100000");
    assert_fails(&mocap(&["bench", "associate", "--scenes", "moon"]), 2, "the scenes are");
    assert_fails(&mocap(&["bench", "associate", "--seeds", "3", "--held-out", "3"]), 2, "also in --seeds");
    assert_fails(&mocap(&["bench", "associate", "--outliers", "0.7"]), 2, "is not a share");
}

#[test]
fn bench_associate_scores_every_scene_and_totals_the_held_out_apart() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let args = [
        "bench",
        "associate",
        "--out",
        out.to_str().unwrap(),
        "--scenes",
        "family",
        "--seeds",
        "1",
        "--held-out",
        "2,3",
        "--frames",
        "40",
    ];
    let run = mocap(&args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let table = stdout(&run);
    // The family's three people, three tracks, no switch on the easy scenes.
    assert!(table.contains("| family | 1 | 3 | 3 | 0 | 0 |"), "{table}");
    assert!(table.contains("| family | held-out total | 6 | 6 | 0 |"), "{table}");
    assert!(!table.contains("| family | total |"), "one seed has no total: {table}");
    let rows: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("association.json")).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 3);
    assert!(rows[0]["metrics"]["in_view"].as_u64().unwrap() > 100);
    assert!(out.join("family-3").join("gt.json").exists());
}

#[test]
fn bench_speed_times_every_part_of_the_fit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("speed");
    let o = out.to_str().unwrap();
    // Enough iterations for energy II (from 30) and the temporal term (from 50) to be timed too.
    let run = mocap(&["bench", "speed", "--out", o, "--frames", "8", "--people", "2", "--iterations", "60"]);
    assert!(run.status.success(), "{}", stderr(&run));
    let table = stdout(&run);
    assert!(
        table.starts_with("family seed 1: 8 frames × 2 people (16 person-frames), 60 iterations, with depth"),
        "{table}"
    );
    for part in ["pose", "backward", "joints", "silhouette", "depth", "contact", "temporal"] {
        assert!(table.contains(&format!("| {part} | ")), "{part} missing:\n{table}");
    }
    assert!(table.contains("s for the iterations"), "{table}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("speed.json")).unwrap()).unwrap();
    assert_eq!(report["person_frames"], 16);
    let parts = report["parts"].as_array().unwrap();
    assert!(parts.iter().all(|p| p["ms_per_iteration"].as_f64().unwrap() > 0.0));
    assert!(report["iterations_s"].as_f64().unwrap() > 0.0);
    // More people than the scene has: said, not fitted.
    let run = mocap(&["bench", "speed", "--out", o, "--frames", "8", "--people", "4", "--iterations", "2"]);
    assert_fails(&run, 1, "tracks 3 people at seed 1; --people 4 asks for more");
}

#[test]
fn the_fit_runs_on_the_device_asked_for_and_says_which() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let run = mocap(&["synth", "--out", scene.to_str().unwrap(), "--frames", "6"]);
    assert!(run.status.success(), "{}", stderr(&run));
    let obs = scene.join("obs");
    let fit = |device: &str, no_driver: bool| {
        let out = dir.path().join(format!("fit-{device}-{no_driver}"));
        let mut command = Command::new(env!("CARGO_BIN_EXE_mocap"));
        command.args(["fit", obs.to_str().unwrap(), "--out", out.to_str().unwrap(), "--iterations", "3"]);
        command.args(["--device", device]);
        if no_driver {
            // A machine without any Vulkan driver.
            command.env("VK_ICD_FILENAMES", dir.path().join("no-driver.json"));
        }
        (command.output().unwrap(), out)
    };
    let device_of = |out: &std::path::Path| {
        let result = mocap::export::CaptureResult::read(&out.join("result.json")).unwrap();
        result.provenance["device"].as_str().unwrap().to_string()
    };
    // gpu: the adapter there is (lavapipe in CI), printed and recorded.
    let (run, out) = fit("gpu", false);
    assert!(run.status.success(), "{}", stderr(&run));
    let device = device_of(&out);
    assert_ne!(device, "cpu");
    assert!(stderr(&run).contains(&format!("on GPU {device}")), "{}", stderr(&run));
    // Nothing from the Vulkan stack that reads as an error (Mesa's device-selection layer on a
    // machine without a display).
    assert!(!stderr(&run).contains("error"), "{}", stderr(&run));
    // cpu, and auto on a machine whose only adapter is software (or none): the CPU.
    let (run, out) = fit("cpu", false);
    assert!(run.status.success(), "{}", stderr(&run));
    assert_eq!(device_of(&out), "cpu");
    assert!(!stderr(&run).contains("on GPU"), "{}", stderr(&run));
    let (run, out) = fit("auto", true);
    assert!(run.status.success(), "{}", stderr(&run));
    assert_eq!(device_of(&out), "cpu");
    // gpu without any adapter: one clear line, nothing written.
    let (run, out) = fit("gpu", true);
    assert_fails(&run, 1, "--device gpu: no GPU adapter found");
    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none(), "{}", out.display());
    let (run, _) = fit("tpu", false);
    assert_eq!(run.status.code(), Some(2));
    assert!(stderr(&run).contains("invalid value 'tpu' for '--device"), "{}", stderr(&run));
}

#[test]
fn a_video_with_nobody_in_it_runs_the_default_models_and_says_so() {
    // No --models: the built-in manifest. The square clip has no people: a capture of nobody, an
    // empty but valid result and a plain message, not a failure deep in the fit.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let video = fixture("square-h264.mp4");
    let run = mocap(&[video.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(stderr(&run).contains("nobody found"), "{}", stderr(&run));
    assert!(stdout(&run).contains("(0 people)"), "{}", stdout(&run));
    let result = mocap::export::CaptureResult::read(&out.join("result.json")).expect("a valid result");
    assert!(result.people.is_empty());
    assert!(result.provenance["people"].as_str().unwrap().contains("no person"));
    assert!(out.join("obs/meta.json").is_file(), "the observations are kept");
    // The exports of nobody: the camera in motion.glb and the top view, no overlay to draw.
    assert!(out.join("motion.glb").is_file() && out.join("topview.png").is_file());
    assert!(!out.join("overlay.mp4").exists());
}

#[test]
fn quiet_info_still_prints_the_report() {
    let out = mocap(&["--quiet", "info", "--verify", fixture("square-h264.mp4").to_str().unwrap()]);
    assert!(out.status.success());
    assert!(stderr(&out).is_empty(), "{}", stderr(&out));
    assert!(stdout(&out).contains("verified   decoded 25 frame(s)"));
}

fn synthetic_model_file(dir: &Path) -> PathBuf {
    let path = dir.join("synthetic.npz");
    mocap::body::synthetic::synthetic_smpl().write_npz(&path, mocap::body::NpzPrecision::F32, true).unwrap();
    path
}

#[test]
fn body_info_validates_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let model = synthetic_model_file(dir.path());
    let out = mocap(&["body", "info", model.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("6890 vertices, 13776 triangles"), "{text}");
    assert!(text.contains("207 pose correctives"), "{text}");
    assert!(text.contains("valid       yes"), "{text}");
    let out = mocap(&["body", "info", "--json", model.to_str().unwrap()]);
    let info: Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(info["vertices"], 6890);
    assert_eq!(info["betas"], 10);

    std::fs::write(dir.path().join("broken.npz"), b"PK\x03\x04 not really").unwrap();
    assert_fails(&mocap(&["body", "info", dir.path().join("broken.npz").to_str().unwrap()]), 1, "broken.npz");
    assert_fails(&mocap(&["body", "info", "nope.npz"]), 1, "no such file");
}

#[test]
fn body_obj_writes_a_posed_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let model = synthetic_model_file(dir.path());
    let obj = dir.path().join("walk.obj");
    let args = [
        "body",
        "obj",
        model.to_str().unwrap(),
        "--out",
        obj.to_str().unwrap(),
        "--pose",
        "walk",
        "--betas",
        "1,-0.5",
    ];
    let out = mocap(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(&obj).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 6890);
    assert_eq!(text.lines().filter(|l| l.starts_with("f ")).count(), 13776);
    let m = model.to_str().unwrap();
    let o = obj.to_str().unwrap();
    assert_fails(&mocap(&["body", "obj", m, "--out", o, "--pose", "dance"]), 2, "unknown pose");
    assert_fails(&mocap(&["body", "obj", m, "--out", o, "--preset", "adult"]), 2, "no preset");
    assert_fails(&mocap(&["body", "obj", m, "--out", o, "--betas", "1,2,3,4,5,6,7,8,9,10,1"]), 2, "11 betas");
    assert_fails(&mocap(&["body", "obj", m, "--out", "/no/such/dir/x.obj"]), 1, "cannot write");
}

#[test]
fn synth_writes_a_scene_and_rejects_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scene");
    let o = out.to_str().unwrap();
    let run = mocap(&[
        "synth", "--out", o, "--scene", "static", "--frames", "5", "--size", "320x180", "--seed", "3",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(stderr(&run).contains("3 people"), "{}", stderr(&run));
    assert!(out.join("obs/meta.json").is_file() && out.join("gt.json").is_file());
    assert!(!out.join("video.mp4").exists());
    assert_fails(&mocap(&["synth", "--out", o, "--scene", "party"]), 2, "unknown scene");
    assert_fails(&mocap(&["synth", "--out", o, "--noise", "-1"]), 2, "noise");
    assert_fails(
        &mocap(&["synth", "--out", o, "--outliers", "0.7"]),
        2,
        "outliers must be a share in [0, 0.5]",
    );
    // Heavy-tailed keypoints are recorded with the scene.
    let heavy =
        mocap(&["synth", "-q", "--out", o, "--frames", "2", "--size", "320x180", "--outliers", "0.1"]);
    assert!(heavy.status.success(), "{}", stderr(&heavy));
    let truth: Value = serde_json::from_slice(&std::fs::read(out.join("gt.json")).unwrap()).unwrap();
    assert_eq!(truth["outliers"], 0.1);
    let meta: Value = serde_json::from_slice(&std::fs::read(out.join("obs/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["synthetic"]["outliers"], 0.1);
    // --hard draws the picture's size from the seed unless --size says, and 5 % outliers unless
    // --outliers does.
    let (w, h) = mocap::synth::View::drawn_size(4);
    let hard =
        mocap(&["synth", "-q", "--out", o, "--frames", "2", "--scene", "captured", "--hard", "--seed", "4"]);
    assert!(hard.status.success(), "{}", stderr(&hard));
    let truth: Value = serde_json::from_slice(&std::fs::read(out.join("gt.json")).unwrap()).unwrap();
    assert_eq!(
        (truth["hard"].clone(), truth["outliers"].clone()),
        (Value::Bool(true), serde_json::json!(0.05))
    );
    assert_eq!((truth["width"].as_u64(), truth["height"].as_u64()), (Some(u64::from(w)), Some(u64::from(h))));
    let sized = mocap(&[
        "synth",
        "-q",
        "--out",
        o,
        "--frames",
        "2",
        "--hard",
        "--size",
        "320x180",
        "--outliers",
        "0",
    ]);
    assert!(sized.status.success(), "{}", stderr(&sized));
    let truth: Value = serde_json::from_slice(&std::fs::read(out.join("gt.json")).unwrap()).unwrap();
    assert_eq!((truth["width"].as_u64(), truth["outliers"].as_f64()), (Some(320), Some(0.0)));
    assert_fails(&mocap(&["synth", "--out", o, "--frames", "0"]), 2, "frame");
    assert_fails(
        &mocap(&["synth", "--out", o, "--body-model", "missing.npz"]),
        1,
        "missing.npz: no such file",
    );
}

#[test]
fn a_synth_that_cannot_write_its_truth_leaves_the_previous_scene_whole() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let s = scene.to_str().unwrap();
    let synth =
        |seed: &str| mocap(&["synth", "-q", "--out", s, "--seed", seed, "--frames", "2", "--size", "64x48"]);
    assert!(synth("1").status.success());
    // gt.json cannot be replaced (a directory stands there): once obs/ of seed 2 was already
    // published beside the old truth when this was found.
    std::fs::remove_file(scene.join("gt.json")).unwrap();
    std::fs::create_dir(scene.join("gt.json")).unwrap();
    assert_fails(&synth("2"), 1, "gt.json: cannot write");
    let meta: Value = serde_json::from_slice(&std::fs::read(scene.join("obs/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["synthetic"]["seed"], 1, "obs/ is still the first scene's");
    assert_eq!(file_names(&scene), ["gt.json", "obs"], "no staging left");
}

#[test]
fn demo_runs_on_a_fresh_checkout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let run = mocap(&["demo", "--out", out.to_str().unwrap(), "--frames", "12"]);
    assert!(run.status.success(), "{}", stderr(&run));
    let text = stdout(&run);
    assert!(text.contains("demo video") && text.contains("640x360") && text.contains("12 frames"), "{text}");
    assert!(text.contains("observations"), "{text}");
    // Where the full fit ran, as its provenance has it (auto: the CPU on a machine without a GPU).
    let result = mocap::export::CaptureResult::read(&out.join("full/result.json")).unwrap();
    let device = result.provenance["device"].as_str().unwrap();
    assert!(text.contains(&format!("s on {device}\n")), "{text}");
    assert!(out.join("video.mp4").is_file());
    // The full fit's exports, the overlay on the demo's own video among them.
    for file in [
        "result.json",
        "scene.ply",
        "motion.glb",
        "person_0.bvh",
        "capture.npz",
        "topview.png",
        "overlay.mp4",
    ] {
        assert!(out.join("full").join(file).is_file(), "demo/full/{file}: {text}");
    }
}

#[test]
fn baseline_fit_and_eval_on_a_synthetic_scene() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let s = scene.to_str().unwrap();
    assert!(mocap(&["synth", "-q", "--out", s, "--frames", "20", "--size", "320x180"]).status.success());
    let obs = scene.join("obs");
    let out = dir.path().join("fit");
    let run = mocap(&["fit", obs.to_str().unwrap(), "--out", out.to_str().unwrap(), "--baseline"]);
    assert!(run.status.success(), "{}", stderr(&run));
    let result = out.join("result.json");
    let eval =
        mocap(&["eval", result.to_str().unwrap(), "--gt", scene.join("gt.json").to_str().unwrap(), "--json"]);
    assert!(eval.status.success(), "{}", stderr(&eval));
    let metrics: Value = serde_json::from_str(&stdout(&eval)).unwrap();
    assert_eq!(metrics["people"].as_array().unwrap().len(), 3);
    assert!(metrics["mrpe_mm"].as_f64().unwrap() > 0.0);
    assert_fails(&mocap(&["eval", "nope.json", "--gt", "gt.json"]), 1, "no such file");
    // Once "cannot write" for a truth of random bytes, and "invalid synthetic scene option" for one
    // that does not parse.
    let noise = dir.path().join("noise.json");
    std::fs::write(&noise, [0xffu8, 0x00, 0x93, 0x42, 0x17]).unwrap();
    assert_fails(
        &mocap(&["eval", result.to_str().unwrap(), "--gt", noise.to_str().unwrap()]),
        1,
        "not a synthetic scene's truth",
    );
    std::fs::write(&noise, "{\"scene\": 3}").unwrap();
    let run = mocap(&["eval", result.to_str().unwrap(), "--gt", noise.to_str().unwrap()]);
    assert_fails(&run, 1, "not a synthetic scene's truth");
    assert!(!stderr(&run).contains("option"), "{}", stderr(&run));
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"format\": \"mocap-result\"}").unwrap();
    assert_fails(
        &mocap(&["eval", bad.to_str().unwrap(), "--gt", scene.join("gt.json").to_str().unwrap()]),
        1,
        "not a mocap result",
    );
    // Accepted silently once: a truth of another version, a truth shorter than the result, a joint
    // at 1e308 m (MPJPE inf).
    let gt: Value = serde_json::from_slice(&std::fs::read(scene.join("gt.json")).unwrap()).unwrap();
    let other = dir.path().join("other-gt.json");
    let mut newer = gt.clone();
    newer["version"] = serde_json::json!(2);
    std::fs::write(&other, newer.to_string()).unwrap();
    assert_fails(
        &mocap(&["eval", result.to_str().unwrap(), "--gt", other.to_str().unwrap()]),
        1,
        "version 2",
    );
    let mut shorter = gt.clone();
    shorter["frames"].as_array_mut().unwrap().truncate(5);
    std::fs::write(&other, shorter.to_string()).unwrap();
    assert_fails(
        &mocap(&["eval", result.to_str().unwrap(), "--gt", other.to_str().unwrap()]),
        1,
        "not this scene's result",
    );
    let mut far: Value = serde_json::from_slice(&std::fs::read(&result).unwrap()).unwrap();
    far["people"][0]["joints"][0][0][0] = serde_json::json!(1e308);
    let far_path = dir.path().join("far.json");
    std::fs::write(&far_path, far.to_string()).unwrap();
    assert_fails(
        &mocap(&["eval", far_path.to_str().unwrap(), "--gt", scene.join("gt.json").to_str().unwrap()]),
        1,
        "positions beyond",
    );
    assert_fails(
        &mocap(&["fit", "no-such-cache", "--out", out.to_str().unwrap(), "--baseline"]),
        1,
        "no-such-cache",
    );
}

/// The real models and the basketball frame are in the repository (models/default/, which
/// models/real-models.toml names; tests/fixtures/media/). This test once returned early, passing,
/// whenever ../shared/models was absent.
#[test]
fn models_check_and_perceive_run_the_real_models() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let manifest = root.join("models/real-models.toml");
    let m = manifest.to_str().unwrap();
    let out = mocap(&["models", "check", m]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("movenet-multipose ok"), "{}", stdout(&out));
    assert_fails(&mocap(&["models", "check", m, "--ort-lib", "/no/such/libonnxruntime.so"]), 1, "setup.sh");

    let frame = common::fixture("media/basketball1.png");
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip.mkv");
    let made = Command::new("ffmpeg")
        .args(["-v", "error", "-loop", "1", "-i"])
        .arg(frame)
        .args(["-t", "0.2", "-r", "10", "-c:v", "ffv1"])
        .arg(&clip)
        .status()
        .unwrap();
    assert!(made.success());
    let obs = dir.path().join("obs");
    let run = mocap(&["perceive", clip.to_str().unwrap(), "--models", m, "--out", obs.to_str().unwrap()]);
    assert!(run.status.success(), "{}", stderr(&run));
    let cache = mocap::observe::read_cache(&obs).unwrap();
    assert_eq!(cache.meta.num_frames, 2);
    assert!(cache.detections.iter().all(|f| !f.poses.is_empty()));
    assert!(cache.meta.models.pose2d.as_ref().unwrap().sha256.is_some());

    // All stages: these models have no body regressor, so the capture says so before perceiving
    // (it once ran all of perception first, then failed at the fit).
    let out = dir.path().join("capture");
    let run = mocap(&[clip.to_str().unwrap(), "--models", m, "--out", out.to_str().unwrap(), "-q"]);
    assert_fails(&run, 1, "names no [regressor] model");
    assert!(!out.join("obs").exists());
}

/// A one-model manifest of the tiny synthetic graphs in models/test/.
fn test_manifest(dir: &Path, text: &str) -> PathBuf {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/test");
    let path = dir.join("models.toml");
    std::fs::write(&path, text.replace('@', &models.display().to_string())).unwrap();
    path
}

#[test]
fn capture_runs_all_of_perception_before_finding_the_manifest_has_no_body_source() {
    let dir = tempfile::tempdir().unwrap();
    let video = fixture("square-h264.mp4");
    // No [pose2d] and no [regressor]: it once perceived every frame, then wrote an empty result
    // ("the pose model saw no person") and exited 0.
    let depth_only = "[depth]\nfamily = \"inverse-depth\"\nfile = \"@/depth_mean_nchw.onnx\"\n\
                      [depth.input]\nsize = [32, 32]\nresize = \"letterbox\"\nscale = 1.0\n";
    let out = dir.path().join("capture");
    let capture = |manifest: &str| {
        let manifest = test_manifest(dir.path(), manifest);
        mocap(&[
            video.to_str().unwrap(),
            "--models",
            manifest.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
    };
    assert_fails(&capture(depth_only), 1, "names no [pose2d] model");
    assert!(!out.join("obs").exists(), "perception ran");
    assert!(!out.join("result.json").exists());

    // 2D poses but no body regressor: it once perceived every frame, then failed at the fit.
    let pose_only = "[pose2d]\nfamily = \"yolo-pose\"\nfile = \"@/yolo_pose.onnx\"\n\
                     min_score = 0.25\niou = 0.5\n[pose2d.input]\nsize = [64, 64]\npad = 114\n";
    assert_fails(&capture(pose_only), 1, "names no [regressor] model");
    assert!(!out.join("obs").exists(), "perception ran");
    // `mocap perceive` still runs such a manifest: the observations are useful on their own.
    let manifest = test_manifest(dir.path(), pose_only);
    let obs = dir.path().join("obs");
    let run = mocap(&[
        "perceive",
        video.to_str().unwrap(),
        "--models",
        manifest.to_str().unwrap(),
        "--out",
        obs.to_str().unwrap(),
        "-q",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
}

#[test]
fn a_malformed_manifest_names_the_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dir.path().join("models.toml");
    let text = "[pose2d]\nfamily = \"movenet-multipose\"\nfile = \"x.onnx\"\nfrobnicate = 3\n[pose2d.input]\nsize = [256, 192]\n";
    std::fs::write(&manifest, text).unwrap();
    let out = mocap(&["models", "check", manifest.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("frobnicate") && err.contains(":4"), "{err}");
    assert!(!err.contains("panicked"));
    // An empty size was once "is required".
    let text = "[pose2d]\nfamily = \"movenet-multipose\"\nfile = \"x.onnx\"\n[pose2d.input]\nsize = [0, 0]\n";
    std::fs::write(&manifest, text).unwrap();
    let out = mocap(&["models", "check", manifest.to_str().unwrap()]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("[0, 0] is empty") && err.contains(":5"), "{err}");
}

#[test]
fn bench_fit_prints_one_row_per_fit_and_keeps_every_metric() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let args = [
        "bench",
        "fit",
        "--out",
        out.to_str().unwrap(),
        "--scenes",
        "family",
        "--seeds",
        "1,2",
        "--frames",
        "6",
        "--iterations",
        "3",
        "--variants",
        "baseline,no-depth+silhouette,no-depth-model",
    ];
    let run = mocap(&args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let table = stdout(&run);
    // Two seeds × three variants, then a mean row per variant.
    assert_eq!(table.lines().filter(|l| l.starts_with("| family | ")).count(), 9, "{table}");
    assert!(table.contains("| family | mean | no-depth+silhouette |"), "{table}");
    assert!(table.contains("| family | mean | no-depth-model |"), "{table}");
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 6);
    assert!(rows[1]["metrics"]["mrpe_mm"].as_f64().unwrap() > 0.0);
}

#[test]
fn fit_takes_its_shape_start_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    assert!(mocap(&["synth", "--out", scene.to_str().unwrap(), "--frames", "4"]).status.success());
    let obs = scene.join("obs");
    for (choice, used) in [("ignore", false), ("use", true)] {
        let out = dir.path().join(choice);
        let run = mocap(&[
            "fit",
            obs.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--iterations",
            "2",
            "--regressor-betas",
            choice,
        ]);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let result: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
        assert_eq!(result["provenance"]["regressor_betas_used"], Value::Bool(used));
        assert!(out.join("scene.ply").exists());
    }
    // The 2D term's loss: the reference's square unless --robust-2d.
    for (flag, loss) in [(None, "squared"), (Some("--robust-2d"), "Geman-McClure")] {
        let out = dir.path().join(format!("loss-{loss}"));
        let mut args =
            vec!["fit", obs.to_str().unwrap(), "--out", out.to_str().unwrap(), "--iterations", "2"];
        args.extend(flag);
        let run = mocap(&args);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let result: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
        let named = result["provenance"]["joints_loss"].as_str().unwrap();
        assert!(named.starts_with(loss), "{named}");
    }
    let bad = mocap(&["fit", obs.to_str().unwrap(), "--out", "x", "--regressor-betas", "maybe"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("possible values: auto, use, ignore"));
}

#[test]
fn the_scene_clouds_floor_is_refused_without_depth() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let made = mocap(&["synth", "-q", "--out", scene.to_str().unwrap(), "--frames", "4", "--no-depth"]);
    assert!(made.status.success(), "{}", stderr(&made));
    let out = dir.path().join("fit");
    let obs = scene.join("obs");
    let args = ["fit", obs.to_str().unwrap(), "--out", out.to_str().unwrap(), "--iterations", "2"];
    let run = mocap(&[&args[..], &["--floor-from", "scene"]].concat());
    assert_eq!(run.status.code(), Some(1), "{}", stderr(&run));
    let message = stderr(&run);
    assert_eq!(message.lines().count(), 1, "{message}");
    assert!(message.contains("the floor from the scene cloud needs depth"), "{message}");
    assert!(!out.join("result.json").exists());
    let run = mocap(&[&args[..], &["--floor-from", "people"]].concat());
    assert!(run.status.success(), "{}", stderr(&run));
    // `mocap VIDEO` with the default models (no depth model) refuses it before perception.
    let video = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/video/street-crossing.mp4");
    let out = dir.path().join("capture");
    let run = mocap(&[video.to_str().unwrap(), "--out", out.to_str().unwrap(), "--floor-from", "scene"]);
    assert_eq!(run.status.code(), Some(1), "{}", stderr(&run));
    assert!(stderr(&run).contains("--floor-from scene needs a depth model"), "{}", stderr(&run));
    assert!(!out.exists());
}

/// An 8-frame synthetic scene at 320×180 in `dir` (obs/ and gt.json).
fn small_scene(dir: &Path) {
    let run = mocap(&["synth", "-q", "--out", dir.to_str().unwrap(), "--frames", "8", "--size", "320x180"]);
    assert!(run.status.success(), "{}", stderr(&run));
}

#[test]
fn an_unwritable_output_fails_before_the_optimisation() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    small_scene(&scene);
    // /proc refuses new directories even to root. The energy log is written during the fit: a
    // fit that ran before failing would have left it.
    let log = dir.path().join("energies.csv");
    let obs = scene.join("obs");
    let run =
        mocap(&["fit", obs.to_str().unwrap(), "--out", "/proc/mocap-out", "--log", log.to_str().unwrap()]);
    assert_fails(&run, 1, "/proc/mocap-out");
    assert!(!log.exists(), "nothing was fitted");
    let run = mocap(&[
        "fit",
        obs.to_str().unwrap(),
        "--out",
        dir.path().join("fit").to_str().unwrap(),
        "--log",
        "/proc/x.csv",
    ]);
    assert_fails(&run, 1, "energy log");
    assert!(!dir.path().join("fit/result.json").exists());
}

/// Makes `dir` refuse new entries, even to root: immutable (chattr +i) where the file system
/// allows it, else without write permission. Undone by [`make_writable`].
fn make_read_only(dir: &Path) {
    let immutable = Command::new("chattr").arg("+i").arg(dir).status().is_ok_and(|s| s.success());
    if !immutable {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o555)).unwrap();
    }
}

fn make_writable(dir: &Path) {
    let _ = Command::new("chattr").arg("-i").arg(dir).status();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755)).unwrap();
}

#[test]
fn a_read_only_output_is_named_as_asked_not_by_its_temporary_name() {
    let dir = tempfile::tempdir().unwrap();
    let locked = dir.path().join("locked");
    std::fs::create_dir(&locked).unwrap();
    make_read_only(&locked);
    let video = fixture("square-h264.mp4");
    let obs = locked.join("obs");
    let run = mocap(&["-q", "perceive", video.to_str().unwrap(), "--out", obs.to_str().unwrap()]);
    let scene = locked.join("scene");
    let synth = mocap(&["synth", "-q", "--out", scene.to_str().unwrap(), "--frames", "2"]);
    make_writable(&locked);
    assert_fails(&run, 1, &format!("{}: cannot write", obs.display()));
    assert_fails(&synth, 1, &format!("{}: cannot write", scene.display()));
}

#[test]
fn a_fit_replaces_an_earlier_runs_outputs_as_a_set_and_clears_what_killed_runs_left() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    small_scene(&scene);
    let out = dir.path().join("fit");
    // What an earlier run with more people and a video left, and what a killed one left.
    std::fs::create_dir_all(&out).unwrap();
    for stale in ["person_7.bvh", "overlay.mp4", ".scene.ply.4194304.partial"] {
        std::fs::write(out.join(stale), b"old").unwrap();
    }
    std::fs::create_dir(out.join(".mocap-staging.4194304")).unwrap();
    let obs = scene.join("obs");
    let run = mocap(&["fit", obs.to_str().unwrap(), "--out", out.to_str().unwrap(), "--iterations", "3"]);
    assert!(run.status.success(), "{}", stderr(&run));
    let files = file_names(&out);
    let expected = [
        "capture.npz",
        "motion.glb",
        "person_0.bvh",
        "person_1.bvh",
        "person_2.bvh",
        "result.json",
        "scene.ply",
        "topview.png",
    ];
    assert_eq!(files, expected.map(String::from).to_vec());
}

#[test]
fn a_directory_holding_someone_elses_files_is_refused_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    small_scene(&scene);
    let theirs = dir.path().join("theirs");
    std::fs::create_dir(&theirs).unwrap();
    // Once replaced by the fit's own result.json.
    std::fs::write(theirs.join("result.json"), br#"{"thesis": "results"}"#).unwrap();
    let t = theirs.to_str().unwrap();
    let obs = scene.join("obs");
    let o = obs.to_str().unwrap();
    for args in [
        vec!["fit", o, "--out", t, "--iterations", "2"],
        vec!["synth", "--out", t, "--frames", "4"],
        vec!["demo", "--out", t, "--frames", "4"],
        vec!["bench", "fit", "--out", t, "--frames", "4"],
    ] {
        assert_fails(&mocap(&args), 1, "which mocap did not write");
        assert_eq!(
            std::fs::read(theirs.join("result.json")).unwrap(),
            br#"{"thesis": "results"}"#,
            "{args:?}"
        );
    }
    let forced = mocap(&["--force", "fit", o, "--out", t, "--iterations", "2"]);
    assert!(forced.status.success(), "{}", stderr(&forced));
    // A second fit into its own outputs needs no --force.
    let again = mocap(&["fit", o, "--out", t, "--iterations", "2"]);
    assert!(again.status.success(), "{}", stderr(&again));
}

#[test]
fn export_names_unknown_formats_and_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("result.json");
    assert_fails(&mocap(&["export", missing.to_str().unwrap()]), 1, "no such file");
    std::fs::write(&missing, "{}").unwrap();
    assert_fails(
        &mocap(&["export", missing.to_str().unwrap(), "--to", "npz,fbx"]),
        2,
        "unknown export format",
    );
    assert_fails(&mocap(&["export", missing.to_str().unwrap()]), 1, "not a mocap result");
}

#[test]
fn export_writes_every_format_from_a_fit_and_refuses_a_foreign_video_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let s = scene.to_str().unwrap();
    assert!(
        mocap(&["synth", "-q", "--out", s, "--frames", "12", "--size", "320x180", "--video"])
            .status
            .success()
    );
    let fit = dir.path().join("fit");
    let run = mocap(&[
        "fit",
        scene.join("obs").to_str().unwrap(),
        "--out",
        fit.to_str().unwrap(),
        "--iterations",
        "5",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let result = fit.join("result.json");
    let result = result.to_str().unwrap();
    let out = dir.path().join("exports");
    let o = out.to_str().unwrap();
    let foreign = fixture("square-h264.mp4");
    let refused =
        mocap(&["export", result, "--to", "glb,overlay", "--video", foreign.to_str().unwrap(), "--out", o]);
    assert_fails(&refused, 1, "not the video of this result");
    assert!(!out.exists(), "nothing written when the video is wrong");
    assert_fails(&mocap(&["export", result, "--to", "overlay", "--out", o]), 1, "pass --video");
    let video = scene.join("video.mp4");
    let all = "glb,bvh,npz,topview,overlay";
    let run = mocap(&["export", result, "--to", all, "--video", video.to_str().unwrap(), "--out", o]);
    assert!(run.status.success(), "{}", stderr(&run));
    let files = file_names(&out);
    let people = mocap::export::CaptureResult::read(&fit.join("result.json")).unwrap().people.len();
    assert_eq!(files.len(), 4 + people, "{files:?}");
    for file in ["capture.npz", "motion.glb", "overlay.mp4", "person_0.bvh", "topview.png"] {
        assert!(files.contains(&file.to_string()), "{file} in {files:?}");
    }
}

/// `--disable`'s help once listed ten terms by hand while the fit had twelve.
#[test]
fn fit_help_lists_every_term_of_the_registry() {
    let out = mocap(&["fit", "--help"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let help = stdout(&out);
    let disable = &help[help.find("--disable").expect("--disable in the help")..];
    let disable = &disable[..disable.find("--regressor-betas").expect("the next flag")];
    for name in mocap::fit::energy::names() {
        assert!(disable.contains(name), "--disable's help lacks {name}: {disable}");
    }
}
