//! Encoding RGB8 frames as an H.264 MP4 through FFmpeg's libraries (libx264, as Debian's FFmpeg
//! has it): yuv420p, constant quality (CRF 20), the `fast` preset, the index at the front of the
//! file so players start at once. The caller decides where the file goes; a failed or unfinished
//! encoder leaves a file that is not a valid video, so write into a staging place and rename.

use std::path::{Path, PathBuf};

use ffmpeg_next as ff;
use image::RgbImage;

use super::VideoError;

/// An H.264 encoder writing one MP4 file, frame by frame.
pub struct Encoder {
    path: PathBuf,
    output: ff::format::context::Output,
    encoder: ff::encoder::Video,
    scaler: ff::software::scaling::Context,
    rgb: ff::frame::Video,
    yuv: ff::frame::Video,
    encoder_time_base: ff::Rational,
    stream_time_base: ff::Rational,
    width: u32,
    height: u32,
    frames: i64,
}

impl Encoder {
    /// Starts `path` (an .mp4) for `width`×`height` frames (both even) at `fps`.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self, VideoError> {
        super::init_ffmpeg();
        let fail = |what: &str, source: Option<ff::Error>| VideoError::Encode {
            path: path.to_owned(),
            what: what.to_owned(),
            source,
        };
        if width == 0 || height == 0 || width % 2 == 1 || height % 2 == 1 {
            return Err(fail(
                &format!("{width}x{height} is not an even size (H.264 in yuv420p needs one)"),
                None,
            ));
        }
        if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
            return Err(fail(&format!("{fps} is not a frame rate"), None));
        }
        let mut output =
            ff::format::output_as(&path, "mp4").map_err(|e| fail("cannot create the file", Some(e)))?;
        let codec = ff::encoder::find_by_name("libx264").ok_or_else(|| {
            fail("this FFmpeg has no libx264 encoder (install Debian's ffmpeg libraries)", None)
        })?;
        let global_header = output.format().flags().contains(ff::format::Flags::GLOBAL_HEADER);
        let frame_rate = ff::Rational::from(fps);
        let encoder_time_base = frame_rate.invert();
        let mut stream = output.add_stream(codec).map_err(|e| fail("cannot add a video stream", Some(e)))?;
        let mut settings = ff::codec::context::Context::new_with_codec(codec)
            .encoder()
            .video()
            .map_err(|e| fail("cannot set up libx264", Some(e)))?;
        settings.set_width(width);
        settings.set_height(height);
        settings.set_format(ff::format::Pixel::YUV420P);
        settings.set_time_base(encoder_time_base);
        settings.set_frame_rate(Some(frame_rate));
        if global_header {
            settings.set_flags(ff::codec::Flags::GLOBAL_HEADER);
        }
        let mut options = ff::Dictionary::new();
        options.set("preset", "fast");
        options.set("crf", "20");
        let encoder =
            settings.open_as_with(codec, options).map_err(|e| fail("cannot open libx264", Some(e)))?;
        stream.set_parameters(&encoder);
        stream.set_time_base(encoder_time_base);
        let mut muxer_options = ff::Dictionary::new();
        muxer_options.set("movflags", "+faststart");
        output.write_header_with(muxer_options).map_err(|e| fail("cannot write the header", Some(e)))?;
        let stream_time_base = output.stream(0).expect("the stream just added").time_base();
        let scaler = ff::software::scaling::Context::get(
            ff::format::Pixel::RGB24,
            width,
            height,
            ff::format::Pixel::YUV420P,
            width,
            height,
            ff::software::scaling::Flags::BILINEAR,
        )
        .map_err(|e| fail("cannot convert RGB to yuv420p", Some(e)))?;
        Ok(Self {
            path: path.to_owned(),
            output,
            encoder,
            scaler,
            rgb: ff::frame::Video::new(ff::format::Pixel::RGB24, width, height),
            yuv: ff::frame::Video::new(ff::format::Pixel::YUV420P, width, height),
            encoder_time_base,
            stream_time_base,
            width,
            height,
            frames: 0,
        })
    }

    /// Encodes the next frame (the encoder's size).
    pub fn push(&mut self, image: &RgbImage) -> Result<(), VideoError> {
        if image.dimensions() != (self.width, self.height) {
            return Err(self.error(&format!(
                "a {}x{} frame in a {}x{} video",
                image.width(),
                image.height(),
                self.width,
                self.height
            )));
        }
        let row = 3 * self.width as usize;
        let stride = self.rgb.stride(0);
        let data = self.rgb.data_mut(0);
        for (y, line) in image.as_raw().chunks_exact(row).enumerate() {
            data[y * stride..y * stride + row].copy_from_slice(line);
        }
        self.scaler.run(&self.rgb, &mut self.yuv).map_err(|e| self.ff_error("cannot convert a frame", e))?;
        self.yuv.set_pts(Some(self.frames));
        self.frames += 1;
        self.encoder.send_frame(&self.yuv).map_err(|e| self.ff_error("cannot encode a frame", e))?;
        self.drain()
    }

    /// Flushes the encoder and completes the file.
    pub fn finish(mut self) -> Result<PathBuf, VideoError> {
        self.encoder.send_eof().map_err(|e| self.ff_error("cannot flush the encoder", e))?;
        self.drain()?;
        self.output.write_trailer().map_err(|e| self.ff_error("cannot finish the file", e))?;
        Ok(self.path)
    }

    fn drain(&mut self) -> Result<(), VideoError> {
        let mut packet = ff::Packet::empty();
        while self.encoder.receive_packet(&mut packet).is_ok() {
            packet.set_stream(0);
            // Every frame lasts one frame time; libx264 leaves it unset, and without it the last
            // frame has no duration and players read the rate off as N/(N−1) of the real one.
            if packet.duration() == 0 {
                packet.set_duration(1);
            }
            packet.rescale_ts(self.encoder_time_base, self.stream_time_base);
            packet
                .write_interleaved(&mut self.output)
                .map_err(|e| self.ff_error("cannot write a packet", e))?;
        }
        Ok(())
    }

    fn error(&self, what: &str) -> VideoError {
        VideoError::Encode { path: self.path.clone(), what: what.to_owned(), source: None }
    }

    fn ff_error(&self, what: &str, source: ff::Error) -> VideoError {
        VideoError::Encode { path: self.path.clone(), what: what.to_owned(), source: Some(source) }
    }
}
