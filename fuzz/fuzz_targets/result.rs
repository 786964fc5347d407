//! result.json readers on arbitrary bytes: an error or a result, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("result.json");
    std::fs::write(&path, bytes).unwrap();
    let _ = mocap::export::CaptureResult::read(&path);
});
