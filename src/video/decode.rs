//! Streaming decode to upright RGB8 frames.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use ffmpeg_next as ff;
use image::RgbImage;

use super::VideoError;
use super::probe::{display_rotation_deg, frame_rate, open_input, read_packet};

/// Which frames to deliver and at what size.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DecodeOptions {
    pub range: FrameRange,
    /// Deliver every `stride`-th frame of the range, starting with its first (1 = every frame).
    pub stride: usize,
    pub size: WorkingSize,
    /// Apply the display rotation stored in the file (on by default).
    pub ignore_rotation: bool,
}

impl DecodeOptions {
    pub fn new() -> Self {
        Self { stride: 1, ..Self::default() }
    }

    pub fn validate(&self) -> Result<(), VideoError> {
        if self.stride == 0 {
            return Err(VideoError::InvalidOption("the frame stride must be at least 1".into()));
        }
        self.range.validate()?;
        self.size.validate()
    }

    /// Whether the frame with this index (0-based, presentation order) is delivered.
    pub fn selects(&self, index: usize) -> bool {
        index >= self.range.start
            && self.range.end.is_none_or(|end| index < end)
            && (index - self.range.start).is_multiple_of(self.stride.max(1))
    }
}

/// A half-open range of frame indices, `start:end` on the command line (either side optional).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameRange {
    pub start: usize,
    /// Exclusive; `None` = to the end of the video.
    pub end: Option<usize>,
}

impl FrameRange {
    fn validate(&self) -> Result<(), VideoError> {
        match self.end {
            Some(end) if end <= self.start => {
                Err(VideoError::InvalidOption(format!("the frame range {}:{end} is empty", self.start)))
            }
            _ => Ok(()),
        }
    }
}

impl FromStr for FrameRange {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (start, end) = s
            .split_once(':')
            .ok_or_else(|| format!("expected START:END (either may be left out), got {s:?}"))?;
        let parse = |v: &str| -> Result<Option<usize>, String> {
            let v = v.trim();
            if v.is_empty() {
                return Ok(None);
            }
            v.parse::<usize>().map(Some).map_err(|_| format!("{v:?} is not a frame index"))
        };
        let range = Self { start: parse(start)?.unwrap_or(0), end: parse(end)? };
        range.validate().map_err(|e| e.to_string())?;
        Ok(range)
    }
}

/// The size frames are delivered at (after rotation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum WorkingSize {
    #[default]
    Original,
    /// A fraction of the displayed size, each side rounded and at least 1 px (the reference
    /// works at 0.125).
    Scale(f64),
    /// Exactly this width and height.
    Exact(u32, u32),
}

/// The largest working size mocap decodes to, per side (8K video): larger frames are refused with
/// a clear error rather than left to allocate gigabytes per frame.
pub const MAX_WORKING_SIDE: u32 = 8192;

impl WorkingSize {
    fn validate(&self) -> Result<(), VideoError> {
        match *self {
            Self::Scale(s) if !(s.is_finite() && s > 0.0 && s <= 16.0) => {
                Err(VideoError::InvalidOption(format!("the scale must be in (0, 16], got {s}")))
            }
            Self::Exact(w, h) if w == 0 || h == 0 => {
                Err(VideoError::InvalidOption(format!("the size {w}x{h} is empty")))
            }
            Self::Exact(w, h) if w > MAX_WORKING_SIDE || h > MAX_WORKING_SIDE => {
                Err(VideoError::InvalidOption(format!(
                    "the size {w}x{h} is larger than {MAX_WORKING_SIDE} px a side"
                )))
            }
            _ => Ok(()),
        }
    }

    /// The delivered size for a video displayed at `width` × `height`.
    pub fn resolve(&self, width: u32, height: u32) -> (u32, u32) {
        match *self {
            Self::Original => (width, height),
            Self::Scale(s) => {
                let side = |v: u32| ((f64::from(v) * s).round() as u32).max(1);
                (side(width), side(height))
            }
            Self::Exact(w, h) => (w, h),
        }
    }
}

/// One decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// 0-based index in presentation order over the whole video (not within the range).
    pub index: usize,
    /// Presentation time in seconds from the start of the stream.
    pub time_s: f64,
    /// Upright RGB8 pixels at the working size.
    pub image: RgbImage,
}

/// An iterator over the selected frames of a video, decoding as it goes.
///
/// After an error the iterator ends. When a file is damaged part-way, every frame before the
/// damage is delivered first, then the error naming the first frame that could not be decoded.
pub struct Decoder {
    path: PathBuf,
    input: ff::format::context::Input,
    stream_index: usize,
    decoder: ff::decoder::Video,
    options: DecodeOptions,
    time_base: f64,
    start_pts: i64,
    fps: f64,
    rotation_deg: u32,
    /// Delivered size before rotation, i.e. what the scaler produces.
    scaled_size: (u32, u32),
    /// Size after rotation.
    output_size: (u32, u32),
    scaler: Option<Scaler>,
    /// Frame count the container promised (0 = unknown), to detect truncated files.
    expected_frames: u64,
    /// Frames decoded so far, the index of the next one.
    decoded: usize,
    frame: ff::frame::Video,
    rgb: ff::frame::Video,
    state: State,
    /// An error met while reading packets, reported once the frames before it are out.
    pending: Option<VideoError>,
}

struct Scaler {
    context: ff::software::scaling::Context,
    input: (ff::format::Pixel, u32, u32),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Reading,
    Draining,
    Done,
}

impl Decoder {
    pub fn open(path: &Path, options: DecodeOptions) -> Result<Self, VideoError> {
        options.validate()?;
        let input = open_input(path)?;
        let stream = input
            .streams()
            .best(ff::media::Type::Video)
            .ok_or_else(|| VideoError::NoVideoStream { path: path.to_owned() })?;
        let stream_index = stream.index();
        let fps =
            frame_rate(&stream).ok_or_else(|| VideoError::UnknownFrameRate { path: path.to_owned() })?;
        let stored_rotation_deg = display_rotation_deg(&stream);
        let mut context = ff::codec::context::Context::from_parameters(stream.parameters())
            .map_err(|source| VideoError::Open { path: path.to_owned(), source })?;
        // Frame and slice threads: decoding runs on all cores without changing the output.
        context.set_threading(ff::codec::threading::Config {
            kind: ff::codec::threading::Type::Frame,
            count: 0,
            ..Default::default()
        });
        let decoder = context.decoder().video().map_err(|_| VideoError::UnsupportedCodec {
            path: path.to_owned(),
            codec: stream.parameters().id().name().to_owned(),
        })?;
        let time_base = f64::from(stream.time_base());
        let start_pts = if stream.start_time() == ff::ffi::AV_NOPTS_VALUE { 0 } else { stream.start_time() };
        let expected_frames = u64::try_from(stream.frames()).unwrap_or(0);

        let rotation_deg = if options.ignore_rotation { 0 } else { stored_rotation_deg };
        let (cw, ch) = (decoder.width(), decoder.height());
        let displayed = if rotation_deg % 180 == 90 { (ch, cw) } else { (cw, ch) };
        let output_size = options.size.resolve(displayed.0, displayed.1);
        if output_size.0 > MAX_WORKING_SIDE || output_size.1 > MAX_WORKING_SIDE {
            return Err(VideoError::InvalidOption(format!(
                "frames of {}x{} are larger than {MAX_WORKING_SIDE} px a side: choose a smaller --scale or --size",
                output_size.0, output_size.1
            )));
        }
        let scaled_size = if rotation_deg % 180 == 90 { (output_size.1, output_size.0) } else { output_size };

        Ok(Self {
            path: path.to_owned(),
            input,
            stream_index,
            decoder,
            options,
            time_base,
            start_pts,
            fps,
            rotation_deg,
            scaled_size,
            output_size,
            scaler: None,
            expected_frames,
            decoded: 0,
            frame: ff::frame::Video::empty(),
            rgb: ff::frame::Video::empty(),
            state: State::Reading,
            pending: None,
        })
    }

    /// The size of the delivered frames (after rotation and scaling).
    pub fn output_size(&self) -> (u32, u32) {
        self.output_size
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The rotation applied to every frame (counter-clockwise degrees).
    pub fn rotation_deg(&self) -> u32 {
        self.rotation_deg
    }

    fn past_range(&self) -> bool {
        self.options.range.end.is_some_and(|end| self.decoded >= end)
    }

    /// Feeds the decoder one packet of our stream, or the end-of-stream signal.
    fn feed(&mut self) -> Result<(), VideoError> {
        loop {
            match read_packet(&mut self.input) {
                Ok(packet) if packet.stream() != self.stream_index => continue,
                Ok(packet) => {
                    return match self.decoder.send_packet(&packet) {
                        // A damaged packet the decoder refuses: that frame is lost, the stream is
                        // not.
                        Ok(()) | Err(ff::Error::InvalidData) => Ok(()),
                        Err(source) => Err(self.decode_error(source)),
                    };
                }
                Err(ff::Error::Eof) => break,
                // The demuxer resynchronises past a damaged packet on the next read.
                Err(ff::Error::InvalidData) => continue,
                Err(source) => {
                    // Read errors are sticky in libavformat: stop reading, but let the frames
                    // already in the decoder out before reporting.
                    self.pending = Some(self.decode_error(source));
                    break;
                }
            }
        }
        self.state = State::Draining;
        self.decoder.send_eof().map_err(|source| self.decode_error(source))
    }

    fn decode_error(&self, source: ff::Error) -> VideoError {
        VideoError::Decode { path: self.path.clone(), frame: self.decoded, source }
    }

    /// What to report once the decoder has nothing left.
    fn finish(&mut self) -> Option<VideoError> {
        self.state = State::Done;
        if let Some(error) = self.pending.take() {
            return Some(error);
        }
        let wanted_more = self.options.range.end.is_none_or(|end| end > self.decoded);
        if wanted_more && self.expected_frames > self.decoded as u64 {
            return Some(VideoError::Truncated {
                path: self.path.clone(),
                frame: self.decoded,
                expected: self.expected_frames,
            });
        }
        None
    }

    fn convert(&mut self, index: usize) -> Result<Frame, VideoError> {
        let (format, width, height) = (self.frame.format(), self.frame.width(), self.frame.height());
        let convert_error = |source| VideoError::Convert {
            path: self.path.clone(),
            frame: index,
            format: format!("{format:?}").to_lowercase(),
            width,
            height,
            source,
        };
        // The scaler is rebuilt if the stream changes size or format mid-way (it can).
        if self.scaler.as_ref().is_none_or(|s| s.input != (format, width, height)) {
            let context = ff::software::scaling::Context::get(
                format,
                width,
                height,
                ff::format::Pixel::RGB24,
                self.scaled_size.0,
                self.scaled_size.1,
                ff::software::scaling::Flags::BICUBIC
                    | ff::software::scaling::Flags::ACCURATE_RND
                    | ff::software::scaling::Flags::FULL_CHR_H_INT,
            )
            .map_err(convert_error)?;
            self.scaler = Some(Scaler { context, input: (format, width, height) });
        }
        let scaler = self.scaler.as_mut().expect("scaler was just created");
        scaler.context.run(&self.frame, &mut self.rgb).map_err(convert_error)?;

        // Copy out of FFmpeg's padded rows into a tight buffer.
        let (w, h) = self.scaled_size;
        let stride = self.rgb.stride(0);
        let row = 3 * w as usize;
        let plane = self.rgb.data(0);
        let mut pixels = Vec::with_capacity(row * h as usize);
        for y in 0..h as usize {
            pixels.extend_from_slice(&plane[y * stride..y * stride + row]);
        }
        let upright = RgbImage::from_raw(w, h, pixels).expect("buffer holds w*h*3 bytes");
        let image = match self.rotation_deg {
            90 => image::imageops::rotate270(&upright),
            180 => image::imageops::rotate180(&upright),
            270 => image::imageops::rotate90(&upright),
            _ => upright,
        };

        let time_s = match self.frame.timestamp().or(self.frame.pts()) {
            Some(pts) => (pts - self.start_pts) as f64 * self.time_base,
            None => index as f64 / self.fps,
        };
        Ok(Frame { index, time_s, image })
    }
}

impl Iterator for Decoder {
    type Item = Result<Frame, VideoError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.state == State::Done {
                return None;
            }
            if self.past_range() {
                self.state = State::Done;
                return None;
            }
            match self.decoder.receive_frame(&mut self.frame) {
                Ok(()) => {
                    let index = self.decoded;
                    self.decoded += 1;
                    if self.options.selects(index) {
                        let frame = self.convert(index);
                        if frame.is_err() {
                            self.state = State::Done;
                        }
                        return Some(frame);
                    }
                }
                Err(ff::Error::Other { errno: ff::util::error::EAGAIN }) if self.state == State::Reading => {
                    if let Err(error) = self.feed() {
                        self.state = State::Done;
                        return Some(Err(error));
                    }
                }
                Err(ff::Error::Eof | ff::Error::Other { errno: ff::util::error::EAGAIN }) => {
                    return self.finish().map(Err);
                }
                Err(source) => {
                    self.state = State::Done;
                    return Some(Err(self.decode_error(source)));
                }
            }
        }
    }
}
