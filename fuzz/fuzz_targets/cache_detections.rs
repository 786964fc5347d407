//! The observation cache reader with a valid meta.json and arbitrary detections.json.
#![no_main]
use libfuzzer_sys::fuzz_target;

const META: &str = r#"{"format": "mocap-observations", "version": 1, "num_frames": 2, "width": 64, "height": 48, "fps": 10.0, "intrinsics": null, "keypoints": "coco17", "models": {"depth": null, "pose2d": null, "regressor": null, "segment": null}}"#;

fuzz_target!(|bytes: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("meta.json"), META).unwrap();
    std::fs::write(dir.path().join("detections.json"), bytes).unwrap();
    let _ = mocap::observe::read_cache(dir.path());
});
