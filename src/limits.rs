//! Limits checked before allocating, so that an absurd request is a clear error and not an abort
//! out of memory (README, "Errors").

/// The most threads any stage starts on request (`--threads`): far above any machine mocap runs
/// on, far below what makes thread creation itself the failure.
pub const MAX_THREADS: usize = 256;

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
}
