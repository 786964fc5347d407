use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong while reading a video. Each variant names the file; decoding
/// errors also name the frame (0-based, in presentation order) at which decoding stopped.
#[derive(Debug, Error)]
pub enum VideoError {
    #[error("{}: no such file", path.display())]
    NotFound { path: PathBuf },

    #[error("{}: cannot open as a video", path.display())]
    Open {
        path: PathBuf,
        #[source]
        source: ffmpeg_next::Error,
    },

    #[error("{}: the file has no video stream", path.display())]
    NoVideoStream { path: PathBuf },

    #[error("{}: no decoder for the video codec {codec:?} in this FFmpeg build", path.display())]
    UnsupportedCodec { path: PathBuf, codec: String },

    #[error("{}: cannot tell the frame rate (the stream gives none); pass it explicitly", path.display())]
    UnknownFrameRate { path: PathBuf },

    #[error("{}: frame {frame}: cannot decode", path.display())]
    Decode {
        path: PathBuf,
        frame: usize,
        #[source]
        source: ffmpeg_next::Error,
    },

    #[error(
        "{}: frame {frame}: the video ends early (truncated or corrupt): the container promised {expected} frames",
        path.display()
    )]
    Truncated {
        path: PathBuf,
        /// The first frame that could not be decoded, i.e. the number decoded.
        frame: usize,
        expected: u64,
    },

    #[error("{}: frame {frame}: cannot convert {format} {width}x{height} to RGB", path.display())]
    Convert {
        path: PathBuf,
        frame: usize,
        format: String,
        width: u32,
        height: u32,
        #[source]
        source: ffmpeg_next::Error,
    },

    #[error("invalid decode option: {0}")]
    InvalidOption(String),

    #[error("{}: cannot encode the video: {what}", path.display())]
    Encode {
        path: PathBuf,
        what: String,
        #[source]
        source: Option<ffmpeg_next::Error>,
    },
}

impl VideoError {
    /// The frame at which decoding failed, for errors that happen mid-stream.
    pub fn frame(&self) -> Option<usize> {
        match self {
            Self::Decode { frame, .. } | Self::Truncated { frame, .. } | Self::Convert { frame, .. } => {
                Some(*frame)
            }
            _ => None,
        }
    }
}
