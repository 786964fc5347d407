//! The `mocap` command line. Flags are parsed by clap ([`args`]), resolved into one validated
//! [`config::Config`] before any work starts, and each job ([`jobs`]) maps its typed library
//! errors to one message and an exit code: 0 success, 1 failure (bad input, I/O), 2 usage error
//! (a flag, value or combination the command does not take).

mod args;
mod config;
mod jobs;
mod progress;

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

use args::Cli;
use config::Config;

/// An error in what the user asked for, reported with exit code 2 like clap's own.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// Parses, resolves and runs the command line; every error becomes one line on stderr and an exit
/// code (module docs).
pub fn main() -> ExitCode {
    quiet_vulkan_device_selection();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with 0; usage errors to stderr with 2.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    init_logging(cli.quiet, cli.verbose);
    remove_temporaries_when_stopped();
    match Config::resolve(cli).and_then(jobs::run) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mocap: error: {e:#}");
            ExitCode::from(if e.is::<UsageError>() { 2 } else { 1 })
        }
    }
}

/// On SIGINT or SIGTERM: the run's temporaries (a partial cache, a staging directory, a partial
/// file) are removed and mocap exits 128 + the signal, as a shell reports a process it stopped.
/// Earlier outputs are untouched: nothing is published until it is whole.
fn remove_temporaries_when_stopped() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return; // without the handler a stop leaves temporaries the next run removes
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            mocap::atomic::remove_registered_temporaries();
            eprintln!("mocap: stopped by signal {signal}; this run's temporary files are removed");
            std::process::exit(128 + signal);
        }
    });
}

fn init_logging(quiet: bool, verbose: u8) {
    let level = match (quiet, verbose) {
        (true, _) => log::LevelFilter::Error,
        (false, 0) => log::LevelFilter::Warn,
        (false, 1) => log::LevelFilter::Info,
        (false, 2) => log::LevelFilter::Debug,
        (false, _) => log::LevelFilter::Trace,
    };
    // wgpu's own log is for debugging mocap's kernels (-vv): device errors reach the user as
    // mocap's one-line errors (`mocap::gpu::GpuError`).
    let gpu_level = if verbose >= 2 { level } else { log::LevelFilter::Off };
    env_logger::Builder::new()
        .filter_level(level)
        .filter_module("wgpu_hal", gpu_level)
        .filter_module("wgpu_core", gpu_level)
        .filter_module("wgpu", gpu_level)
        .filter_module("naga", gpu_level)
        .format(|out, record| {
            writeln!(out, "mocap: {}: {}", record.level().as_str().to_lowercase(), record.args())
        })
        .init();
    mocap::video::set_ffmpeg_log_verbose(verbose >= 3);
}

/// Mesa's Vulkan device-selection layer asks the display server which GPU is the default, and
/// on a machine without one (no XDG_RUNTIME_DIR: a server, CI) libwayland prints "error:
/// XDG_RUNTIME_DIR is invalid" twice at every `--device gpu` run, which reads as a failure. mocap
/// chooses its adapter itself (`mocap::gpu`), so the layer is switched off there, through the
/// variable the layer itself honours, unless the user has set it.
fn quiet_vulkan_device_selection() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() && std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: the first thing the process does, before any thread exists (the signal thread
        // and rayon's pool start later), so nothing reads the environment concurrently.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}
