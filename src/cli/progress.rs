//! Progress bars on stderr: hidden when quiet or when stderr is not a terminal (a log, a pipe).

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::config::Verbosity;

/// Iterations of the full method, with the current energies.
pub fn fit_progress_bar(config: &mocap::fit::FitConfig, verbosity: Verbosity) -> ProgressBar {
    if config.method != mocap::fit::Method::Full
        || verbosity == Verbosity::Quiet
        || !std::io::stderr().is_terminal()
    {
        return ProgressBar::hidden();
    }
    let bar =
        ProgressBar::with_draw_target(Some(config.optimize.iterations as u64), ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template("fitting [{bar:30}] {pos}/{len} it, eta {eta}  {msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

pub fn progress_bar(len: u64, verbosity: Verbosity) -> ProgressBar {
    if verbosity == Verbosity::Quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>8} [{bar:40}] {pos}/{len} frames, {per_sec}, eta {eta}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message("decoding");
    bar
}
