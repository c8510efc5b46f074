//! The process's peak resident set size as the kernel counts it (Linux `/proc/self`): what the entries
//! report beside the heap figures of [`crate::alloc_stats`], since the resident set also holds what the
//! allocator keeps mapped, the code and the thread stacks.

/// Peak resident set size of the process since the last [`reset_peak_rss`], bytes (Linux; None elsewhere).
pub(crate) fn peak_rss() -> Option<usize> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: usize = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Resets the kernel's peak-RSS counter (writing 5 to `/proc/self/clear_refs`); false where it cannot.
pub(crate) fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[cfg(target_os = "linux")]
    fn the_peak_covers_a_fresh_touched_block() {
        reset_peak_rss();
        let before = peak_rss().unwrap();
        let block = vec![1u8; 64 << 20];
        let after = peak_rss().unwrap();
        assert!(block.iter().map(|&b| b as usize).sum::<usize>() == 64 << 20);
        assert!(after >= before && after >= 64 << 20, "peak {after} bytes after touching 64 MiB (before {before})");
    }
}
