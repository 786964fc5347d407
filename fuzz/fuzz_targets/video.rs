//! The video front end (probe, then decode the first frames at a small working size) on
//! arbitrary files: an error or frames, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mocap::video::{DecodeOptions, Decoder, WorkingSize};

/// Enough frames to pass the decoder's start-up and its first reference frames.
const FRAMES: usize = 4;

fuzz_target!(|bytes: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    // No extension: the container is found from the bytes, as for a misnamed file.
    let path = dir.path().join("input");
    std::fs::write(&path, bytes).unwrap();
    let _ = mocap::video::probe(&path);
    let options = DecodeOptions { size: WorkingSize::Exact(32, 24), ..DecodeOptions::new() };
    let Ok(decoder) = Decoder::open(&path, options) else { return };
    for frame in decoder.take(FRAMES) {
        if frame.is_err() {
            break;
        }
    }
});
