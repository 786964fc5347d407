//! Video input and output: probing a file, streaming its frames as RGB8 images, the camera
//! intrinsics that go with them, and encoding RGB8 frames as H.264 (the overlay video).
//!
//! Frames are decoded lazily by [`Decoder`], an iterator that holds only what FFmpeg's decoder
//! needs, so a long video never sits in memory. Every frame is delivered upright: a display
//! rotation stored in the file (phone videos) is applied, and sizes reported by [`probe`] are the
//! displayed ones.

mod camera;
mod decode;
mod encode;
mod error;
mod probe;

pub use camera::{Intrinsics, IntrinsicsSource, IntrinsicsSpec};
pub use decode::{DecodeOptions, Decoder, Frame, FrameRange, MAX_WORKING_SIDE, WorkingSize};
pub use encode::Encoder;
pub use error::VideoError;
pub use probe::{FrameCountSource, StreamInfo, StreamKind, VideoInfo, probe};

use std::sync::Once;

/// Initialises FFmpeg once per process and silences its own logging: mocap reports errors itself,
/// with the file and frame, instead of letting libav print to stderr. `-vvv` turns libav's
/// warnings back on through [`set_ffmpeg_log_verbose`].
pub(crate) fn init_ffmpeg() {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        // `init` only registers devices and the network layer; it cannot fail on FFmpeg >= 4.
        let _ = ffmpeg_next::init();
        ffmpeg_next::util::log::set_level(ffmpeg_next::util::log::Level::Quiet);
    });
}

/// Lets libav print its own warnings (for debugging a file FFmpeg struggles with).
pub fn set_ffmpeg_log_verbose(verbose: bool) {
    init_ffmpeg();
    let level =
        if verbose { ffmpeg_next::util::log::Level::Warning } else { ffmpeg_next::util::log::Level::Quiet };
    ffmpeg_next::util::log::set_level(level);
}
