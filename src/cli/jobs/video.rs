//! `mocap info`: a video's streams, size, rate, count, rotation and assumed intrinsics, and with
//! `--verify` how many of the selected frames decode cleanly.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};

use mocap::video::{
    self, DecodeOptions, Decoder, FrameCountSource, Intrinsics, IntrinsicsSource, StreamKind, VideoInfo,
};

use crate::cli::config::{InfoJob, Verbosity};
use crate::cli::progress::progress_bar;

pub fn info(job: &InfoJob, verbosity: Verbosity) -> Result<()> {
    let info = video::probe(&job.video)?;
    let (intrinsics, source) = job.intrinsics.resolve(info.width, info.height);
    let mut verified = job.verify.map(|options| verify(&job.video, &info, options, verbosity));

    let mut out = std::io::stdout().lock();
    if job.json {
        let mut value = serde_json::to_value(&info).context("serialising the video info")?;
        value["intrinsics"] = serde_json::to_value(intrinsics)?;
        value["intrinsics_source"] = serde_json::to_value(source)?;
        if let Some(report) = &verified {
            value["verify"] = serde_json::json!({
                "decoded_frames": report.frames,
                "first_frame": report.first,
                "last_frame": report.last,
                "size": report.size,
                "seconds": report.seconds,
                "error": report.error.as_ref().map(|e| e.to_string()),
            });
        }
        writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
    } else {
        write_info_text(&mut out, &info, &intrinsics, source)?;
        if let Some(report) = &verified {
            writeln!(out, "{:<11}{}", "verified", report.summary())?;
        }
    }
    out.flush()?;
    match verified.as_mut().and_then(|report| report.error.take()) {
        Some(error) => Err(error.into()),
        // A verification that decoded nothing verified nothing (a range past the end, say).
        None if verified.as_ref().is_some_and(|r| r.frames == 0) => Err(anyhow::anyhow!(
            "{}: no frame was decoded (the video has {} frames; the range or stride selects none of them)",
            job.video.display(),
            info.frame_count
        )),
        None => Ok(()),
    }
}

fn write_info_text(
    out: &mut impl Write,
    info: &VideoInfo,
    intrinsics: &Intrinsics,
    source: IntrinsicsSource,
) -> std::io::Result<()> {
    let row = |out: &mut dyn Write, key: &str, value: String| writeln!(out, "{key:<11}{value}");
    row(out, "video", info.path.display().to_string())?;
    row(out, "container", format!("{}, {} stream(s)", info.container, info.streams.len()))?;
    for s in &info.streams {
        let detail = match s.kind {
            StreamKind::Video => s.size.map(|(w, h)| format!(" {w}x{h}")).unwrap_or_default(),
            StreamKind::Audio => {
                format!(" {} Hz, {} channel(s)", s.sample_rate.unwrap_or(0), s.channels.unwrap_or(0))
            }
            _ => String::new(),
        };
        let used = if s.index == info.video_stream { "  <- used" } else { "" };
        let kind = format!("{:?}", s.kind).to_lowercase();
        row(out, &format!("  #{}", s.index), format!("{kind} {}{detail}{used}", s.codec))?;
    }
    row(out, "codec", format!("{} ({})", info.codec, info.pixel_format))?;
    let rotated = if info.rotation_deg == 0 {
        String::new()
    } else {
        format!(" (stored {}x{})", info.coded_width, info.coded_height)
    };
    row(out, "size", format!("{}x{}{rotated}", info.width, info.height))?;
    row(
        out,
        "rotation",
        match info.rotation_deg {
            0 => "none".to_owned(),
            r => format!("{r}° counter-clockwise (applied to every frame)"),
        },
    )?;
    row(out, "fps", format!("{:.3}", info.fps))?;
    let counted = match info.frame_count_source {
        FrameCountSource::Container => "from the container",
        FrameCountSource::Counted => "counted: the container keeps no count",
    };
    row(out, "frames", format!("{} ({counted})", info.frame_count))?;
    row(out, "duration", format!("{:.3} s", info.duration_s))?;
    row(out, "time base", format!("{}/{}", info.time_base.0, info.time_base.1))?;
    let (hfov, vfov) = intrinsics.fov_deg(info.width, info.height);
    let from = match source {
        IntrinsicsSource::DefaultFov => "assumed: 60° over the shorter side",
        IntrinsicsSource::User => "given",
    };
    row(out, "intrinsics", format!("{intrinsics} ({from}; field of view {hfov:.1}° x {vfov:.1}°)"))
}

struct VerifyReport {
    /// Frames decoded cleanly.
    frames: usize,
    first: Option<usize>,
    last: Option<usize>,
    size: (u32, u32),
    seconds: f64,
    /// What stopped decoding early, if anything.
    error: Option<video::VideoError>,
}

impl VerifyReport {
    fn summary(&self) -> String {
        let rate = if self.seconds > 0.0 { self.frames as f64 / self.seconds } else { 0.0 };
        let range = match (self.first, self.last) {
            (Some(a), Some(b)) => format!(", frames {a}..={b}"),
            _ => String::new(),
        };
        format!(
            "decoded {} frame(s) at {}x{}{range} in {:.2} s ({rate:.0} fps)",
            self.frames, self.size.0, self.size.1, self.seconds
        )
    }
}

/// Decodes the selected frames with a progress bar; on failure the report says how far it got.
fn verify(path: &Path, info: &VideoInfo, options: DecodeOptions, verbosity: Verbosity) -> VerifyReport {
    let started = Instant::now();
    let mut report =
        VerifyReport { frames: 0, first: None, last: None, size: (0, 0), seconds: 0.0, error: None };
    let decoder = match Decoder::open(path, options) {
        Ok(d) => d,
        Err(e) => {
            report.error = Some(e);
            return report;
        }
    };
    report.size = decoder.output_size();
    let bar = progress_bar(expected_selected(info.frame_count, &options), verbosity);
    for frame in decoder {
        match frame {
            Ok(frame) => {
                report.frames += 1;
                report.first.get_or_insert(frame.index);
                report.last = Some(frame.index);
                bar.inc(1);
            }
            Err(e) => {
                report.error = Some(e);
                break;
            }
        }
    }
    bar.finish_and_clear();
    report.seconds = started.elapsed().as_secs_f64();
    report
}

fn expected_selected(frame_count: u64, options: &DecodeOptions) -> u64 {
    let end = options.range.end.map_or(frame_count, |e| (e as u64).min(frame_count));
    let start = options.range.start as u64;
    if end <= start { 0 } else { (end - start).div_ceil(options.stride as u64) }
}
