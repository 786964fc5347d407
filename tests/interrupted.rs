//! Runs killed part-way (SIGKILL: no handler runs, as when the machine loses power or the OOM
//! killer steps in): the previous outputs stay whole, nothing of the killed run is taken for a
//! result, and running again gives what an uninterrupted run gives.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::file_names;
use serde_json::Value;

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("the mocap binary runs")
}

fn succeeds(args: &[&str]) {
    let run = mocap(args);
    assert!(run.status.success(), "mocap {args:?}: {}", String::from_utf8_lossy(&run.stderr));
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).stderr(Stdio::null()).spawn().unwrap()
}

/// Waits until `ready` holds (the child still running), then kills the child with SIGKILL.
fn kill_when(mut child: Child, what: &str, ready: impl Fn(u32) -> bool) {
    let started = Instant::now();
    while !ready(child.id()) {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before {what}");
        assert!(started.elapsed() < Duration::from_secs(300), "{what} never came");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run was killed, not finished");
}

fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// result.json without what differs between identical runs (how long each part took).
fn result_without_timings(dir: &Path) -> Value {
    let mut result = json(&dir.join("result.json"));
    result.as_object_mut().unwrap().remove("timings");
    result
}

/// The seed a scene's observations and truth were made with.
fn seeds(scene: &Path) -> (u64, u64) {
    let meta = json(&scene.join("obs/meta.json"));
    let truth = json(&scene.join("gt.json"));
    (meta["synthetic"]["seed"].as_u64().unwrap(), truth["seed"].as_u64().unwrap())
}

#[test]
fn a_killed_synth_leaves_the_previous_scene_whole() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let s = scene.to_str().unwrap();
    fn synth<'a>(s: &'a str, seed: &'a str, frames: &'a str) -> [&'a str; 8] {
        ["synth", "-q", "--out", s, "--seed", seed, "--frames", frames]
    }
    succeeds(&synth(s, "1", "4"));
    let before = file_names(&scene);
    // Killed while it writes: its staging directory exists, its obs/ holds some frames' masks.
    let child = spawn(&synth(s, "2", "400"));
    kill_when(child, "the scene's first frames", |pid| {
        let masks = scene.join(format!(".mocap-staging.{pid}/.obs.partial-{pid}/masks.npy"));
        std::fs::metadata(masks).is_ok_and(|m| m.len() > 4096)
    });
    assert_eq!(seeds(&scene), (1, 1), "obs/ and gt.json are the first scene's, together");
    // The killed run's staging is still there; the next run removes it.
    assert_eq!(file_names(&scene).len(), before.len() + 1);
    succeeds(&synth(s, "3", "4"));
    assert_eq!(seeds(&scene), (3, 3));
    assert_eq!(file_names(&scene), before, "nothing of the killed run is left");
}

#[test]
fn a_killed_fit_run_again_gives_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    succeeds(&["synth", "-q", "--out", scene.to_str().unwrap(), "--frames", "12", "--size", "320x180"]);
    let obs = scene.join("obs");
    let fit = |out: &PathBuf| -> Vec<String> {
        ["fit", obs.to_str().unwrap(), "--out", out.to_str().unwrap(), "--iterations", "80", "-q"]
            .map(String::from)
            .to_vec()
    };
    fn args(v: &[String]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }

    let whole = dir.path().join("whole");
    let started = Instant::now();
    succeeds(&args(&fit(&whole)));
    let wall = started.elapsed();
    let expected = result_without_timings(&whole);

    // Killed in the middle of the optimisation: nothing is written yet.
    let out = dir.path().join("out");
    let halfway = Instant::now();
    kill_when(spawn(&args(&fit(&out))), "half of the fit", |_| halfway.elapsed() > wall / 2);
    assert!(!out.join("result.json").exists(), "a killed fit publishes nothing");
    succeeds(&args(&fit(&out)));
    assert_eq!(result_without_timings(&out), expected, "the rerun gives the uninterrupted result");
    let outputs = file_names(&out);

    // Killed while it writes its outputs (its staging directory exists): the previous run's set
    // stays whole, and the next run gives the same result again and clears the staging.
    kill_when(spawn(&args(&fit(&out))), "the outputs' staging", |pid| {
        out.join(format!(".mocap-staging.{pid}")).exists()
    });
    assert_eq!(result_without_timings(&out), expected);
    for name in &outputs {
        assert!(out.join(name).is_file(), "{name} of the previous run is still there");
    }
    succeeds(&args(&fit(&out)));
    assert_eq!(result_without_timings(&out), expected);
    assert_eq!(file_names(&out), outputs, "nothing of the killed runs is left");
}
