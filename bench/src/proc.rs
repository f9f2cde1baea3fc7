//! What the host's own process looks like: resident memory and the machine's load.

/// A `Vm*:` field of `/proc/self/status`, KiB.
pub fn status_kib(field: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_status_kib(&text, field)
}

fn parse_status_kib(text: &str, field: &str) -> Option<u64> {
    text.lines().find_map(|l| {
        let rest = l.strip_prefix(field)?.strip_prefix(':')?;
        let kib = rest.trim().strip_suffix("kB")?.trim();
        kib.parse().ok()
    })
}

/// Resident set now, KiB.
pub fn rss_kib() -> Option<u64> {
    status_kib("VmRSS")
}

/// Peak resident set since start (or since [`reset_peak`]), KiB.
pub fn hwm_kib() -> Option<u64> {
    status_kib("VmHWM")
}

/// Resets `VmHWM` to the current RSS (Linux: `5` into `/proc/self/clear_refs`).
pub fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The 1, 5 and 15 minute load averages.
pub fn loadavg() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = text.split_whitespace().map(|f| f.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

/// Cores available to this process.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
mod tests {
    #[test]
    fn parses_status_fields() {
        let text = "Name:\tbench\nVmHWM:\t   20480 kB\nVmRSS:\t   10240 kB\n";
        assert_eq!(super::parse_status_kib(text, "VmRSS"), Some(10240));
        assert_eq!(super::parse_status_kib(text, "VmHWM"), Some(20480));
        assert_eq!(super::parse_status_kib(text, "VmSwap"), None);
        assert!(super::rss_kib().is_some_and(|k| k > 0));
    }
}
