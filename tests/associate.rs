//! Association on synthetic sequences built here with ground truth: two people crossing, an
//! occlusion gap, false detections, missed frames, a child next to an adult, mask voting, body
//! projection with each camera kind, the result file, and bad input. Identity switches and
//! fragmentations are counted against the truth (`identity_report`).
//!
//! Timing: `cargo test --release --test associate -- --ignored --nocapture`.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::sync::OnceLock;
use std::time::Instant;

use glam::DVec3;
use ndarray::Array3;

use mocap::associate::{AssociateConfig, AssociateError, BodyProjector, Tracks, associate};
use mocap::body::synthetic::uniform;
use mocap::body::{BodyModel, BodyParams, JointSet, Vertices, named_pose};
use mocap::observe::{
    BodyCamera, BodyEstimate, CameraOrigin, FrameDetections, Instance, Meta, Observations, Pose2d,
};

const W: u32 = 1280;
const H: u32 = 720;
const FPS: f64 = 25.0;

fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
    })
}

/// Deterministic noise: `Rng::new(seed)`, then uniform or signed draws.
struct Rng {
    stream: u64,
    n: u64,
}

impl Rng {
    fn new(stream: u64) -> Self {
        Self { stream, n: 0 }
    }
    fn uniform(&mut self) -> f64 {
        self.n += 1;
        uniform(self.stream, self.n)
    }
    fn signed(&mut self) -> f32 {
        (2.0 * self.uniform() - 1.0) as f32
    }
}

/// A stick figure facing the camera (its left on the image's right), feet at (x, y), `height`
/// pixels tall, mid-stride by `phase` (radians), every keypoint jittered by up to `noise` pixels.
fn stick_pose(x: f32, y: f32, height: f32, phase: f32, noise: f32, rng: &mut Rng) -> Vec<[f32; 3]> {
    const OFFSETS: [[f32; 2]; 17] = [
        [0.0, 0.93],
        [0.02, 0.95],
        [-0.02, 0.95],
        [0.045, 0.94],
        [-0.045, 0.94],
        [0.11, 0.81],
        [-0.11, 0.81],
        [0.14, 0.64],
        [-0.14, 0.64],
        [0.15, 0.48],
        [-0.15, 0.48],
        [0.07, 0.52],
        [-0.07, 0.52],
        [0.075, 0.28],
        [-0.075, 0.28],
        [0.075, 0.05],
        [-0.075, 0.05],
    ];
    let swing = phase.sin();
    OFFSETS
        .iter()
        .enumerate()
        .map(|(j, [dx, dy])| {
            let stride = match j {
                15 => 0.06 * swing,
                16 => -0.06 * swing,
                13 => 0.03 * swing,
                14 => -0.03 * swing,
                9 => -0.05 * swing,
                10 => 0.05 * swing,
                _ => 0.0,
            };
            let kx = x + (dx + stride) * height + noise * rng.signed();
            let ky = y - dy * height + noise * rng.signed();
            [kx, ky, 0.65 + 0.3 * rng.uniform() as f32]
        })
        .collect()
}

fn pose2d(keypoints: Vec<[f32; 3]>, track: Option<u64>) -> Pose2d {
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for k in &keypoints {
        (x0, y0, x1, y1) = (x0.min(k[0]), y0.min(k[1]), x1.max(k[0]), y1.max(k[1]));
    }
    Pose2d { keypoints, bbox: [x0, y0, x1, y1], score: 0.9, track, appearance: None }
}

/// A synthetic cache and, per frame and pose, which true person (None = false detection).
struct Scene {
    obs: Observations,
    truth: Vec<Vec<Option<usize>>>,
}

impl Scene {
    fn new(frames: usize) -> Self {
        Self {
            obs: Observations {
                meta: Meta::new(frames, W, H, FPS),
                detections: vec![FrameDetections::default(); frames],
                depth: None,
                masks: None,
            },
            truth: vec![Vec::new(); frames],
        }
    }

    fn push_pose(&mut self, frame: usize, pose: Pose2d, truth: Option<usize>) -> usize {
        self.obs.detections[frame].poses.push(pose);
        self.truth[frame].push(truth);
        self.obs.detections[frame].poses.len() - 1
    }
}

/// Identity figures against the truth, CLEAR-MOT style, over the frames where a true person was
/// detected: a switch is a change of the output person between consecutive tracked detections,
/// a fragmentation an interruption of tracking followed by more tracking.
#[derive(Debug, Default, PartialEq)]
struct IdentityReport {
    switches: usize,
    fragmentations: usize,
    /// Output people whose poses come from more than one true person or from false detections.
    impure_people: usize,
    /// True people never tracked.
    missed_people: usize,
}

fn identity_report(scene: &Scene, tracks: &Tracks) -> IdentityReport {
    let mut owner: HashMap<(usize, usize), usize> = HashMap::new();
    let mut report = IdentityReport::default();
    for person in &tracks.people {
        let mut sources = BTreeSet::new();
        for (frame, record) in person.frames.iter().enumerate() {
            if let Some(pose) = record.detection {
                assert!(record.valid);
                owner.insert((frame, pose), person.id);
                sources.insert(scene.truth[frame][pose]);
            }
        }
        if sources.len() != 1 || sources.contains(&None) {
            report.impure_people += 1;
        }
    }
    let people = scene.truth.iter().flatten().flatten().copied().max().map_or(0, |m| m + 1);
    for truth in 0..people {
        let mut last: Option<usize> = None;
        let mut interrupted = false;
        let mut ever = false;
        for (frame, poses) in scene.truth.iter().enumerate() {
            let Some(pose) = poses.iter().position(|&p| p == Some(truth)) else { continue };
            match owner.get(&(frame, pose)) {
                Some(&person) => {
                    if last.is_some_and(|l| l != person) {
                        report.switches += 1;
                    }
                    if interrupted {
                        report.fragmentations += 1;
                    }
                    last = Some(person);
                    interrupted = false;
                    ever = true;
                }
                None => interrupted = ever,
            }
        }
        if !ever {
            report.missed_people += 1;
        }
    }
    report
}

fn clean() -> IdentityReport {
    IdentityReport::default()
}

/// Two people of about the same size walking towards each other across the image, so their
/// poses coincide at the crossing and only their motion tells them apart; with `hidden`, the
/// farther one is hidden behind the nearer for the 9 frames around the crossing.
fn crossing(hidden: bool, tracker_ids: bool) -> Scene {
    let frames = 100;
    let mut scene = Scene::new(frames);
    let mut rng = Rng::new(11);
    for t in 0..frames {
        let f = t as f32;
        let near_x = 300.0 + 6.8 * f;
        let far_x = 980.0 - 6.8 * f;
        let near = stick_pose(near_x, 672.0, 420.0, 0.5 * f, 1.5, &mut rng);
        scene.push_pose(t, pose2d(near, tracker_ids.then_some(1)), Some(0));
        let occluded = hidden && (near_x - far_x).abs() < 60.0;
        if !occluded {
            // A real tracker loses the hidden person and gives it a new id afterwards.
            let id = if t > 50 { 3 } else { 2 };
            let far = stick_pose(far_x, 660.0, 405.0, 0.5 * f + 1.0, 1.5, &mut rng);
            scene.push_pose(t, pose2d(far, tracker_ids.then_some(id)), Some(1));
        }
    }
    scene
}

#[test]
fn two_people_crossing_keep_their_identities() {
    for (hidden, ids) in [(false, false), (true, false), (true, true)] {
        let scene = crossing(hidden, ids);
        let tracks = associate(&scene.obs, model(), &AssociateConfig::default()).unwrap();
        let report = identity_report(&scene, &tracks);
        println!("crossing (hidden {hidden}, tracker ids {ids}): {report:?}; {}", tracks.summary());
        assert_eq!(report, clean(), "hidden {hidden}, tracker ids {ids}");
        assert_eq!(tracks.people.len(), 2);
        if hidden {
            let far = tracks.people.iter().find(|p| p.counts.frames_observed < 100).unwrap();
            assert_eq!(far.counts.gaps_bridged, 1, "the occlusion is bridged once");
            if ids {
                assert_eq!(far.source_tracks, vec![2, 3], "the new tracker id joins the old track");
            }
        }
    }
}

#[test]
fn an_occlusion_gap_is_re_associated_to_the_same_person() {
    let frames = 90;
    let mut scene = Scene::new(frames);
    let mut rng = Rng::new(12);
    let gap = 40..48;
    for t in 0..frames {
        let f = t as f32;
        if !gap.contains(&t) {
            scene.push_pose(
                t,
                pose2d(stick_pose(200.0 + 5.0 * f, 650.0, 400.0, 0.4 * f, 2.0, &mut rng), None),
                Some(0),
            );
        }
        scene.push_pose(t, pose2d(stick_pose(1050.0, 640.0, 380.0, 0.0, 2.0, &mut rng), None), Some(1));
    }
    let tracks = associate(&scene.obs, model(), &AssociateConfig::default()).unwrap();
    let report = identity_report(&scene, &tracks);
    println!("occlusion gap of {} frames: {report:?}; {}", gap.len(), tracks.summary());
    assert_eq!(report, clean());
    assert_eq!(tracks.people.len(), 2);
    let walker = &tracks.people[0];
    assert_eq!(walker.counts.frames_observed, frames - gap.len());
    assert_eq!(walker.counts.gaps_bridged, 1);
    for t in gap.clone() {
        let record = &walker.frames[t];
        assert!(!record.valid && record.detection.is_none());
        assert!(record.keypoints.iter().all(|k| k[2] == 0.0), "a gap is no observation");
    }
    // Interpolated positions lie between the poses before and after the gap.
    let (before, inside, after) = (
        walker.frames[39].keypoints[0][0],
        walker.frames[44].keypoints[0][0],
        walker.frames[48].keypoints[0][0],
    );
    assert!(before < inside && inside < after, "{before} {inside} {after}");
}

#[test]
fn false_detections_do_not_become_people() {
    let frames = 80;
    let mut scene = Scene::new(frames);
    let mut rng = Rng::new(13);
    for t in 0..frames {
        let f = t as f32;
        scene.push_pose(
            t,
            pose2d(stick_pose(300.0 + 2.0 * f, 660.0, 420.0, 0.3 * f, 2.0, &mut rng), None),
            Some(0),
        );
        scene.push_pose(
            t,
            pose2d(stick_pose(900.0 - 2.0 * f, 640.0, 400.0, 0.3 * f, 2.0, &mut rng), None),
            Some(1),
        );
        // A ghost that persists for 4 frames, and single-frame ghosts elsewhere.
        if (20..24).contains(&t) {
            scene.push_pose(t, pose2d(stick_pose(1150.0, 400.0, 250.0, 0.0, 3.0, &mut rng), None), None);
        }
        if t % 13 == 5 {
            let x = 100.0 + 1000.0 * rng.uniform() as f32;
            scene.push_pose(t, pose2d(stick_pose(x, 350.0, 200.0, 0.0, 8.0, &mut rng), None), None);
        }
    }
    // A pose too small to count (under 4 % of the short side) and one with a single confident
    // keypoint.
    let mut tiny = stick_pose(600.0, 300.0, 20.0, 0.0, 0.0, &mut rng);
    tiny.iter_mut().for_each(|k| k[2] = 0.9);
    scene.push_pose(3, pose2d(tiny, None), None);
    let mut blind = stick_pose(600.0, 500.0, 300.0, 0.0, 0.0, &mut rng);
    blind.iter_mut().skip(1).for_each(|k| k[2] = 0.2);
    scene.push_pose(4, pose2d(blind, None), None);

    let tracks = associate(&scene.obs, model(), &AssociateConfig::default()).unwrap();
    let report = identity_report(&scene, &tracks);
    println!("false detections: {report:?}; {}", tracks.summary());
    assert_eq!(report, clean());
    assert_eq!(tracks.people.len(), 2);
    assert_eq!(tracks.counts.poses_rejected, 2);
    assert!(tracks.counts.tracks_dropped >= 2, "{:?}", tracks.counts);
    assert_eq!(tracks.counts.tracks, 2 + tracks.counts.tracks_dropped);
}

/// Three people, each detection missed at random (a quarter of them); regressor bodies for the
/// detections that are present.
fn missed_frames_scene(frames: usize, people: usize, miss: f64, with_bodies: bool, seed: u64) -> Scene {
    let mut scene = Scene::new(frames);
    let mut rng = Rng::new(seed);
    for t in 0..frames {
        let f = t as f32;
        for p in 0..people {
            if rng.uniform() < miss {
                continue;
            }
            let lane = p as f32 / people.max(1) as f32;
            let x = 150.0 + 1000.0 * lane + 120.0 * (0.02 * f + p as f32).sin();
            let y = 620.0 + 60.0 * lane;
            let height = 330.0 + 60.0 * lane;
            let index =
                scene.push_pose(t, pose2d(stick_pose(x, y, height, 0.3 * f, 2.0, &mut rng), None), Some(p));
            if with_bodies {
                let mut body = standing_body(x, y, height, p as f32);
                // Every other frame the regressor says which pose it ran on.
                body.pose_index = (t % 2 == 0).then_some(index);
                scene.obs.detections[t].bodies.push(body);
            }
        }
        // The regressor's list is in its own order.
        scene.obs.detections[t].bodies.reverse();
    }
    scene
}

/// A regressor body roughly over a stick figure: upright, facing the camera, its pelvis at the
/// stick figure's hips, scaled to its height; `tag` goes into β₀ to tell bodies apart.
fn standing_body(x: f32, feet_y: f32, height_px: f32, tag: f32) -> BodyEstimate {
    let mut pose = vec![0.0; 72];
    pose[0] = std::f32::consts::PI;
    let m = W.max(H) as f32;
    let s = height_px / (1.7 * 0.5 * m);
    let pelvis_y = feet_y - 0.52 * height_px;
    BodyEstimate {
        pose,
        betas: [tag, 0.5, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0].to_vec(),
        camera: BodyCamera::WeakPerspective {
            s,
            tx: (x - 0.5 * W as f32) / (0.5 * m),
            ty: (pelvis_y - 0.5 * H as f32) / (0.5 * m),
            origin: CameraOrigin::Pelvis,
        },
        bbox: [x - 0.2 * height_px, feet_y - height_px, x + 0.2 * height_px, feet_y],
        score: 0.9,
        pose_index: None,
    }
}

#[test]
fn missed_frames_keep_identities_and_get_filled_bodies() {
    let scene = missed_frames_scene(120, 3, 0.25, true, 14);
    let tracks = associate(&scene.obs, model(), &AssociateConfig::default()).unwrap();
    let report = identity_report(&scene, &tracks);
    println!("missed frames (25 %): {report:?}; {}", tracks.summary());
    assert_eq!(report, clean());
    assert_eq!(tracks.people.len(), 3);
    assert_eq!(tracks.counts.bodies_dropped, 0, "{}", tracks.summary());
    for person in &tracks.people {
        let truth = scene.truth[person.frames.iter().position(|f| f.valid).unwrap()]
            [person.frames.iter().find(|f| f.valid).unwrap().detection.unwrap()]
        .unwrap();
        let betas = person.betas.as_ref().unwrap();
        assert!((betas[0] - truth as f32).abs() < 1e-4, "β̂ of person {} is {betas:?}", person.id);
        let (mut fills, mut carried) = (0, 0);
        let first = person.frames.iter().position(|f| f.valid).unwrap();
        let last = person.frames.iter().rposition(|f| f.valid).unwrap();
        // Missed in the clip's first or last half second (12 frames at 25 fps) in view, a person
        // is carried to its end (`coast`), with the body of their nearest sighting.
        let reach = (AssociateConfig::default().coast_seconds * 25.0).round() as usize;
        for (t, record) in person.frames.iter().enumerate() {
            if !(first..=last).contains(&t) {
                let at_an_end = (t < first && first <= reach) || (t > last && 119 - last <= reach);
                if at_an_end {
                    let nearest = if t < first { first } else { last };
                    assert!(!record.valid && record.body_filled, "frame {t}: carried, not observed");
                    assert_eq!(record.body_frame, Some(nearest), "frame {t}");
                    assert_eq!(record.body.as_ref().unwrap().betas[0], truth as f32, "frame {t}");
                    carried += 1;
                } else {
                    // Before they are first seen and after they are last seen: no invented body.
                    assert!(record.body.is_none() && !record.body_filled, "frame {t} is out of view");
                }
                continue;
            }
            let body = record.body.as_ref().expect("every frame in view has a body, matched or filled");
            assert_eq!(body.betas[0], truth as f32, "frame {t}: the body of the right person");
            // A body was matched exactly where the person was observed.
            assert_eq!(record.body_filled, !record.valid, "frame {t}");
            let from = record.body_frame.unwrap();
            if record.body_filled {
                fills += 1;
                // The nearest matched frame (ties: the earlier).
                let nearest =
                    (0..120).filter(|&f| person.frames[f].valid).min_by_key(|&f| (f.abs_diff(t), f)).unwrap();
                assert_eq!(from, nearest, "frame {t}");
            } else {
                assert_eq!(from, t);
                assert!(record.body_distance_px.unwrap() < 40.0, "{:?}", record.body_distance_px);
            }
        }
        assert_eq!(fills + carried, person.counts.bodies_filled);
        assert_eq!(fills, last - first + 1 - person.counts.frames_observed);
    }
}

/// COCO-17 keypoints of the open model with shape `betas`, upright and facing the camera, under
/// a weak-perspective camera about the pelvis, computed here independently of the association
/// code (exact keypoint regressor, the formula of DESIGN.md §3.1).
fn model_keypoints(betas: &[f64], pose: &[f64], s: f64, tx: f64, ty: f64) -> Vec<[f32; 3]> {
    let model = model();
    let coco = JointSet::coco17(model).unwrap();
    let posed = model.forward(
        &BodyParams { betas, pose, scale: 1.0, transl: DVec3::ZERO },
        Vertices::Subset(&coco.support),
    );
    let points = coco.evaluate(&posed.joints, &posed.vertices);
    let m = f64::from(W.max(H));
    points
        .iter()
        .map(|p| {
            let rel = *p - posed.joints[0];
            let u = 0.5 * m * (s * rel.x + tx) + 0.5 * f64::from(W);
            let v = 0.5 * m * (s * rel.y + ty) + 0.5 * f64::from(H);
            [u as f32, v as f32, 0.9]
        })
        .collect()
}

fn upright(name: &str) -> Vec<f64> {
    let mut pose = named_pose(name).unwrap();
    pose[0] = std::f64::consts::PI;
    pose
}

#[test]
fn a_child_next_to_an_adult_gets_the_child_body() {
    let model = model();
    let child = model.preset("girl_6y").unwrap().betas.clone();
    let adult = model.preset("adult_male").unwrap().betas.clone();
    // The regressor sizes its own (mean-shape) body to the child with a smaller scale.
    let child_size = model.height_m(&child) / model.height_m(&[]);
    let adult_size = model.height_m(&adult) / model.height_m(&[]);
    let frames = 30;
    let mut scene = Scene::new(frames);
    let mut rng = Rng::new(15);
    let s = 0.55;
    for t in 0..frames {
        let sway = 0.01 * (t as f64 * 0.3).sin();
        let (adult_tx, child_tx) = (-0.05 + sway, 0.08 - sway);
        let (adult_ty, child_ty) = (0.02, 0.12);
        let mut people = Vec::new();
        for (truth, betas, tx, ty, pose) in
            [(0, &adult, adult_tx, adult_ty, "apose"), (1, &child, child_tx, child_ty, "walk")]
        {
            let mut keypoints = model_keypoints(betas, &upright(pose), s, tx, ty);
            for k in &mut keypoints {
                k[0] += 2.0 * rng.signed();
                k[1] += 2.0 * rng.signed();
            }
            let index = scene.push_pose(t, pose2d(keypoints, None), Some(truth));
            let size = if truth == 0 { adult_size } else { child_size };
            people.push(BodyEstimate {
                pose: upright(pose).iter().map(|&v| v as f32).collect(),
                betas: vec![if truth == 0 { 1.0 } else { -2.0 }; 10],
                camera: BodyCamera::WeakPerspective {
                    s: (s * size) as f32,
                    tx: tx as f32,
                    ty: ty as f32,
                    origin: CameraOrigin::Pelvis,
                },
                bbox: [0.0, 0.0, 1.0, 1.0],
                score: 0.8,
                pose_index: (t == 7).then_some(index),
            });
        }
        // Child's body first on odd frames; a ghost body far off in frame 9.
        if t % 2 == 1 {
            people.reverse();
        }
        if t == 9 {
            let mut ghost = people[0].clone();
            ghost.camera =
                BodyCamera::WeakPerspective { s: 0.3, tx: 0.8, ty: -0.3, origin: CameraOrigin::Pelvis };
            people.insert(1, ghost);
        }
        scene.obs.detections[t].bodies = people;
    }
    assert!((child_size - 1.0).abs() > 0.25, "the child is much smaller than the mean shape: {child_size}");
    let tracks = associate(&scene.obs, model, &AssociateConfig::default()).unwrap();
    println!("child next to adult: {}", tracks.summary());
    assert_eq!(identity_report(&scene, &tracks), clean());
    assert_eq!(tracks.counts.bodies_dropped, 1, "the ghost");
    for person in &tracks.people {
        let truth = scene.truth[0][person.frames[0].detection.unwrap()].unwrap();
        let tag = if truth == 0 { 1.0 } else { -2.0 };
        assert_eq!(person.counts.bodies_matched, frames);
        for (t, record) in person.frames.iter().enumerate() {
            assert_eq!(record.body.as_ref().unwrap().betas[0], tag, "person {} frame {t}", person.id);
            let distance = record.body_distance_px.unwrap();
            let diagonal = (f64::from(record.bbox[2] - record.bbox[0]))
                .hypot(f64::from(record.bbox[3] - record.bbox[1]));
            assert!(distance < 0.15 * diagonal as f32, "frame {t}: {distance} px");
        }
        assert_eq!(person.betas.as_ref().unwrap()[0], tag);
        println!(
            "  person {} ({}): mean body distance {:.1} px",
            person.id,
            if truth == 0 { "adult" } else { "child" },
            person.frames.iter().map(|f| f.body_distance_px.unwrap()).sum::<f32>() / frames as f32
        );
    }
}

#[test]
fn an_upright_body_projects_head_up_with_every_camera() {
    let model = model();
    let config = AssociateConfig::default();
    let meta = Meta::new(1, W, H, FPS);
    let projector = BodyProjector::new(model, &meta, &config).unwrap();
    let body = |orientation: f32, camera: BodyCamera| BodyEstimate {
        pose: [orientation].into_iter().chain(std::iter::repeat_n(0.0, 71)).collect(),
        betas: vec![0.0; 10],
        camera,
        bbox: [0.0; 4],
        score: 1.0,
        pose_index: None,
    };
    let cameras = [
        BodyCamera::WeakPerspective { s: 0.5, tx: 0.0, ty: 0.0, origin: CameraOrigin::Pelvis },
        BodyCamera::WeakPerspective { s: 0.5, tx: 0.0, ty: 0.05, origin: CameraOrigin::Model },
        BodyCamera::Crop { s: 1.0, tx: 0.0, ty: 0.0, bbox: [400.0, 100.0, 800.0, 700.0] },
        BodyCamera::Translation { t: [0.0, 0.0, 3.0] },
    ];
    for camera in &cameras {
        for (orientation, head_up) in [(std::f32::consts::PI, true), (0.0, false)] {
            let b = body(orientation, camera.clone());
            let (keypoints, pelvis) = projector.posed_keypoints(&[&b])[0];
            let image = BodyProjector::to_image(&keypoints, pelvis, &b.camera, &meta);
            let nose = image[0].unwrap();
            let ankle = image[15].unwrap();
            assert_eq!(
                nose[1] < ankle[1],
                head_up,
                "{camera:?}, orientation {orientation}: {nose:?} {ankle:?}"
            );
            // Facing the camera after the flip: the body's left (+x) stays on the image's right.
            let (left, right) = (image[5].unwrap(), image[6].unwrap());
            assert!(left[0] > right[0], "{camera:?}: shoulders {left:?} {right:?}");
        }
    }
    // Pelvis-relative weak perspective puts the pelvis at (tx, ty) → the image centre here; the
    // hips straddle it.
    let b = body(std::f32::consts::PI, cameras[0].clone());
    let (keypoints, pelvis) = projector.posed_keypoints(&[&b])[0];
    let image = BodyProjector::to_image(&keypoints, pelvis, &b.camera, &meta);
    let hips = [image[11].unwrap(), image[12].unwrap()];
    let mid = [(hips[0][0] + hips[1][0]) / 2.0, (hips[0][1] + hips[1][1]) / 2.0];
    assert!((mid[0] - 640.0).abs() < 2.0 && (mid[1] - 360.0).abs() < 40.0, "{mid:?}");
    // Relative to the model's origin instead, everything shifts by the posed pelvis offset.
    let model_origin = BodyCamera::WeakPerspective { s: 0.5, tx: 0.0, ty: 0.0, origin: CameraOrigin::Model };
    let shifted = BodyProjector::to_image(&keypoints, pelvis, &model_origin, &meta);
    let half_m = 0.5 * f64::from(W.max(H));
    for (a, b) in image.iter().zip(&shifted) {
        let (a, b) = (a.unwrap(), b.unwrap());
        assert!((b[0] - a[0] - half_m * 0.5 * pelvis.x).abs() < 1e-9);
        assert!((b[1] - a[1] - half_m * 0.5 * pelvis.y).abs() < 1e-9);
    }
    // The translation camera uses the default 60° intrinsics: a 1.7 m body 3 m away spans about
    // f·1.5/3 px from nose to ankles, f = 0.866·720.
    let b = body(std::f32::consts::PI, cameras[3].clone());
    let (keypoints, pelvis) = projector.posed_keypoints(&[&b])[0];
    let image = BodyProjector::to_image(&keypoints, pelvis, &b.camera, &meta);
    let span = image[15].unwrap()[1] - image[0].unwrap()[1];
    let f = 0.5 * 720.0 / (30f64.to_radians()).tan();
    assert!((span / (f / 3.0) - 1.5).abs() < 0.25, "span {span} px");
}

#[test]
fn pruned_keypoint_regressor_stays_within_millimetres_of_the_exact_one() {
    let model = model();
    let meta = Meta::new(1, W, H, FPS);
    let exact_config = AssociateConfig { projection_min_weight: 0.0, ..Default::default() };
    let exact = BodyProjector::new(model, &meta, &exact_config).unwrap();
    let pruned = BodyProjector::new(model, &meta, &AssociateConfig::default()).unwrap();
    println!("projection reads {} vertices (exact: {})", pruned.support_len(), exact.support_len());
    assert!(pruned.support_len() * 5 < exact.support_len());
    let mut worst: f64 = 0.0;
    for name in ["tpose", "walk", "sit", "arms_up"] {
        let b = BodyEstimate {
            pose: upright(name).iter().map(|&v| v as f32).collect(),
            betas: vec![0.0; 10],
            camera: BodyCamera::Translation { t: [0.0, 0.0, 3.0] },
            bbox: [0.0; 4],
            score: 1.0,
            pose_index: None,
        };
        let (a, _) = exact.posed_keypoints(&[&b])[0];
        let (p, _) = pruned.posed_keypoints(&[&b])[0];
        worst = a.iter().zip(&p).map(|(a, p)| a.distance(*p)).fold(worst, f64::max);
    }
    println!("pruned keypoint regressor: worst keypoint offset {:.1} mm", 1000.0 * worst);
    assert!(worst < 0.01, "{worst} m");
}

/// Masks at a quarter of the video size: person 0 is covered by two instances (upper and lower
/// body: 1 and 3), person 1 by instance 2, instance 4 is a blob no keypoint touches.
fn masked_scene() -> Scene {
    let frames = 10;
    let (wm, hm) = (W as usize / 4, H as usize / 4);
    let mut scene = Scene::new(frames);
    let mut rng = Rng::new(16);
    let mut masks = Array3::<u8>::zeros((frames, hm, wm));
    let paint = |masks: &mut Array3<u8>, t: usize, label: u8, [x0, y0, x1, y1]: [f32; 4]| {
        for v in (y0 / 4.0) as usize..((y1 / 4.0) as usize).min(hm) {
            for u in (x0 / 4.0) as usize..((x1 / 4.0) as usize).min(wm) {
                masks[[t, v, u]] = label;
            }
        }
    };
    for t in 0..frames {
        let a = pose2d(stick_pose(400.0, 680.0, 440.0, 0.0, 1.0, &mut rng), None);
        let b = pose2d(stick_pose(900.0, 650.0, 400.0, 0.0, 1.0, &mut rng), None);
        let [ax0, ay0, ax1, ay1] = a.bbox;
        let split = 0.5 * (ay0 + ay1);
        paint(&mut masks, t, 1, [ax0 - 8.0, ay0 - 8.0, ax1 + 8.0, split]);
        paint(&mut masks, t, 2, [b.bbox[0] - 8.0, b.bbox[1] - 8.0, b.bbox[2] + 8.0, b.bbox[3] + 8.0]);
        paint(&mut masks, t, 3, [ax0 - 8.0, split, ax1 + 8.0, ay1 + 8.0]);
        paint(&mut masks, t, 4, [40.0, 40.0, 120.0, 120.0]);
        scene.push_pose(t, a, Some(0));
        scene.push_pose(t, b, Some(1));
        scene.obs.detections[t].instances = (0..4).map(|_| Instance { bbox: [0.0; 4], score: 0.9 }).collect();
    }
    scene.obs.masks = Some(masks.into());
    scene
}

#[test]
fn masks_go_to_the_person_with_most_keypoints_inside() {
    let scene = masked_scene();
    let obs = &scene.obs;
    let tracks = associate(obs, model(), &AssociateConfig::default()).unwrap();
    println!("masks: {}", tracks.summary());
    assert_eq!(tracks.people.len(), 2);
    for t in 0..10 {
        assert_eq!(tracks.people[0].frames[t].instances, vec![1, 3], "frame {t}");
        assert_eq!(tracks.people[1].frames[t].instances, vec![2], "frame {t}");
    }
    assert_eq!(tracks.counts.instances, 40);
    assert_eq!(tracks.counts.instances_dropped, 10, "instance 4 in every frame");
    assert_eq!(tracks.people[0].counts.frames_with_mask, 10);

    let labels = obs.masks.as_ref().unwrap();
    let count = |img: &image::GrayImage| img.pixels().filter(|p| p.0[0] == 255).count();
    let painted = |keep: &[u8]| labels.frame(3).iter().filter(|l| keep.contains(l)).count();
    let plain = tracks.person_mask(obs, 0, 3, 0).unwrap();
    assert_eq!((plain.width(), plain.height()), (W / 4, H / 4));
    assert_eq!(count(&plain), painted(&[1, 3]), "the union of both instances");
    let eroded = count(&tracks.person_mask(obs, 0, 3, 2).unwrap());
    let dilated = count(&tracks.person_mask(obs, 0, 3, -2).unwrap());
    assert!(eroded < count(&plain) && count(&plain) < dilated, "{eroded} {} {dilated}", count(&plain));
    assert!(tracks.person_mask(obs, 2, 3, 0).is_none() && tracks.person_mask(obs, 0, 10, 0).is_none());

    // The background: label 0 eroded by 5 px, so people (and the untracked blob) grow by 5 px.
    let background = tracks.background_mask(obs, 3).unwrap();
    assert_eq!(count(&background), {
        let mut grown = 0;
        let frame = labels.frame(3);
        let (hm, wm) = frame.dim();
        for v in 0..hm {
            for u in 0..wm {
                let near_person = (v.saturating_sub(5)..(v + 6).min(hm))
                    .any(|y| (u.saturating_sub(5)..(u + 6).min(wm)).any(|x| frame[[y, x]] != 0));
                grown += usize::from(!near_person);
            }
        }
        grown
    });
    assert_eq!(background.get_pixel(10, 10).0[0], 0, "the untracked blob is not background");
    assert_eq!(background.get_pixel(300, 10).0[0], 255);
}

#[test]
fn tracker_ids_from_the_pose_model_bridge_long_gaps() {
    // The person leaves for 60 frames (beyond max_gap_frames) and comes back elsewhere: without
    // ids that is a new person (then dropped as too short or kept as another); with the pose
    // model's id it is the same.
    let frames = 200;
    let scene_with = |ids: bool| {
        let mut scene = Scene::new(frames);
        let mut rng = Rng::new(17);
        for t in (0..frames).filter(|t| !(70..130).contains(t)) {
            let x = if t < 70 { 300.0 } else { 1000.0 };
            scene.push_pose(
                t,
                pose2d(stick_pose(x, 650.0, 400.0, 0.0, 2.0, &mut rng), ids.then_some(42)),
                Some(0),
            );
        }
        scene
    };
    let with = scene_with(true);
    let tracks = associate(&with.obs, model(), &AssociateConfig::default()).unwrap();
    assert_eq!(identity_report(&with, &tracks), clean());
    assert_eq!(tracks.people.len(), 1);
    assert_eq!(tracks.people[0].source_tracks, vec![42]);
    let without = scene_with(false);
    let tracks = associate(&without.obs, model(), &AssociateConfig::default()).unwrap();
    assert_eq!(tracks.people.len(), 2, "{}", tracks.summary());
    assert_eq!(identity_report(&without, &tracks).switches, 1);
}

#[test]
fn tracks_json_is_written_atomically_and_reads_back() {
    let scene = missed_frames_scene(40, 2, 0.1, true, 18);
    let tracks = associate(&scene.obs, model(), &AssociateConfig::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tracks.json");
    tracks.write_json(&path).unwrap();
    tracks.write_json(&path).unwrap();
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["tracks.json"], "no temporary file left behind");
    let value: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(value["format"], "mocap-tracks");
    assert_eq!(value["version"], 1);
    let back: Tracks = serde_json::from_value(value).unwrap();
    assert_eq!(back.people.len(), tracks.people.len());
    assert_eq!(back.people[1].frames[5].keypoints, tracks.people[1].frames[5].keypoints);
    assert_eq!(back.counts, tracks.counts);

    let missing = dir.path().join("no-such-dir").join("tracks.json");
    let err = tracks.write_json(&missing).unwrap_err();
    assert!(matches!(err, AssociateError::Write { .. }) && err.to_string().contains("no-such-dir"), "{err}");

    let summary = tracks.summary();
    assert!(summary.starts_with("2 people over 40 frames"), "{summary}");
    assert!(summary.contains("bodies filled") && summary.contains("dropped"), "{summary}");
}

#[test]
fn bad_input_gives_clear_errors_not_panics() {
    let model = model();
    let config = AssociateConfig::default();
    let empty = Scene::new(5);
    let err = associate(&empty.obs, model, &config).unwrap_err();
    assert_eq!(err.to_string(), "no 2D poses in the cache: nothing to track");

    let mut scene = missed_frames_scene(10, 1, 0.0, true, 19);
    scene.obs.detections[3].bodies[0].pose.truncate(30);
    let err = associate(&scene.obs, model, &config).unwrap_err();
    assert!(err.to_string().starts_with("frame 3, body 0: pose has 30 values"), "{err}");

    let mut scene = missed_frames_scene(10, 1, 0.0, false, 19);
    scene.obs.detections[2].poses[0].keypoints.pop();
    let err = associate(&scene.obs, model, &config).unwrap_err();
    assert_eq!(err.to_string(), "frame 2, pose 0: 16 keypoints, expected 17 (COCO-17)");

    let mut scene = missed_frames_scene(10, 1, 0.0, false, 19);
    scene.obs.detections.pop();
    assert!(matches!(
        associate(&scene.obs, model, &config),
        Err(AssociateError::FrameCount { expected: 10, found: 9 })
    ));

    // Non-finite keypoints are unconfident, not a crash; no bodies and no masks are fine.
    let mut scene = missed_frames_scene(10, 1, 0.0, false, 19);
    scene.obs.detections[4].poses[0].keypoints[3] = [f32::NAN, f32::INFINITY, 0.9];
    let tracks = associate(&scene.obs, model, &config).unwrap();
    assert_eq!(tracks.people.len(), 1);
    assert_eq!(tracks.people[0].frames[4].keypoints[3][2], 0.0);
    assert!(tracks.people[0].betas.is_none() && tracks.people[0].frames[4].body.is_none());
    assert!(tracks.background_mask(&scene.obs, 0).is_none());
}

#[test]
fn keypoints_are_smoothed_and_confidences_kept() {
    let scene = missed_frames_scene(60, 1, 0.0, false, 20);
    let smooth = associate(&scene.obs, model(), &AssociateConfig::default()).unwrap();
    let raw =
        associate(&scene.obs, model(), &AssociateConfig { keypoint_filter: None, ..Default::default() })
            .unwrap();
    let (s, r) = (&smooth.people[0].frames, &raw.people[0].frames);
    let mut jitter = [0.0f64; 2];
    for t in 1..59 {
        for j in 0..17 {
            assert_eq!(s[t].keypoints[j][2], r[t].keypoints[j][2], "confidence unchanged");
            // Second differences measure jitter.
            for (i, seq) in [s, r].iter().enumerate() {
                let d2 =
                    seq[t + 1].keypoints[j][0] - 2.0 * seq[t].keypoints[j][0] + seq[t - 1].keypoints[j][0];
                jitter[i] += f64::from(d2).powi(2);
            }
        }
    }
    assert!(jitter[0] < 0.5 * jitter[1], "smoothed jitter {} vs raw {}", jitter[0], jitter[1]);
    // Raw positions are the observations themselves.
    let pose = &scene.obs.detections[10].poses[0];
    assert_eq!(r[10].keypoints[4][0], pose.keypoints[4][0]);
}

#[test]
#[ignore = "timing; run with --release --ignored --nocapture"]
fn time_per_1000_frames() {
    let people = 5;
    let mut scene = missed_frames_scene(1000, people, 0.1, true, 21);
    // Masks at 1/8 resolution with one instance per detected person under their keypoints.
    let (wm, hm) = (W as usize / 8, H as usize / 8);
    let mut masks = Array3::<u8>::zeros((1000, hm, wm));
    for (t, frame) in scene.obs.detections.iter_mut().enumerate() {
        for (i, pose) in frame.poses.iter().enumerate() {
            let [x0, y0, x1, y1] = pose.bbox.map(|v| (v / 8.0) as usize);
            for v in y0..=y1.min(hm - 1) {
                for u in x0..=x1.min(wm - 1) {
                    masks[[t, v, u]] = (i + 1) as u8;
                }
            }
        }
        frame.instances = (0..frame.poses.len()).map(|_| Instance { bbox: [0.0; 4], score: 0.9 }).collect();
    }
    scene.obs.masks = Some(masks.into());
    let config = AssociateConfig::default();
    let _ = associate(&scene.obs, model(), &config).unwrap(); // warm-up
    let runs = 3;
    let start = Instant::now();
    let mut tracks = None;
    for _ in 0..runs {
        tracks = Some(associate(&scene.obs, model(), &config).unwrap());
    }
    let per_run = start.elapsed().as_secs_f64() / runs as f64;
    let tracks = tracks.unwrap();
    println!(
        "association of 1000 frames × {people} people ({} poses, {} bodies, masks {wm}×{hm}) on {} threads: {:.3} s",
        tracks.counts.poses,
        tracks.counts.bodies,
        rayon::current_num_threads(),
        per_run
    );
    println!("{}", tracks.summary());
    assert_eq!(identity_report(&scene, &tracks), clean());
}

#[test]
fn a_body_with_absurd_shape_coefficients_is_named_not_matched_to_nobody() {
    // Once accepted: posed with β = 10³⁰, the body matched nobody, and the fit said the cache
    // "needs SMPL-regressor bodies".
    let mut scene = missed_frames_scene(10, 2, 0.0, true, 3);
    scene.obs.detections[4].bodies[1].betas[3] = 1e30;
    let error = associate(&scene.obs, model(), &AssociateConfig::default()).unwrap_err();
    let text = error.to_string();
    assert!(text.contains("frame 4") && text.contains("body 1"), "{text}");
    assert!(text.contains("beyond ±10 standard deviations"), "{text}");
    scene.obs.detections[4].bodies[1].betas[3] = -9.5;
    assert!(associate(&scene.obs, model(), &AssociateConfig::default()).is_ok(), "within the limit");
}
