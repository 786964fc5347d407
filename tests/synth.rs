//! Synthetic scenes: deterministic by seed; with noise 0 the observations are exactly the truth
//! (keypoints, masks, disparity through eq. 3, regressor pose and shape); the written cache passes
//! the validator; the default noise reproduces the regressor's size ambiguity for children.

use std::path::{Path, PathBuf};

use glam::DVec3;
use mocap::body::{BodyModel, BodyParams, Vertices};
use mocap::observe::{BodyCamera, read_cache};
use mocap::render::raster::{Mesh, Raster};
use mocap::synth::{SynthConfig, Truth, synthesize};

fn model() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

fn config(noise: f64, frames: usize) -> SynthConfig {
    SynthConfig { frames, noise, width: 320, height: 180, ..SynthConfig::default() }
}

fn generate(dir: &Path, config: &SynthConfig) -> PathBuf {
    synthesize(dir, config, &model()).unwrap();
    dir.to_owned()
}

#[test]
fn the_same_seed_gives_the_same_scene() {
    let dir = tempfile::tempdir().unwrap();
    let a = generate(&dir.path().join("a"), &config(1.0, 6));
    let b = generate(&dir.path().join("b"), &config(1.0, 6));
    let c = generate(&dir.path().join("c"), &SynthConfig { seed: 2, ..config(1.0, 6) });
    for file in ["obs/detections.json", "obs/depth.npy", "obs/masks.npy", "gt.json"] {
        assert_eq!(std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap(), "{file}");
    }
    assert_ne!(
        std::fs::read(a.join("obs/detections.json")).unwrap(),
        std::fs::read(c.join("obs/detections.json")).unwrap()
    );
}

/// A person's true vertices in frame t, camera frame, from gt.json alone.
fn true_vertices(model: &BodyModel, p: &mocap::synth::PersonTruth, t: usize) -> Vec<DVec3> {
    let params = BodyParams {
        betas: &p.betas,
        pose: &p.pose[t],
        scale: p.scale,
        transl: DVec3::from_array(p.transl[t]),
    };
    model.forward(&params, Vertices::All).vertices
}

/// Renders the people of frame t from gt.json alone at the cache's mask resolution.
fn render_people(model: &BodyModel, truth: &Truth, t: usize, width: usize, height: usize) -> Raster {
    let k = truth
        .intrinsics
        .scaled(width as f64 / f64::from(truth.width), height as f64 / f64::from(truth.height));
    let bodies: Vec<Vec<DVec3>> = truth.people.iter().map(|p| true_vertices(model, p, t)).collect();
    let meshes: Vec<Mesh> = bodies
        .iter()
        .enumerate()
        .map(|(n, v)| Mesh { vertices: v, faces: &model.faces, label: n as u16 + 1 })
        .collect();
    let mut raster = Raster::new(width, height);
    raster.draw(&k, &meshes);
    raster
}

#[test]
fn exact_observations_are_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let out = generate(dir.path(), &config(0.0, 8));
    let obs = read_cache(&out.join("obs")).expect("the cache passes the validator");
    let truth = Truth::read(&out.join("gt.json")).unwrap();
    let model = model();
    assert_eq!(truth.people.len(), 3);
    assert_eq!(obs.meta.num_frames, 8);
    let depth = obs.depth.as_ref().unwrap().to_owned();
    let masks = obs.masks.as_ref().unwrap().view();
    let (rows, cols) = (masks.shape()[1], masks.shape()[2]);

    for t in 0..8 {
        let frame = &obs.detections[t];
        // Keypoints are the projected joints; bodies carry the true pose and shape.
        // Detections come in no particular order: each pose, body and instance must be exactly one
        // person's, and each person seen must have exactly one of each.
        let seen: Vec<usize> = (0..3).filter(|&n| truth.people[n].visible_keypoints[t] >= 4).collect();
        assert_eq!(frame.poses.len(), seen.len(), "frame {t}: no misses and no false detections at noise 0");
        let pose_owners: Vec<usize> = frame
            .poses
            .iter()
            .map(|pose| {
                let exact = |n: usize| {
                    pose.keypoints.iter().zip(&truth.people[n].keypoints_px[t]).all(|(kp, exact)| {
                        (f64::from(kp[0]) - exact[0]).abs() < 1e-3
                            && (f64::from(kp[1]) - exact[1]).abs() < 1e-3
                    })
                };
                let owners: Vec<usize> = seen.iter().copied().filter(|&n| exact(n)).collect();
                assert_eq!(owners.len(), 1, "frame {t}: a pose is the keypoints of {owners:?}");
                owners[0]
            })
            .collect();
        assert_eq!(sorted(pose_owners), seen, "frame {t}: one pose per person seen");
        assert_eq!(frame.bodies.len(), seen.len(), "frame {t}");
        let body_owners: Vec<usize> = frame
            .bodies
            .iter()
            .map(|body| {
                let exact = |n: usize| {
                    let p = &truth.people[n];
                    body.pose.iter().zip(&p.pose[t]).all(|(a, b)| (f64::from(*a) - b).abs() < 1e-5)
                        && body.betas.iter().zip(&p.betas).all(|(a, b)| (f64::from(*a) - b).abs() < 1e-5)
                };
                let owners: Vec<usize> = seen.iter().copied().filter(|&n| exact(n)).collect();
                assert_eq!(owners.len(), 1, "frame {t}: a body is the pose and shape of {owners:?}");
                owners[0]
            })
            .collect();
        assert_eq!(sorted(body_owners), seen, "frame {t}: one body per person seen");

        // Masks are the rendered bodies (people are never behind the room's furniture here).
        let rendered = render_people(&model, &truth, t, cols, rows);
        let visible: Vec<u16> = (1..=3).filter(|l| rendered.label.contains(l)).collect();
        assert_eq!(frame.instances.len(), visible.len());
        let instance_people: Vec<u16> = (1..=frame.instances.len())
            .map(|instance| {
                let matches = |label: u16| {
                    (0..rows * cols).all(|i| {
                        (usize::from(masks[[t, i / cols, i % cols]]) == instance)
                            == (rendered.label[i] == label)
                    })
                };
                let people: Vec<u16> = visible.iter().copied().filter(|&l| matches(l)).collect();
                assert_eq!(people.len(), 1, "frame {t}: instance {instance} is the pixels of {people:?}");
                people[0]
            })
            .collect();
        assert_eq!(sorted(instance_people), visible, "frame {t}: one instance per person visible");

        // Disparity maps back to the true depth through eq. 3 with the frame's z range.
        let (zn, zf) = (truth.frames[t].z_near, truth.frames[t].z_far);
        let metric = |d: f32| zf * zn / (f64::from(d) * (zf - zn) + zn);
        let mut worst = 0.0f64;
        for i in (0..rows * cols).filter(|&i| rendered.label[i] != 0) {
            let z = metric(depth[[t, i / cols, i % cols]]);
            worst = worst.max((z - rendered.depth[i]).abs() / rendered.depth[i]);
        }
        assert!(worst < 2e-3, "frame {t}: relative depth error {worst} (uint16 storage)");
        let (lo, hi) = depth
            .index_axis(ndarray::Axis(0), t)
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &d| (a.min(d), b.max(d)));
        assert!((metric(hi) - zn).abs() < 1e-6 * zn && (metric(lo) - zf).abs() < 1e-3 * zf);
    }
}

fn sorted<T: Ord>(mut v: Vec<T>) -> Vec<T> {
    v.sort_unstable();
    v
}

/// Synthetic detections came out in the scene's person order every frame, so code and tests
/// could lean on it (a real network's order means nothing): poses, bodies and instances are
/// now shuffled per frame, seeded.
#[test]
fn synthetic_detections_are_not_in_the_scenes_person_order() {
    let dir = tempfile::tempdir().unwrap();
    let out = generate(dir.path(), &config(0.0, 12));
    let obs = read_cache(&out.join("obs")).unwrap();
    let truth = Truth::read(&out.join("gt.json")).unwrap();
    // Which person a pose is: its nose is nearest theirs (noise 0: exactly theirs).
    let owner = |t: usize, nose: [f32; 3]| {
        (0..truth.people.len())
            .min_by(|&a, &b| {
                let d = |n: usize| {
                    let p = truth.people[n].keypoints_px[t][0];
                    (f64::from(nose[0]) - p[0]).hypot(f64::from(nose[1]) - p[1])
                };
                d(a).total_cmp(&d(b))
            })
            .unwrap()
    };
    let out_of_order = (0..12)
        .filter(|&t| {
            let owners: Vec<usize> =
                obs.detections[t].poses.iter().map(|p| owner(t, p.keypoints[0])).collect();
            owners.windows(2).any(|w| w[0] > w[1])
        })
        .count();
    assert!(out_of_order > 0, "all 12 frames list their poses in the scene's person order");
}

#[test]
fn the_regressor_puts_children_too_far_away() {
    let dir = tempfile::tempdir().unwrap();
    let out = generate(dir.path(), &SynthConfig { frames: 30, noise: 1.0, ..SynthConfig::default() });
    let obs = read_cache(&out.join("obs")).unwrap();
    let truth = Truth::read(&out.join("gt.json")).unwrap();
    let m = f64::from(truth.width.max(truth.height));
    // ROMP's implied depth of the pelvis: Z = 2f / (M·s). Pair bodies with people by their
    // pelvis' image position.
    let mut ratios: Vec<Vec<f64>> = vec![Vec::new(); truth.people.len()];
    for (t, frame) in obs.detections.iter().enumerate() {
        for body in &frame.bodies {
            let BodyCamera::WeakPerspective { s, tx, ty, .. } = body.camera else {
                panic!("ROMP camera expected")
            };
            let (u, v) = (
                m / 2.0 * f64::from(tx) + f64::from(truth.width) / 2.0,
                m / 2.0 * f64::from(ty) + f64::from(truth.height) / 2.0,
            );
            let k = &truth.intrinsics;
            let nearest = (0..truth.people.len())
                .min_by(|&a, &b| {
                    let d = |n: usize| {
                        let p = truth.people[n].joints[t][0];
                        (k.fx * p[0] / p[2] + k.cx - u).hypot(k.fy * p[1] / p[2] + k.cy - v)
                    };
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            let implied = 2.0 * truth.intrinsics.fx / (m * f64::from(s));
            ratios[nearest].push(implied / truth.people[nearest].joints[t][0][2]);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let child = truth.people.iter().position(|p| p.preset == "girl_6y").unwrap();
    let child_ratio = median(&mut ratios[child]);
    assert!(child_ratio > 1.3, "the child's implied depth is {child_ratio}× the truth");
    for (n, r) in ratios.iter_mut().enumerate().filter(|(n, _)| *n != child) {
        let r = median(r);
        assert!((0.8..1.25).contains(&r), "adult {n}: implied depth {r}× the truth");
    }
}

#[test]
fn every_scene_generates_a_valid_cache_and_the_video_decodes() {
    let dir = tempfile::tempdir().unwrap();
    for scene in ["crowd", "static"] {
        let out = generate(&dir.path().join(scene), &SynthConfig { scene: scene.into(), ..config(1.0, 4) });
        let obs = read_cache(&out.join("obs")).unwrap();
        let truth = Truth::read(&out.join("gt.json")).unwrap();
        assert_eq!(truth.people.len(), if scene == "crowd" { 5 } else { 3 });
        assert_eq!(obs.meta.num_frames, 4);
    }
    let out = generate(&dir.path().join("video"), &SynthConfig { video: true, ..config(1.0, 10) });
    let info = mocap::video::probe(&out.join("video.mp4")).unwrap();
    assert_eq!((info.width, info.height, info.frame_count), (320, 180, 10));
    let bad = SynthConfig { scene: "party".into(), ..config(1.0, 2) };
    assert!(synthesize(&dir.path().join("bad"), &bad, &model()).is_err());
}

/// A `--hard` scene of captured motion is what the held-out benchmark describes: a drawn camera
/// in its range, three to five people with a child or toddler of the stated sizes, bodies on the
/// floor and never in it, detections whose errors wander from frame to frame and that miss people
/// in bursts, and a regressor from another shape space (one no body model has).
#[test]
fn a_hard_captured_scene_is_seen_like_the_benchmark() {
    let dir = tempfile::tempdir().unwrap();
    let seed = 4;
    let config = SynthConfig { working_scale: 0.125, ..SynthConfig::hard("captured", seed, 90) };
    let out = generate(dir.path(), &config);
    let obs = read_cache(&out.join("obs")).unwrap();
    let truth = Truth::read(&out.join("gt.json")).unwrap();
    let model = model();

    let camera = &truth.camera;
    assert!((1.55..=3.0).contains(&camera.height_m) && (6.0..=23.0).contains(&camera.tilt_deg));
    assert!(camera.roll_deg.abs() <= 1.0 && camera.roll_deg != 0.0, "roll {}", camera.roll_deg);
    let hfov = 2.0 * (0.5 * f64::from(truth.width) / truth.intrinsics.fx).atan().to_degrees();
    assert!((52.0..=68.0).contains(&hfov), "{hfov}°");
    assert!((3..=5).contains(&truth.people.len()));
    let small = truth.people.iter().filter(|p| {
        (p.preset.ends_with("6y") && (1.10..=1.25).contains(&p.height_m))
            || (p.preset == "toddler_3y" && (0.85..=0.90).contains(&p.height_m))
    });
    assert!(
        small.count() >= 1,
        "{:?}",
        truth.people.iter().map(|p| (&p.preset, p.height_m)).collect::<Vec<_>>()
    );
    assert_eq!(
        obs.meta.models.regressor.as_ref().and_then(|r| r.shape_space.as_deref()),
        Some("mocap-synth-foreign")
    );

    // On the floor: nobody below it, each person's lowest point at it most of the time.
    let (n, d) = (DVec3::from_array(truth.floor.normal), truth.floor.offset);
    for p in &truth.people {
        let mut lowest: Vec<f64> = (0..config.frames)
            .map(|t| true_vertices(&model, p, t).iter().map(|v| n.dot(*v) + d).fold(f64::INFINITY, f64::min))
            .collect();
        lowest.sort_by(f64::total_cmp);
        assert!(lowest[0] > -1e-6, "{}: {} m into the floor", p.preset, lowest[0]);
        assert!(lowest[lowest.len() / 2] < 0.03, "{}: floats {} m", p.preset, lowest[lowest.len() / 2]);
    }

    // Detections: a pose is its person's when its keypoints are nearest theirs. Errors of one
    // keypoint persist from frame to frame; people are missed for runs of frames while in view.
    let mut errors: Vec<Vec<Option<[f64; 2]>>> = vec![vec![None; config.frames]; truth.people.len()];
    let mut detected = vec![vec![false; config.frames]; truth.people.len()];
    for (t, frame) in obs.detections.iter().enumerate() {
        for pose in &frame.poses {
            let distance = |n: usize| {
                let exact = &truth.people[n].keypoints_px[t];
                let d: f64 = pose
                    .keypoints
                    .iter()
                    .zip(exact)
                    .map(|(k, e)| (f64::from(k[0]) - e[0]).hypot(f64::from(k[1]) - e[1]))
                    .sum();
                d / exact.len() as f64
            };
            let owner = (0..truth.people.len()).min_by(|a, b| distance(*a).total_cmp(&distance(*b))).unwrap();
            detected[owner][t] = true;
            // The left hip (11), in units of the person's image height; outliers and left/right
            // swaps (errors over 8 %) left out.
            let exact = &truth.people[owner].keypoints_px[t];
            let (lo, hi) =
                exact.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p[1]), hi.max(p[1])));
            let (k, e) = (pose.keypoints[11], exact[11]);
            let error = [(f64::from(k[0]) - e[0]) / (hi - lo), (f64::from(k[1]) - e[1]) / (hi - lo)];
            errors[owner][t] = Some(error).filter(|e| e[0].hypot(e[1]) < 0.08);
        }
    }
    let (mut product, mut square) = (0.0, 0.0);
    let mut burst = false;
    for (person, series) in errors.iter().enumerate() {
        for t in 1..config.frames {
            if let (Some(a), Some(b)) = (series[t - 1], series[t]) {
                product += a[0] * b[0] + a[1] * b[1];
                square += a[0] * a[0] + a[1] * a[1];
            }
        }
        let seen = &truth.people[person].visible_keypoints;
        let mut run = 0;
        for t in 0..config.frames {
            run = if !detected[person][t] && seen[t] >= 12 { run + 1 } else { 0 };
            burst |= run >= 4;
        }
    }
    // The wandering part (1.5 %) over the default per-frame jitter (1.2 %): about 0.6; white
    // noise alone would give about 0.
    let correlation = product / square;
    assert!(correlation > 0.4, "a keypoint's error correlates {correlation} with the next frame's");
    assert!(burst, "nobody in full view is missed for four frames in a row");
}
