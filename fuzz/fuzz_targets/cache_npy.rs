//! The observation cache reader with arbitrary depth.npy and masks.npy beside a valid meta.json
//! and detections.json. The input is a little-endian u32 length, that many bytes of depth.npy,
//! then masks.npy.
#![no_main]
use libfuzzer_sys::fuzz_target;

const META: &str = r#"{"format": "mocap-observations", "version": 1, "num_frames": 2, "width": 64, "height": 48, "fps": 10.0, "intrinsics": null, "keypoints": "coco17", "models": {"depth": null, "pose2d": null, "regressor": null, "segment": null}}"#;
const DETECTIONS: &str = r#"{"frames": [{"poses": [], "bodies": [], "instances": []}, {"poses": [], "bodies": [], "instances": []}]}"#;

fuzz_target!(|bytes: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("meta.json"), META).unwrap();
    std::fs::write(dir.path().join("detections.json"), DETECTIONS).unwrap();
    let Some((length, rest)) = bytes.split_first_chunk::<4>() else { return };
    let (depth, masks) = rest.split_at((u32::from_le_bytes(*length) as usize).min(rest.len()));
    std::fs::write(dir.path().join("depth.npy"), depth).unwrap();
    if !masks.is_empty() {
        std::fs::write(dir.path().join("masks.npy"), masks).unwrap();
    }
    let _ = mocap::observe::read_cache(dir.path());
});
