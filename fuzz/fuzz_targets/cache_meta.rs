//! The observation cache reader with an arbitrary meta.json beside a valid detections.json.
#![no_main]
use libfuzzer_sys::fuzz_target;

const DETECTIONS: &str = r#"{"frames": [{"poses": [], "bodies": [], "instances": []}, {"poses": [], "bodies": [], "instances": []}]}"#;

fuzz_target!(|bytes: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("meta.json"), bytes).unwrap();
    std::fs::write(dir.path().join("detections.json"), DETECTIONS).unwrap();
    let _ = mocap::observe::read_cache(dir.path());
});
