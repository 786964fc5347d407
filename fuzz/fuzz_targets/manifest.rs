//! The model manifest parser on arbitrary text: an error or a manifest, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let _ = mocap::perceive::Manifest::parse(text, std::path::Path::new("fuzz.toml"));
});
