//! Writing the synthetic scene's RGB frames as an H.264 video by piping them to the `ffmpeg`
//! command (installed by scripts/setup.sh): a few lines instead of an encoder binding, and the
//! same encoder users have. The file appears under its name only when complete.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use super::SynthError;

pub struct VideoWriter {
    /// `None` once finished.
    child: Option<Child>,
    partial: PathBuf,
    path: PathBuf,
    frame_bytes: usize,
}

impl VideoWriter {
    pub fn start(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self, SynthError> {
        if width % 2 == 1 || height % 2 == 1 {
            return Err(SynthError::InvalidOption(format!(
                "video size {width}x{height} must be even for H.264 (yuv420p)"
            )));
        }
        let partial = path.with_extension(format!("partial-{}.mp4", std::process::id()));
        let child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
            .args(["-s", &format!("{width}x{height}"), "-r", &format!("{fps}"), "-i", "-"])
            .args([
                "-c:v",
                "libx264",
                "-preset",
                "fast",
                "-crf",
                "18",
                "-pix_fmt",
                "yuv420p",
                "-movflags",
                "+faststart",
            ])
            .arg(&partial)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                SynthError::Video(format!(
                    "cannot start ffmpeg ({e}); run scripts/setup.sh or leave out --video"
                ))
            })?;
        Ok(Self {
            child: Some(child),
            partial,
            path: path.to_owned(),
            frame_bytes: (width * height * 3) as usize,
        })
    }

    pub fn push(&mut self, rgb: &[u8]) -> Result<(), SynthError> {
        assert_eq!(rgb.len(), self.frame_bytes, "frames have the video's size");
        let stdin = self
            .child
            .as_mut()
            .and_then(|c| c.stdin.as_mut())
            .ok_or_else(|| SynthError::Video("ffmpeg's input is closed".into()))?;
        stdin.write_all(rgb).map_err(|e| SynthError::Video(format!("ffmpeg stopped reading frames: {e}")))
    }

    pub fn finish(mut self) -> Result<PathBuf, SynthError> {
        let mut child = self.child.take().ok_or_else(|| SynthError::Video("already finished".into()))?;
        // Closing stdin ends ffmpeg's input; it then flushes and exits.
        drop(child.stdin.take());
        let output = child.wait_with_output().map_err(|e| SynthError::Video(e.to_string()))?;
        if !output.status.success() {
            let _ = std::fs::remove_file(&self.partial);
            return Err(SynthError::Video(String::from_utf8_lossy(&output.stderr).trim().to_owned()));
        }
        std::fs::rename(&self.partial, &self.path)
            .map_err(|source| SynthError::Write { path: self.path.clone(), source })?;
        Ok(self.path.clone())
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        // Abandoned (an error elsewhere): stop ffmpeg and leave no partial file.
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}
