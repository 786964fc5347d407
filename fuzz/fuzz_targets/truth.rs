//! The synthetic truth reader (gt.json) on arbitrary bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gt.json");
    std::fs::write(&path, bytes).unwrap();
    let _ = mocap::synth::Truth::read(&path);
});
