//! The observation cache: round trips, atomic publication, and one clear error for each kind of
//! malformed cache.

use std::fs;
use std::path::Path;

use ndarray::{Array2, Array3};
use ndarray_npy::WriteNpyExt;
use serde_json::{Value, json};

use mocap::observe::{
    self, BodyCamera, BodyEstimate, CacheError, CacheSpec, CacheWriter, CameraOrigin, DepthEncoding,
    FrameDetections, FrameObservation, Instance, Meta, ModelRecord, Observations, Pose2d, read_cache,
    write_cache,
};
use mocap::video::Intrinsics;

const T: usize = 4;

/// A small but complete cache: depth, masks, two people with poses, bodies and instances.
fn sample() -> Observations {
    let mut meta = Meta::new(T, 64, 48, 25.0);
    meta.intrinsics = Some(Intrinsics::default_for(64, 48));
    meta.models.pose2d = Some(ModelRecord {
        id: "movenet-multipose".into(),
        sha256: Some("ab".repeat(32)),
        shape_space: None,
    });
    meta.extra.insert("timings".into(), json!({"pose2d": {"infer_ms": 1.5}}));
    let detections = (0..T)
        .map(|t| {
            let pose = |i: usize| Pose2d {
                keypoints: (0..17).map(|j| [10.0 + (i * 20 + j) as f32, 5.0 + t as f32, 0.9]).collect(),
                bbox: [8.0 + 20.0 * i as f32, 4.0, 30.0 + 20.0 * i as f32, 40.0],
                score: 0.8,
                track: Some(i as u64),
                // Half the poses carry colours (the others as synthetic caches do).
                appearance: i.is_multiple_of(2).then(|| vec![1.0 / 24.0; 24]),
            };
            let body = |i: usize| BodyEstimate {
                pose: (0..72).map(|j| 0.01 * j as f32 - 0.2).collect(),
                betas: vec![0.1 * i as f32; 10],
                camera: if i == 0 {
                    BodyCamera::WeakPerspective { s: 0.9, tx: 0.1, ty: -0.2, origin: CameraOrigin::Model }
                } else {
                    BodyCamera::Crop { s: 1.1, tx: 0.0, ty: 0.05, bbox: [1.0, 2.0, 30.0, 40.0] }
                },
                bbox: [8.0, 4.0, 30.0, 40.0],
                score: 0.7,
                pose_index: Some(i),
            };
            FrameDetections {
                poses: vec![pose(0), pose(1)],
                bodies: vec![body(0), body(1)],
                instances: vec![Instance { bbox: [8.0, 4.0, 30.0, 40.0], score: 0.9 }; 2],
            }
        })
        .collect();
    let depth = Array3::from_shape_fn((T, 6, 8), |(t, y, x)| ((t + y * 8 + x) % 50) as f32 / 49.0);
    let masks = Array3::from_shape_fn((T, 12, 16), |(_, y, x)| ((x / 8 + y / 6) % 3) as u8);
    Observations { meta, detections, depth: Some(depth.into()), masks: Some(masks.into()) }
}

#[test]
fn round_trip_float32() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    let obs = sample();
    write_cache(&path, &obs, DepthEncoding::F32).unwrap();
    let back = read_cache(&path).unwrap();
    assert_eq!(back, obs);
    // Long videos: depth and masks are read in place, not into memory.
    assert!(back.depth.as_ref().unwrap().is_mapped() && back.masks.as_ref().unwrap().is_mapped());
}

#[test]
fn round_trip_uint16_depth() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    let obs = sample();
    write_cache(&path, &obs, DepthEncoding::U16).unwrap();
    let back = read_cache(&path).unwrap();
    assert!(back.depth.as_ref().unwrap().is_mapped());
    let (a, b) = (obs.depth.as_ref().unwrap().to_owned(), back.depth.as_ref().unwrap().to_owned());
    let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst <= 0.5 / 65535.0 + 1e-7, "worst error {worst}");
    assert_eq!(back.detections, obs.detections);
    assert_eq!(back.masks, obs.masks);
}

#[test]
fn modalities_may_be_absent() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    let mut obs = sample();
    obs.depth = None;
    obs.masks = None;
    for frame in &mut obs.detections {
        frame.bodies.clear();
    }
    write_cache(&path, &obs, DepthEncoding::F32).unwrap();
    assert!(!path.join("depth.npy").exists());
    assert_eq!(read_cache(&path).unwrap(), obs);
}

#[test]
fn the_written_files_follow_the_documented_format() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    write_cache(&path, &sample(), DepthEncoding::F32).unwrap();
    let meta: Value = serde_json::from_str(&fs::read_to_string(path.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["format"], "mocap-observations");
    assert_eq!(meta["version"], 1);
    assert_eq!(meta["num_frames"], T);
    assert_eq!(meta["keypoints"], "coco17");
    assert_eq!(meta["models"]["pose2d"]["id"], "movenet-multipose");
    assert_eq!(meta["timings"]["pose2d"]["infer_ms"], 1.5);
    let det: Value =
        serde_json::from_str(&fs::read_to_string(path.join("detections.json")).unwrap()).unwrap();
    let body = &det["frames"][0]["bodies"][0];
    assert_eq!(body["camera"]["kind"], "weak-perspective");
    assert_eq!(body["camera"]["origin"], "model");
    assert_eq!(det["frames"][0]["bodies"][1]["camera"]["kind"], "crop");
    assert_eq!(det["frames"][0]["poses"][1]["keypoints"][0].as_array().unwrap().len(), 3);
    // The .npy files are plain numpy arrays.
    let header = fs::read(path.join("depth.npy")).unwrap();
    let text = String::from_utf8_lossy(&header[..192]);
    assert!(text.contains("'descr': '<f4'") && text.contains("'shape': (4, 6, 8)"), "{text}");
}

#[test]
fn origin_defaults_to_pelvis_when_left_out() {
    let camera: BodyCamera =
        serde_json::from_value(json!({"kind":"weak-perspective","s":1.0,"tx":0,"ty":0})).unwrap();
    assert_eq!(
        camera,
        BodyCamera::WeakPerspective { s: 1.0, tx: 0.0, ty: 0.0, origin: CameraOrigin::Pelvis }
    );
}

#[test]
fn streaming_writer_publishes_only_when_finished() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    let spec = CacheSpec {
        width: 64,
        height: 48,
        fps: 30.0,
        intrinsics: None,
        models: Default::default(),
        extra: Default::default(),
        depth: Some((6, 8, DepthEncoding::F32)),
        masks: None,
    };
    let depth = Array2::<f32>::from_elem((6, 8), 0.5);
    let mut writer = CacheWriter::create(&path, spec.clone()).unwrap();
    for _ in 0..3 {
        writer.push(FrameObservation { depth: Some(depth.view()), ..Default::default() }).unwrap();
    }
    assert!(!path.exists(), "nothing is visible before finish");
    drop(writer);
    assert!(!path.exists());
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0, "an abandoned writer leaves nothing behind");

    let mut writer = CacheWriter::create(&path, spec).unwrap();
    writer.push(FrameObservation { depth: Some(depth.view()), ..Default::default() }).unwrap();
    writer.finish().unwrap();
    let obs = read_cache(&path).unwrap();
    assert_eq!(obs.meta.num_frames, 1);
    assert_eq!(obs.meta.fps, 30.0);
}

#[test]
fn a_failed_rewrite_keeps_the_previous_cache() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    let first = sample();
    write_cache(&path, &first, DepthEncoding::F32).unwrap();

    // A second run that fails half-way: a NaN keypoint in its third frame.
    let mut second = sample();
    second.detections[2].poses[0].keypoints[3][0] = f32::NAN;
    let error = write_cache(&path, &second, DepthEncoding::F32).unwrap_err();
    assert!(matches!(error, CacheError::NonFinite { frame: 2, .. }), "{error}");
    assert_eq!(read_cache(&path).unwrap(), first, "the first run's cache is intact");
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1, "no partial directory is left");

    // A successful second run replaces it.
    let mut third = sample();
    third.meta.fps = 50.0;
    write_cache(&path, &third, DepthEncoding::F32).unwrap();
    assert_eq!(read_cache(&path).unwrap().meta.fps, 50.0);
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn refuses_to_replace_a_directory_that_is_not_a_cache() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("photos");
    fs::create_dir(&path).unwrap();
    fs::write(path.join("holiday.jpg"), b"precious").unwrap();
    let error = write_cache(&path, &sample(), DepthEncoding::F32).unwrap_err();
    assert!(matches!(error, CacheError::Refused { .. }), "{error}");
    assert_eq!(fs::read(path.join("holiday.jpg")).unwrap(), b"precious");
    // An empty directory is fine.
    let empty = dir.path().join("empty");
    fs::create_dir(&empty).unwrap();
    write_cache(&empty, &sample(), DepthEncoding::F32).unwrap();
}

#[test]
fn the_writer_rejects_frames_that_do_not_fit_the_spec() {
    let dir = tempfile::tempdir().unwrap();
    let mut obs = sample();
    let mut masks = obs.masks.take().unwrap().into_owned();
    masks[[1, 0, 0]] = 3; // frame 1 has two instances
    obs.masks = Some(masks.into());
    let error = write_cache(&dir.path().join("a"), &obs, DepthEncoding::F32).unwrap_err();
    assert!(matches!(error, CacheError::MaskLabel { frame: 1, label: 3, instances: 2, .. }), "{error}");

    let mut obs = sample();
    let mut depth = obs.depth.take().unwrap().to_owned();
    depth[[3, 2, 2]] = 1.5;
    obs.depth = Some(depth.into());
    let error = write_cache(&dir.path().join("b"), &obs, DepthEncoding::U16).unwrap_err();
    assert!(matches!(error, CacheError::OutOfRange { frame: 3, .. }), "{error}");
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
}

// ---- malformed caches: each kind has its own error, naming the file and the frame ----

/// Writes a valid cache, lets `damage` break it, and returns the reader's error.
fn damaged(damage: impl FnOnce(&Path)) -> CacheError {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    write_cache(&path, &sample(), DepthEncoding::F32).unwrap();
    damage(&path);
    let error = read_cache(&path).unwrap_err();
    // Every message names the file it is about.
    let message = error.to_string();
    assert!(message.contains(&path.display().to_string()), "{message}");
    error
}

fn edit_json(path: &Path, edit: impl FnOnce(&mut Value)) {
    let mut value: Value = serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap();
    edit(&mut value);
    fs::write(path, serde_json::to_string(&value).unwrap()).unwrap();
}

fn write_npy<A: WriteNpyExt>(path: &Path, array: &A) {
    array.write_npy(fs::File::create(path).unwrap()).unwrap();
}

#[test]
fn missing_directory_or_meta() {
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(read_cache(&dir.path().join("nope")), Err(CacheError::Missing { .. })));
    let error = damaged(|p| fs::remove_file(p.join("meta.json")).unwrap());
    assert!(matches!(&error, CacheError::Missing { path } if path.ends_with("meta.json")), "{error}");
    let error = damaged(|p| fs::remove_file(p.join("detections.json")).unwrap());
    assert!(matches!(&error, CacheError::Missing { path } if path.ends_with("detections.json")), "{error}");
}

#[test]
fn not_json() {
    let error = damaged(|p| fs::write(p.join("meta.json"), "{\"format\": ").unwrap());
    assert!(matches!(error, CacheError::Json { .. }), "{error}");
}

#[test]
fn wrong_format() {
    let error = damaged(|p| edit_json(&p.join("meta.json"), |m| m["format"] = json!("mocap-result")));
    assert!(
        matches!(&error, CacheError::NotObservations { found, .. } if found == "\"mocap-result\""),
        "{error}"
    );
    let error = damaged(|p| fs::write(p.join("meta.json"), "[1, 2, 3]").unwrap());
    assert!(matches!(error, CacheError::NotObservations { .. }), "{error}");
}

#[test]
fn unsupported_version() {
    let error = damaged(|p| edit_json(&p.join("meta.json"), |m| m["version"] = json!(2)));
    assert!(matches!(&error, CacheError::UnsupportedVersion { found, .. } if found == "2"), "{error}");
}

#[test]
fn invalid_meta_fields() {
    let error = damaged(|p| edit_json(&p.join("meta.json"), |m| m["fps"] = json!(-1.0)));
    assert!(matches!(error, CacheError::InvalidMeta { field: "fps", .. }), "{error}");
    // Once accepted, with the fit's time steps at 1e-308 s.
    let error = damaged(|p| edit_json(&p.join("meta.json"), |m| m["fps"] = json!(1e308)));
    assert!(matches!(error, CacheError::InvalidMeta { field: "fps", .. }), "{error}");
    let error = damaged(|p| edit_json(&p.join("meta.json"), |m| m["keypoints"] = json!("body25")));
    assert!(matches!(error, CacheError::InvalidMeta { field: "keypoints", .. }), "{error}");
    let error = damaged(|p| edit_json(&p.join("meta.json"), |m| m["intrinsics"]["fx"] = json!(0.0)));
    assert!(matches!(error, CacheError::InvalidMeta { field: "intrinsics", .. }), "{error}");
    // A focal of 1e308 once fitted into a result.json of nulls with exit 0.
    let error = damaged(|p| {
        edit_json(&p.join("meta.json"), |m| {
            m["intrinsics"]["fx"] = json!(1e308);
            m["intrinsics"]["fy"] = json!(1e308);
        })
    });
    assert!(matches!(error, CacheError::InvalidMeta { field: "intrinsics", .. }), "{error}");
    let error =
        damaged(|p| edit_json(&p.join("meta.json"), |m| m["models"]["pose2d"]["sha256"] = json!("xyz")));
    assert!(matches!(error, CacheError::InvalidMeta { field: "models", .. }), "{error}");
    let error = damaged(|p| {
        edit_json(&p.join("meta.json"), |m| {
            m.as_object_mut().unwrap().remove("width").unwrap();
        })
    });
    assert!(matches!(error, CacheError::Json { .. }), "{error}");
}

#[test]
fn frame_count_mismatch() {
    let error = damaged(|p| edit_json(&p.join("meta.json"), |m| m["num_frames"] = json!(5)));
    assert!(
        matches!(&error, CacheError::FrameCount { path, found: 4, expected: 5 } if path.ends_with("detections.json")),
        "{error}"
    );
    let error = damaged(|p| write_npy(&p.join("depth.npy"), &Array3::<f32>::zeros((3, 6, 8))));
    assert!(
        matches!(&error, CacheError::FrameCount { path, found: 3, expected: 4 } if path.ends_with("depth.npy")),
        "{error}"
    );
    let error = damaged(|p| write_npy(&p.join("masks.npy"), &Array3::<u8>::zeros((5, 6, 8))));
    assert!(matches!(&error, CacheError::FrameCount { path, .. } if path.ends_with("masks.npy")), "{error}");
}

#[test]
fn malformed_frame_structure_names_the_frame() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| d["frames"][2]["poses"][0]["bbox"] = json!("wide"))
    });
    assert!(matches!(error, CacheError::MalformedFrame { frame: 2, .. }), "{error}");
    assert!(error.to_string().contains("frame 2"), "{error}");
    // NaN has no JSON spelling; tools that write it as null are caught here.
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| d["frames"][1]["poses"][0]["keypoints"][0][0] = Value::Null)
    });
    assert!(matches!(error, CacheError::MalformedFrame { frame: 1, .. }), "{error}");
    let error = damaged(|p| edit_json(&p.join("detections.json"), |d| d["frames"] = json!({})));
    assert!(matches!(error, CacheError::Malformed { .. }), "{error}");
    // A keypoint with four values was once "not valid JSON".
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| {
            d["frames"][3]["poses"][0]["keypoints"][0] = json!([1.0, 2.0, 0.9, 7.0])
        })
    });
    assert!(matches!(error, CacheError::MalformedFrame { frame: 3, .. }), "{error}");
    assert!(error.to_string().contains("wrong shape"), "{error}");
}

#[test]
fn keypoint_count() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| {
            d["frames"][3]["poses"][1]["keypoints"].as_array_mut().unwrap().pop();
        })
    });
    assert!(matches!(error, CacheError::KeypointCount { frame: 3, pose: 1, found: 16, .. }), "{error}");
}

#[test]
fn keypoint_confidence_out_of_range() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| d["frames"][0]["poses"][0]["keypoints"][4][2] = json!(1.7))
    });
    assert!(matches!(error, CacheError::OutOfRange { frame: 0, .. }), "{error}");
    assert!(error.to_string().contains("keypoint 4 confidence"), "{error}");
}

#[test]
fn appearance_length_and_range() {
    // Pose 0 of every frame carries colours (the fixture's even poses).
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| {
            d["frames"][2]["poses"][0]["appearance"].as_array_mut().unwrap().pop();
        })
    });
    assert!(matches!(error, CacheError::MalformedFrame { frame: 2, .. }), "{error}");
    assert!(error.to_string().contains("appearance has 23 values"), "{error}");
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| d["frames"][1]["poses"][0]["appearance"][7] = json!(-0.5))
    });
    assert!(matches!(error, CacheError::OutOfRange { frame: 1, .. }), "{error}");
    assert!(error.to_string().contains("appearance bin 7"), "{error}");
}

#[test]
fn body_parameter_lengths() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| {
            d["frames"][1]["bodies"][0]["pose"].as_array_mut().unwrap().pop();
        })
    });
    assert!(
        matches!(
            error,
            CacheError::BodyParamLength { frame: 1, body: 0, param: "pose", found: 71, expected: 72, .. }
        ),
        "{error}"
    );
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| {
            d["frames"][2]["bodies"][1]["betas"].as_array_mut().unwrap().push(json!(0.0))
        })
    });
    assert!(
        matches!(error, CacheError::BodyParamLength { frame: 2, body: 1, param: "betas", found: 11, .. }),
        "{error}"
    );
}

#[test]
fn pose_index_out_of_range() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| d["frames"][0]["bodies"][1]["pose_index"] = json!(7))
    });
    assert!(matches!(error, CacheError::PoseIndex { frame: 0, body: 1, index: 7, poses: 2, .. }), "{error}");
}

#[test]
fn non_positive_camera_scale() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| d["frames"][3]["bodies"][0]["camera"]["s"] = json!(0.0))
    });
    assert!(matches!(error, CacheError::OutOfRange { frame: 3, .. }), "{error}");
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| {
            d["frames"][3]["bodies"][0]["camera"]["kind"] = json!("orthographic")
        })
    });
    assert!(matches!(error, CacheError::MalformedFrame { frame: 3, .. }), "{error}");
}

#[test]
fn inverted_bbox() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| {
            d["frames"][1]["instances"][0]["bbox"] = json!([30, 4, 8, 40])
        })
    });
    assert!(matches!(error, CacheError::OutOfRange { frame: 1, .. }), "{error}");
}

#[test]
fn depth_not_finite_or_out_of_range() {
    let mut depth = sample().depth.unwrap().to_owned();
    depth[[2, 1, 3]] = f32::NAN;
    let error = damaged(|p| write_npy(&p.join("depth.npy"), &depth));
    assert!(
        matches!(&error, CacheError::NonFinite { frame: 2, what, .. } if what.contains("(3, 1)")),
        "{error}"
    );
    let mut depth = sample().depth.unwrap().to_owned();
    depth[[1, 0, 0]] = -0.25;
    let error = damaged(|p| write_npy(&p.join("depth.npy"), &depth));
    assert!(matches!(error, CacheError::OutOfRange { frame: 1, value: -0.25, .. }), "{error}");
}

#[test]
fn depth_as_uint16_written_by_another_tool() {
    let depth = Array3::<u16>::from_shape_fn((T, 6, 8), |(t, y, x)| (t * 1000 + y * 100 + x) as u16);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    write_cache(&path, &sample(), DepthEncoding::F32).unwrap();
    write_npy(&path.join("depth.npy"), &depth);
    let back = read_cache(&path).unwrap().depth.unwrap();
    assert_eq!(back.frame(3)[[2, 1]], 3201.0 / 65535.0);
}

#[test]
fn big_endian_depth_is_read_into_memory() {
    // Another machine's numpy: the data cannot be viewed in place, so it is read and converted.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs");
    let obs = sample();
    write_cache(&path, &obs, DepthEncoding::F32).unwrap();
    let depth = obs.depth.as_ref().unwrap().to_owned();
    let dict = format!("{{'descr': '>f4', 'fortran_order': False, 'shape': ({T}, 6, 8), }}");
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    let padded = (10 + dict.len() + 1).div_ceil(64) * 64;
    bytes.extend_from_slice(&((padded - 10) as u16).to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes.resize(padded - 1, b' ');
    bytes.push(b'\n');
    for v in &depth {
        bytes.extend_from_slice(&v.to_be_bytes());
    }
    fs::write(path.join("depth.npy"), bytes).unwrap();
    let back = read_cache(&path).unwrap().depth.unwrap();
    assert!(!back.is_mapped());
    assert_eq!(back.to_owned(), depth);
}

#[test]
fn depth_of_the_wrong_type_or_rank() {
    let error = damaged(|p| write_npy(&p.join("depth.npy"), &Array3::<f64>::zeros((T, 6, 8))));
    assert!(
        matches!(&error, CacheError::BadArray { reason, .. } if reason.contains("float32 or uint16")),
        "{error}"
    );
    let error = damaged(|p| write_npy(&p.join("depth.npy"), &Array2::<f32>::zeros((T, 6))));
    assert!(
        matches!(&error, CacheError::BadArray { reason, .. } if reason.contains("2 dimensions")),
        "{error}"
    );
    let error = damaged(|p| write_npy(&p.join("masks.npy"), &Array3::<i32>::zeros((T, 6, 8))));
    assert!(matches!(&error, CacheError::BadArray { path, .. } if path.ends_with("masks.npy")), "{error}");
}

#[test]
fn truncated_npy() {
    let error = damaged(|p| {
        let bytes = fs::read(p.join("depth.npy")).unwrap();
        fs::write(p.join("depth.npy"), &bytes[..bytes.len() - 10]).unwrap();
    });
    assert!(matches!(&error, CacheError::BadArray { reason, .. } if reason.contains("truncated")), "{error}");
    let error = damaged(|p| fs::write(p.join("masks.npy"), b"not numpy").unwrap());
    assert!(matches!(error, CacheError::BadArray { .. }), "{error}");
}

#[test]
fn empty_grids_and_absurd_video_sizes_are_refused() {
    let error = damaged(|p| write_npy(&p.join("depth.npy"), &Array3::<f32>::zeros((T, 0, 8))));
    assert!(
        matches!(&error, CacheError::BadArray { reason, .. } if reason.contains("0x8: empty")),
        "{error}"
    );
    // Once "needs SMPL-regressor bodies" from deep in the fit.
    let error = damaged(|p| {
        edit_json(&p.join("meta.json"), |m| {
            m["width"] = json!(4_000_000_000u64);
            m["height"] = json!(4_000_000_000u64);
        })
    });
    assert!(matches!(&error, CacheError::InvalidMeta { field: "width", .. }), "{error}");
}

#[test]
fn a_small_npy_whose_header_claims_terabytes_is_refused_before_allocating() {
    // 1 KB on disk, (20, 10⁶, 10⁶) float32 in its header: 80 TB if believed.
    let error = damaged(|p| {
        let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (20, 1000000, 1000000), }";
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        let padded = format!("{dict:<117}\n");
        bytes.extend_from_slice(&(padded.len() as u16).to_le_bytes());
        bytes.extend_from_slice(padded.as_bytes());
        bytes.resize(1024, 0);
        fs::write(p.join("depth.npy"), bytes).unwrap();
    });
    assert!(
        matches!(&error, CacheError::BadArray { reason, .. } if reason.contains("80000000000000 bytes promised")),
        "{error}"
    );
}

#[test]
fn mask_label_without_an_instance() {
    let mut masks = sample().masks.unwrap().into_owned();
    masks[[3, 5, 5]] = 9;
    let error = damaged(|p| write_npy(&p.join("masks.npy"), &masks));
    assert!(matches!(error, CacheError::MaskLabel { frame: 3, label: 9, instances: 2, .. }), "{error}");
}

#[test]
fn error_frame_accessor() {
    let error = damaged(|p| {
        edit_json(&p.join("detections.json"), |d| d["frames"][2]["poses"][0]["score"] = json!(2.0))
    });
    assert_eq!(error.frame(), Some(2));
    assert_eq!(observe::FORMAT, "mocap-observations");
}
