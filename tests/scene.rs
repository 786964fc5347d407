//! The scene cloud of a synthetic video: with exact observations and the true per-frame depth
//! ranges, its floor is the room's floor, nothing lies under it, and it survives a PLY round trip.

use std::path::Path;
use std::time::Instant;

use glam::DVec3;
use mocap::body::BodyModel;
use mocap::export::ply::{height_colors, read_ply, write_ply};
use mocap::fit::scene::{Background, SceneCloud, SceneConfig};
use mocap::observe::{Observations, read_cache};
use mocap::synth::{SynthConfig, Truth, synthesize};
use mocap::video::Intrinsics;

fn model() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

/// A family scene at 640 × 360 with 160 × 90 depth and mask grids.
fn family(dir: &Path, noise: f64, frames: usize) -> (Observations, Truth) {
    let config =
        SynthConfig { frames, noise, width: 640, height: 360, working_scale: 0.25, ..SynthConfig::default() };
    synthesize(dir, &config, &model()).unwrap();
    (read_cache(&dir.join("obs")).unwrap(), Truth::read(&dir.join("gt.json")).unwrap())
}

/// The depth grid's camera and the true ranges.
fn camera_and_ranges(obs: &Observations, truth: &Truth) -> (Intrinsics, Vec<(f64, f64)>) {
    let (_, hd, wd) = obs.depth.as_ref().unwrap().dim();
    let k = truth.intrinsics.scaled(wd as f64 / f64::from(truth.width), hd as f64 / f64::from(truth.height));
    (k, truth.frames.iter().map(|f| (f.z_near, f.z_far)).collect())
}

#[test]
fn the_floor_of_a_synthetic_room_is_its_true_floor() {
    let dir = tempfile::tempdir().unwrap();
    let (obs, truth) = family(dir.path(), 0.0, 40);
    let (k, ranges) = camera_and_ranges(&obs, &truth);
    let cloud = SceneCloud::build(&obs, &ranges, &k, &SceneConfig::default()).unwrap();
    let floor = cloud.floor_plane().expect("a floor");
    let up = DVec3::from_array(truth.floor.normal);
    let angle = floor.normal.angle_between(up).to_degrees();
    assert!(angle < 2.0, "floor normal {} vs {up}: {angle:.2}°", floor.normal);
    assert!(
        (floor.offset - truth.floor.offset).abs() < 0.03,
        "floor offset {} vs {}",
        floor.offset,
        truth.floor.offset
    );
    // Nothing under the floor: no flying pixels between the furniture and the walls sink into it.
    let lowest = cloud.points.iter().map(|p| up.dot(*p) + truth.floor.offset).fold(f64::INFINITY, f64::min);
    assert!(lowest > -0.03, "a point {lowest:.3} m under the floor");
    assert!(cloud.len() > cloud.width * cloud.height / 2, "{} points", cloud.len());
    println!(
        "floor: {angle:.3}° off, offset {:+.4} m off; lowest point {lowest:+.3} m; {} points of {} pixels",
        floor.offset - truth.floor.offset,
        cloud.len(),
        cloud.width * cloud.height
    );

    let path = dir.path().join("scene.ply");
    let colors = height_colors(&cloud.points, cloud.gravity());
    write_ply(&path, &cloud.points, Some(&colors)).unwrap();
    let back = read_ply(&path).unwrap();
    assert_eq!((back.points.len(), back.colors.map(|c| c.len())), (cloud.len(), Some(cloud.len())));
}

/// Build times on the reference size: 300 frames of a 160 × 90 grid.
#[test]
#[ignore = "a timing, not a check: cargo test --release --test scene -- --ignored --nocapture"]
fn build_time_300_frames_of_160_by_90() {
    let dir = tempfile::tempdir().unwrap();
    let (obs, truth) = family(dir.path(), 1.0, 300);
    let (k, ranges) = camera_and_ranges(&obs, &truth);
    let config = SceneConfig::default();
    let started = Instant::now();
    let background = Background::from_observations(&obs, &config).unwrap();
    let background_s = started.elapsed().as_secs_f64();
    // The fastest of 20 rebuilds: the least disturbed by whatever else the machine runs.
    let mut build_s = f64::INFINITY;
    let mut cloud = None;
    for _ in 0..20 {
        let started = Instant::now();
        cloud = Some(SceneCloud::from_background(&background, &ranges, &k, &config));
        build_s = build_s.min(started.elapsed().as_secs_f64());
    }
    let started = Instant::now();
    let full = SceneCloud::build(&obs, &ranges, &k, &config).unwrap();
    let full_s = started.elapsed().as_secs_f64();
    let cloud = cloud.unwrap();
    let started = Instant::now();
    let queries = 900u32;
    for i in 0..queries {
        let p = cloud.points[(i as usize * 7919) % cloud.len()] + DVec3::new(0.0, -0.1, 0.0);
        std::hint::black_box(cloud.nearest_mean(p, config.k_nearest));
    }
    let query_s = started.elapsed().as_secs_f64() / f64::from(queries);
    let floor = cloud.floor_plane();
    let error = floor.map(|f| {
        let up = DVec3::from_array(truth.floor.normal);
        (f.normal.angle_between(up).to_degrees(), f.offset - truth.floor.offset)
    });
    println!(
        "threads {}: background samples {:.1} ms once; rebuild {:.1} ms (fastest of 20); build from the cache {:.1} ms; \
         nearest_mean(32) {:.1} µs; {} points of {}; floor error (deg, m) at noise 1: {error:?}",
        rayon::current_num_threads(),
        1e3 * background_s,
        1e3 * build_s,
        1e3 * full_s,
        1e6 * query_s,
        cloud.len(),
        cloud.width * cloud.height,
    );
    assert_eq!(full.points.len(), cloud.points.len());
}
