//! Readings from `/proc` (Linux) that put a run's numbers in context: the server's resident
//! memory and the machine's load average. `None` elsewhere, or when the process is gone.

/// `VmRSS` of process `pid`, MiB.
pub fn resident_mb(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    parse_vm_rss_mb(&status)
}

/// The machine's load average over the last minute.
pub fn load_average_1m() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// The `VmRSS:` line of a `/proc/PID/status` text, MiB.
fn parse_vm_rss_mb(status: &str) -> Option<f64> {
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_vm_rss() {
        let status = "Name:\tgraspd\nVmPeak:\t  900000 kB\nVmRSS:\t  204800 kB\nThreads:\t9\n";
        assert_eq!(parse_vm_rss_mb(status), Some(200.0));
        assert_eq!(parse_vm_rss_mb("Name:\tx\n"), None);
    }

    #[test]
    fn reads_this_process() {
        if cfg!(target_os = "linux") {
            assert!(resident_mb(std::process::id()).is_some_and(|mb| mb > 0.0));
            assert!(load_average_1m().is_some_and(|load| load >= 0.0));
        }
    }
}
