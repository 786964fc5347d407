//! Limits checked before allocating, so that an absurd request is a clear error and not an abort
//! out of memory (README, "Errors").

/// The most threads any stage starts on request (`--threads`): far above any machine mocap runs
/// on, far below what makes thread creation itself the failure.
pub const MAX_THREADS: usize = 256;

/// Frame rates mocap accepts (a cache's meta.json, `synth --fps`): from a time-lapse's frame a
/// quarter-hour to a phone's 960 fps slow motion. Outside them the fit's time steps under- or
/// overflow.
pub const FPS_RANGE: std::ops::RangeInclusive<f64> = 0.001..=1000.0;

/// The most iterations of the full method (`--iterations`): 400× the default, hours on a long
/// video; beyond it a typo, not a request.
pub const MAX_ITERATIONS: usize = 100_000;

/// The largest shape coefficient given on the command line: β are in standard deviations of the
/// shape space, and bodies past ±10 are no longer human (the presets stay within ±5).
pub const MAX_ABS_BETA: f64 = 10.0;

/// A frame rate's refusal, or nothing.
pub fn check_fps(fps: f64) -> Result<(), String> {
    if fps.is_finite() && FPS_RANGE.contains(&fps) {
        Ok(())
    } else {
        Err(format!("{fps:?} is not a frame rate from {:?} to {:?} fps", FPS_RANGE.start(), FPS_RANGE.end()))
    }
}

/// The memory the system says it can still give (Linux `MemAvailable`), if it says.
pub fn available_memory_bytes() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// Refuses `what` when it would need more than the memory available now (`needed` bytes, an
/// estimate); where the machine does not say, only more than 1 TB is refused.
pub fn check_memory(what: &str, needed: u128) -> Result<(), String> {
    let available = available_memory_bytes().map_or(1u128 << 40, u128::from);
    if needed > available {
        return Err(format!(
            "{what} would need about {:.1} GB of memory; {:.1} GB are available",
            needed as f64 / 1e9,
            available as f64 / 1e9
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_impossible_amount_is_refused_and_a_small_one_allowed() {
        let error = check_memory("this", 1u128 << 80).unwrap_err();
        assert!(error.starts_with("this would need about"), "{error}");
        assert!(check_memory("this", 1 << 20).is_ok());
    }

    #[test]
    fn frame_rates_outside_the_range_are_refused_and_named_compactly() {
        assert!(check_fps(30.0).is_ok() && check_fps(960.0).is_ok() && check_fps(0.01).is_ok());
        for bad in [0.0, -1.0, 1e308, 1e-300, f64::NAN, f64::INFINITY] {
            assert!(check_fps(bad).is_err(), "{bad}");
        }
        assert_eq!(check_fps(1e308).unwrap_err(), "1e308 is not a frame rate from 0.001 to 1000.0 fps");
    }
}
