//! Decoding the fixture clips of tests/fixtures/video (made by scripts/make-fixtures.sh, which
//! describes their content): frame counts, sizes, pixels at known spots, rotation, selection,
//! scaling, and damaged or wrong input.

use std::path::{Path, PathBuf};
use std::process::Command;

use image::RgbImage;
use mocap::video::{self, DecodeOptions, Decoder, FrameCountSource, FrameRange, VideoError, WorkingSize};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/video").join(name)
}

fn decode_all(name: &str, options: DecodeOptions) -> Vec<video::Frame> {
    Decoder::open(&fixture(name), options).unwrap().collect::<Result<Vec<_>, _>>().unwrap()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Colour {
    Black,
    Red,
    Green,
    Blue,
}

/// The colour a pixel of a fixture has, allowing for lossy compression.
fn colour(image: &RgbImage, x: u32, y: u32) -> Option<Colour> {
    let [r, g, b] = image.get_pixel(x, y).0;
    let (hi, lo) = (|v: u8| v > 190, |v: u8| v < 60);
    match (r, g, b) {
        _ if lo(r) && lo(g) && lo(b) => Some(Colour::Black),
        _ if hi(r) && lo(g) && lo(b) => Some(Colour::Red),
        _ if lo(r) && hi(g) && lo(b) => Some(Colour::Green),
        _ if lo(r) && lo(g) && hi(b) => Some(Colour::Blue),
        _ => None,
    }
}

/// The colour of stored pixel (x, y) of frame k, from the fixture's description.
fn expected_colour(k: usize, x: u32, y: u32) -> Colour {
    let k = k as u32;
    if x < 8 && y < 8 {
        Colour::Green
    } else if x >= 56 && y < 8 {
        Colour::Blue
    } else if (2 * k..2 * k + 16).contains(&x) && (24..40).contains(&y) {
        Colour::Red
    } else {
        Colour::Black
    }
}

/// Probe points in stored coordinates: the middle of every region and of the background.
fn probe_points(k: usize) -> Vec<(u32, u32)> {
    let k = k as u32;
    vec![(4, 4), (60, 4), (2 * k + 8, 32), (32, 14), (2 * k + 8, 44), ((2 * k + 30) % 64, 20)]
}

fn check_square_clip(name: &str) {
    let info = video::probe(&fixture(name)).unwrap();
    assert_eq!((info.width, info.height), (64, 48), "{name}");
    assert_eq!(info.fps, 25.0, "{name}");
    assert_eq!(info.frame_count, 25, "{name}");
    assert!((info.duration_s - 1.0).abs() < 0.05, "{name}: duration {}", info.duration_s);
    let frames = decode_all(name, DecodeOptions::new());
    assert_eq!(frames.len(), 25, "{name}");
    for (k, frame) in frames.iter().enumerate() {
        assert_eq!(frame.index, k);
        assert!((frame.time_s - k as f64 / 25.0).abs() < 1e-6, "{name} frame {k}: t = {}", frame.time_s);
        assert_eq!(frame.image.dimensions(), (64, 48));
        for (x, y) in probe_points(k) {
            assert_eq!(
                colour(&frame.image, x, y),
                Some(expected_colour(k, x, y)),
                "{name} frame {k} at ({x}, {y})"
            );
        }
    }
}

#[test]
fn h264_mp4_decodes_every_frame_with_the_moving_square() {
    check_square_clip("square-h264.mp4");
}

#[test]
fn mpeg4_avi_decodes_every_frame_with_the_moving_square() {
    check_square_clip("square-mpeg4.avi");
}

#[test]
fn ffv1_mkv_is_counted_and_decodes_losslessly() {
    check_square_clip("square-ffv1.mkv");
    let info = video::probe(&fixture("square-ffv1.mkv")).unwrap();
    assert_eq!(info.frame_count_source, FrameCountSource::Counted);
    // Lossless RGB: every pixel is exactly the described colour.
    for (k, frame) in decode_all("square-ffv1.mkv", DecodeOptions::new()).iter().enumerate() {
        for (x, y, p) in frame.image.enumerate_pixels() {
            let want = match expected_colour(k, x, y) {
                Colour::Black => [0, 0, 0],
                Colour::Red => [255, 0, 0],
                Colour::Green => [0, 255, 0],
                Colour::Blue => [0, 0, 255],
            };
            assert_eq!(p.0, want, "frame {k} at ({x}, {y})");
        }
    }
}

#[test]
fn mp4_reports_its_streams_and_container_count() {
    let info = video::probe(&fixture("square-h264.mp4")).unwrap();
    assert_eq!(info.frame_count_source, FrameCountSource::Container);
    assert_eq!(info.streams.len(), 2);
    assert_eq!(info.codec, "h264");
    assert_eq!(info.streams[1].sample_rate, Some(44100));
    assert_eq!(info.rotation_deg, 0);
}

#[test]
fn rotation_from_the_display_matrix_is_applied() {
    let info = video::probe(&fixture("square-rot90.mp4")).unwrap();
    assert_eq!(info.rotation_deg, 90);
    assert_eq!((info.coded_width, info.coded_height), (64, 48));
    assert_eq!((info.width, info.height), (48, 64));
    let frames = decode_all("square-rot90.mp4", DecodeOptions::new());
    assert_eq!(frames.len(), 25);
    for (k, frame) in frames.iter().enumerate() {
        assert_eq!(frame.image.dimensions(), (48, 64));
        // 90° counter-clockwise: stored (x, y) is displayed at (y, 63 - x).
        for (x, y) in probe_points(k) {
            assert_eq!(
                colour(&frame.image, y, 63 - x),
                Some(expected_colour(k, x, y)),
                "frame {k} at ({x}, {y})"
            );
        }
    }
    // Asked to ignore it, frames come as stored.
    let options = DecodeOptions { ignore_rotation: true, ..DecodeOptions::new() };
    let stored = decode_all("square-rot90.mp4", options);
    assert_eq!(stored[0].image.dimensions(), (64, 48));
    assert_eq!(colour(&stored[3].image, 14, 32), Some(Colour::Red));
}

/// Every fixture decodes to what FFmpeg's own command line tool makes of it (which also applies
/// the display rotation), up to rounding in the colour conversion.
#[test]
fn decoding_matches_the_ffmpeg_cli() {
    for name in ["square-h264.mp4", "square-mpeg4.avi", "square-ffv1.mkv", "square-rot90.mp4"] {
        let output = Command::new("ffmpeg")
            .args(["-v", "error", "-i"])
            .arg(fixture(name))
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
            .output()
            .expect("the ffmpeg CLI (scripts/setup.sh installs it)");
        assert!(output.status.success(), "ffmpeg failed on {name}");
        let frames = decode_all(name, DecodeOptions::new());
        let frame_bytes = frames[0].image.as_raw().len();
        assert_eq!(output.stdout.len(), frame_bytes * frames.len(), "{name}");
        for (frame, reference) in frames.iter().zip(output.stdout.chunks(frame_bytes)) {
            let diff: u64 =
                frame.image.as_raw().iter().zip(reference).map(|(a, b)| u64::from(a.abs_diff(*b))).sum();
            let mean = diff as f64 / frame_bytes as f64;
            assert!(mean < 2.0, "{name} frame {}: mean difference {mean}", frame.index);
        }
    }
}

#[test]
fn range_and_stride_select_frames_by_index() {
    let options = DecodeOptions { range: "5:20".parse().unwrap(), stride: 5, ..DecodeOptions::new() };
    let frames = decode_all("square-h264.mp4", options);
    let indices: Vec<usize> = frames.iter().map(|f| f.index).collect();
    assert_eq!(indices, [5, 10, 15]);
    for frame in &frames {
        assert!((frame.time_s - frame.index as f64 / 25.0).abs() < 1e-6);
        let k = frame.index as u32;
        assert_eq!(colour(&frame.image, 2 * k + 8, 32), Some(Colour::Red));
    }
    // An open end runs to the last frame.
    let tail = decode_all(
        "square-ffv1.mkv",
        DecodeOptions { range: "20:".parse().unwrap(), ..DecodeOptions::new() },
    );
    assert_eq!(tail.iter().map(|f| f.index).collect::<Vec<_>>(), [20, 21, 22, 23, 24]);
}

#[test]
fn frame_range_syntax() {
    assert_eq!("3:9".parse::<FrameRange>().unwrap(), FrameRange { start: 3, end: Some(9) });
    assert_eq!(":9".parse::<FrameRange>().unwrap(), FrameRange { start: 0, end: Some(9) });
    assert_eq!("3:".parse::<FrameRange>().unwrap(), FrameRange { start: 3, end: None });
    assert!("9:3".parse::<FrameRange>().is_err());
    assert!("5".parse::<FrameRange>().is_err());
    assert!("a:b".parse::<FrameRange>().is_err());
}

#[test]
fn scaling_to_a_working_size() {
    let options = DecodeOptions { size: WorkingSize::Scale(0.5), ..DecodeOptions::new() };
    let frames = decode_all("square-ffv1.mkv", options);
    assert_eq!(frames[0].image.dimensions(), (32, 24));
    for (k, frame) in frames.iter().enumerate() {
        let k = k as u32;
        // The square's middle, halved.
        assert_eq!(colour(&frame.image, k + 4, 16), Some(Colour::Red), "frame {k}");
        assert_eq!(colour(&frame.image, 2, 2), Some(Colour::Green));
        assert_eq!(colour(&frame.image, 30, 2), Some(Colour::Blue));
    }
    // The working size is that of the displayed frame, also when rotated.
    let options = DecodeOptions { size: WorkingSize::Exact(24, 32), ..DecodeOptions::new() };
    let decoder = Decoder::open(&fixture("square-rot90.mp4"), options).unwrap();
    assert_eq!(decoder.output_size(), (24, 32));
    let first = decoder.into_iter().next().unwrap().unwrap();
    assert_eq!(first.image.dimensions(), (24, 32));
    assert_eq!(colour(&first.image, 2, 30), Some(Colour::Green));
}

#[test]
fn truncated_file_delivers_the_frames_before_the_damage_then_names_the_frame() {
    let mut decoder = Decoder::open(&fixture("square-truncated.mp4"), DecodeOptions::new()).unwrap();
    let mut delivered = 0;
    let error = loop {
        match decoder.next() {
            Some(Ok(frame)) => {
                assert_eq!(frame.index, delivered);
                let k = frame.index as u32;
                assert_eq!(colour(&frame.image, 2 * k + 8, 32), Some(Colour::Red));
                delivered += 1;
            }
            Some(Err(e)) => break e,
            None => panic!("a truncated file must end in an error"),
        }
    };
    assert!(delivered > 0 && delivered < 25, "delivered {delivered}");
    assert!(matches!(error, VideoError::Truncated { frame, expected: 25, .. } if frame == delivered));
    assert_eq!(error.frame(), Some(delivered));
    assert!(error.to_string().contains(&format!("frame {delivered}")), "{error}");
    assert!(decoder.next().is_none(), "the iterator ends after an error");
    // A range that ends before the damage is fine.
    let options =
        DecodeOptions { range: FrameRange { start: 0, end: Some(delivered) }, ..DecodeOptions::new() };
    assert_eq!(decode_all("square-truncated.mp4", options).len(), delivered);
}

#[test]
fn wrong_input_gives_a_clear_error() {
    let missing = video::probe(&fixture("no-such-file.mp4")).unwrap_err();
    assert!(matches!(missing, VideoError::NotFound { .. }), "{missing}");
    let text = video::probe(&fixture("not-a-video.mp4")).unwrap_err();
    assert!(matches!(text, VideoError::Open { .. }), "{text}");
    assert!(text.to_string().contains("not-a-video.mp4"));
    let audio = video::probe(&fixture("audio-only.m4a")).unwrap_err();
    assert!(matches!(audio, VideoError::NoVideoStream { .. }), "{audio}");
    assert!(matches!(
        Decoder::open(&fixture("audio-only.m4a"), DecodeOptions::new()),
        Err(VideoError::NoVideoStream { .. })
    ));
    let bad_stride = DecodeOptions { stride: 0, ..DecodeOptions::new() };
    assert!(matches!(
        Decoder::open(&fixture("square-h264.mp4"), bad_stride),
        Err(VideoError::InvalidOption(_))
    ));
    let bad_scale = DecodeOptions { size: WorkingSize::Scale(f64::NAN), ..DecodeOptions::new() };
    assert!(matches!(
        Decoder::open(&fixture("square-h264.mp4"), bad_scale),
        Err(VideoError::InvalidOption(_))
    ));
}

#[test]
fn encoded_frames_decode_back_at_the_same_size_rate_and_colours() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.mp4");
    let (w, h) = (66u32, 50u32);
    let frame =
        |t: u32| RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 3 + t * 4) as u8, (y * 4) as u8, 128]));
    let mut encoder = video::Encoder::create(&path, w, h, 12.5).unwrap();
    for t in 0..15 {
        encoder.push(&frame(t)).unwrap();
    }
    encoder.finish().unwrap();
    let info = video::probe(&path).unwrap();
    assert_eq!((info.width, info.height, info.codec.as_str()), (w, h, "h264"));
    assert!((info.fps - 12.5).abs() < 1e-9, "{}", info.fps);
    let decoded: Vec<RgbImage> =
        Decoder::open(&path, DecodeOptions::new()).unwrap().map(|f| f.unwrap().image).collect();
    assert_eq!(decoded.len(), 15);
    for (t, image) in decoded.iter().enumerate() {
        let expected = frame(t as u32);
        let error: f64 = image
            .as_raw()
            .iter()
            .zip(expected.as_raw())
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .sum::<f64>()
            / image.as_raw().len() as f64;
        assert!(error < 4.0, "frame {t}: mean error {error}");
    }
}

#[test]
fn the_encoder_refuses_odd_sizes_wrong_frames_and_absurd_rates() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.mp4");
    let odd = video::Encoder::create(&path, 65, 50, 10.0).err().unwrap();
    assert!(odd.to_string().contains("65x50 is not an even size"), "{odd}");
    let rate = video::Encoder::create(&path, 64, 50, f64::NAN).err().unwrap();
    assert!(rate.to_string().contains("not a frame rate"), "{rate}");
    let mut encoder = video::Encoder::create(&path, 64, 50, 10.0).unwrap();
    let wrong = encoder.push(&RgbImage::new(32, 50)).unwrap_err();
    assert!(wrong.to_string().contains("a 32x50 frame in a 64x50 video"), "{wrong}");
}

#[test]
fn absurd_working_sizes_are_refused_before_decoding() {
    // Once a panic inside FFmpeg's bindings (exit 101): now a clear error before any allocation.
    let huge = DecodeOptions { size: WorkingSize::Exact(20000, 20000), ..DecodeOptions::new() };
    let error = Decoder::open(&fixture("square-h264.mp4"), huge).err().unwrap();
    assert!(error.to_string().contains("larger than 8192 px a side"), "{error}");
    let wide = DecodeOptions { size: WorkingSize::Exact(8193, 16), ..DecodeOptions::new() };
    assert!(Decoder::open(&fixture("square-h264.mp4"), wide).is_err());
    let largest = DecodeOptions { size: WorkingSize::Exact(8192, 16), ..DecodeOptions::new() };
    assert!(Decoder::open(&fixture("square-h264.mp4"), largest).is_ok());
}

/// Decoding and packet counting release every packet: once each packet read leaked its buffer
/// (`av_read_frame` into one reused packet), so memory grew with the video's length. Valgrind
/// (installed by `scripts/setup.sh --tests`) runs the real binary and counts what is lost.
#[test]
fn decoding_frees_every_packet() {
    // An MP4 (decoded) and a Matroska file (its packets counted first: it stores no frame count).
    for name in ["square-h264.mp4", "square-ffv1.mkv"] {
        let run = Command::new("valgrind")
            .args(["--leak-check=full", "--errors-for-leak-kinds=definite", "--error-exitcode=99", "-q"])
            .arg(env!("CARGO_BIN_EXE_mocap"))
            .args(["-q", "info", "--verify"])
            .arg(fixture(name))
            .output()
            .expect("valgrind runs (scripts/setup.sh --tests installs it)");
        let report = String::from_utf8_lossy(&run.stderr);
        assert!(!report.contains("definitely lost"), "{name}: {report}");
        assert_eq!(run.status.code(), Some(0), "{name}: {report}");
    }
}
