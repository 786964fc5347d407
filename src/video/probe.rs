//! What a video file holds, read from its container and stream headers (and, where the container
//! keeps no frame count, from one pass over its packets).

use std::path::{Path, PathBuf};

use ffmpeg_next as ff;
use serde::Serialize;

use super::{VideoError, init_ffmpeg};

/// The streams, size, timing and orientation of a video file. Sizes are as displayed, i.e. after
/// the rotation in the file's display matrix.
#[derive(Debug, Clone, Serialize)]
pub struct VideoInfo {
    pub path: PathBuf,
    /// Container format, e.g. "matroska,webm".
    pub container: String,
    pub streams: Vec<StreamInfo>,
    /// Index (among all streams) of the video stream mocap reads: FFmpeg's "best" one.
    pub video_stream: usize,
    pub codec: String,
    pub pixel_format: String,
    /// Width and height as stored in the stream, before rotation.
    pub coded_width: u32,
    pub coded_height: u32,
    /// Width and height as displayed (and as mocap delivers frames).
    pub width: u32,
    pub height: u32,
    /// Counter-clockwise rotation, in degrees (0, 90, 180 or 270), that turns a stored frame into
    /// the displayed one: ffprobe's "rotation". mocap applies it to every frame.
    pub rotation_deg: u32,
    pub fps: f64,
    /// The stream's time base as (numerator, denominator) seconds.
    pub time_base: (i32, i32),
    pub frame_count: u64,
    pub frame_count_source: FrameCountSource,
    pub duration_s: f64,
}

/// Where [`VideoInfo::frame_count`] came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameCountSource {
    /// The container's index says so (mp4, avi).
    Container,
    /// The container keeps no count (Matroska): the video packets were counted.
    Counted,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StreamKind {
    Video,
    Audio,
    Subtitle,
    Data,
    Attachment,
    Unknown,
}

/// One stream of the container, for `mocap info`.
#[derive(Debug, Clone, Serialize)]
pub struct StreamInfo {
    pub index: usize,
    pub kind: StreamKind,
    pub codec: String,
    /// Video streams: coded size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub size: Option<(u32, u32)>,
    /// Audio streams: sample rate in Hz and channel count.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample_rate: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub channels: Option<u16>,
}

/// Reads a video's headers. Only a container without a frame count (Matroska) is read further, one
/// pass over its packets without decoding them.
pub fn probe(path: &Path) -> Result<VideoInfo, VideoError> {
    let input = open_input(path)?;
    let stream = input
        .streams()
        .best(ff::media::Type::Video)
        .ok_or_else(|| VideoError::NoVideoStream { path: path.to_owned() })?;
    let video_stream = stream.index();
    let decoder = video_decoder(path, &stream)?;

    let fps = frame_rate(&stream).ok_or_else(|| VideoError::UnknownFrameRate { path: path.to_owned() })?;
    let time_base = stream.time_base();
    let rotation_deg = display_rotation_deg(&stream);
    let (coded_width, coded_height) = (decoder.width(), decoder.height());
    let (width, height) =
        if rotation_deg % 180 == 90 { (coded_height, coded_width) } else { (coded_width, coded_height) };

    let streams = input.streams().map(|s| stream_info(&s)).collect();
    let container = input.format().name().to_owned();
    let codec = decoder.id().name().to_owned();
    let pixel_format = pixel_format_name(decoder.format());
    let stream_duration_s = (stream.duration() > 0).then(|| stream.duration() as f64 * f64::from(time_base));
    let container_duration_s =
        (input.duration() > 0).then(|| input.duration() as f64 / f64::from(ff::ffi::AV_TIME_BASE));
    let declared_frames = u64::try_from(stream.frames()).unwrap_or(0);
    drop(decoder);
    drop(input);

    let (frame_count, frame_count_source) = if declared_frames > 0 {
        (declared_frames, FrameCountSource::Container)
    } else {
        (count_packets(path, video_stream)?, FrameCountSource::Counted)
    };
    let duration_s = stream_duration_s.or(container_duration_s).unwrap_or(frame_count as f64 / fps);

    Ok(VideoInfo {
        path: path.to_owned(),
        container,
        streams,
        video_stream,
        codec,
        pixel_format,
        coded_width,
        coded_height,
        width,
        height,
        rotation_deg,
        fps,
        time_base: (time_base.numerator(), time_base.denominator()),
        frame_count,
        frame_count_source,
        duration_s,
    })
}

pub(super) fn open_input(path: &Path) -> Result<ff::format::context::Input, VideoError> {
    init_ffmpeg();
    if !path.exists() {
        return Err(VideoError::NotFound { path: path.to_owned() });
    }
    ff::format::input(path).map_err(|source| VideoError::Open { path: path.to_owned(), source })
}

fn video_decoder(path: &Path, stream: &ff::format::stream::Stream) -> Result<ff::decoder::Video, VideoError> {
    let unsupported = || VideoError::UnsupportedCodec {
        path: path.to_owned(),
        codec: stream.parameters().id().name().to_owned(),
    };
    let context = ff::codec::context::Context::from_parameters(stream.parameters())
        .map_err(|source| VideoError::Open { path: path.to_owned(), source })?;
    if ff::decoder::find(stream.parameters().id()).is_none() {
        return Err(unsupported());
    }
    context.decoder().video().map_err(|_| unsupported())
}

/// The average frame rate, else the stream's base rate. Variable-frame-rate files are treated as
/// constant at their average rate: frame times still come from the timestamps.
pub(super) fn frame_rate(stream: &ff::format::stream::Stream) -> Option<f64> {
    [stream.avg_frame_rate(), stream.rate()]
        .into_iter()
        .find(|r| r.numerator() > 0 && r.denominator() > 0)
        .map(f64::from)
}

/// The counter-clockwise display rotation, snapped to a multiple of 90°. The display matrix (what
/// FFmpeg's own tools honour) wins over the legacy "rotate" tag (clockwise degrees).
pub(super) fn display_rotation_deg(stream: &ff::format::stream::Stream) -> u32 {
    let from_matrix = stream.side_data().find_map(|side| {
        if side.kind() != ff::codec::packet::side_data::Type::DisplayMatrix || side.data().len() < 36 {
            return None;
        }
        let data = side.data();
        let matrix: [i32; 9] = std::array::from_fn(|i| {
            i32::from_ne_bytes([data[4 * i], data[4 * i + 1], data[4 * i + 2], data[4 * i + 3]])
        });
        // SAFETY: av_display_rotation_get only reads the nine int32 values of the matrix.
        let degrees = unsafe { ff::ffi::av_display_rotation_get(matrix.as_ptr()) };
        degrees.is_finite().then_some(degrees)
    });
    let from_tag = || {
        stream.metadata().get("rotate").and_then(|v| v.trim().parse::<f64>().ok()).map(|clockwise| -clockwise)
    };
    let Some(degrees) = from_matrix.or_else(from_tag) else {
        return 0;
    };
    let quarter_turns = (degrees / 90.0).round();
    if (degrees - 90.0 * quarter_turns).abs() > 1.0 {
        // An odd angle: FFmpeg's tools ignore it too rather than resample the image.
        log::warn!("ignoring a display rotation of {degrees:.1}° (not a multiple of 90°)");
        return 0;
    }
    (quarter_turns as i64).rem_euclid(4) as u32 * 90
}

/// The next packet of any stream. A new packet every time: `av_read_frame` does not release what
/// the packet it is given still holds, so reading into one packet over and over leaks each
/// packet's buffer (found by the video fuzz target's leak checker; `tests/video.rs` runs valgrind).
pub(super) fn read_packet(input: &mut ff::format::context::Input) -> Result<ff::Packet, ff::Error> {
    let mut packet = ff::Packet::empty();
    packet.read(input).map(|()| packet)
}

fn count_packets(path: &Path, video_stream: usize) -> Result<u64, VideoError> {
    let mut input = open_input(path)?;
    let mut count = 0u64;
    loop {
        match read_packet(&mut input) {
            Ok(packet) => count += u64::from(packet.stream() == video_stream),
            Err(ff::Error::Eof) => return Ok(count),
            // A damaged packet is skipped by the demuxer on the next read; keep counting.
            Err(ff::Error::InvalidData) => continue,
            Err(source) => {
                return Err(VideoError::Decode { path: path.to_owned(), frame: count as usize, source });
            }
        }
    }
}

fn stream_info(stream: &ff::format::stream::Stream) -> StreamInfo {
    let params = stream.parameters();
    let kind = match params.medium() {
        ff::media::Type::Video => StreamKind::Video,
        ff::media::Type::Audio => StreamKind::Audio,
        ff::media::Type::Subtitle => StreamKind::Subtitle,
        ff::media::Type::Data => StreamKind::Data,
        ff::media::Type::Attachment => StreamKind::Attachment,
        _ => StreamKind::Unknown,
    };
    let mut info = StreamInfo {
        index: stream.index(),
        kind,
        codec: params.id().name().to_owned(),
        size: None,
        sample_rate: None,
        channels: None,
    };
    if let Ok(context) = ff::codec::context::Context::from_parameters(params) {
        match kind {
            StreamKind::Video => {
                if let Ok(video) = context.decoder().video() {
                    info.size = Some((video.width(), video.height()));
                }
            }
            StreamKind::Audio => {
                if let Ok(audio) = context.decoder().audio() {
                    info.sample_rate = Some(audio.rate());
                    info.channels = Some(audio.channels());
                }
            }
            _ => {}
        }
    }
    info
}

fn pixel_format_name(format: ff::format::Pixel) -> String {
    format.descriptor().map(|d| d.name().to_owned()).unwrap_or_else(|| "unknown".to_owned())
}
