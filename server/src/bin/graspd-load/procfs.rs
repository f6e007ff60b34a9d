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

/// A process's resident memory read over a phase: at its start, at its end, and the lowest and
/// highest of every reading between (the lowest is the memory the process keeps; a reading can
/// catch a large request in flight, the lowest of many does not), MiB.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ResidentMb {
    /// The first reading.
    pub start: Option<f64>,
    /// The last reading.
    pub end: Option<f64>,
    /// The lowest reading.
    pub min: Option<f64>,
    /// The highest reading.
    pub max: Option<f64>,
}

impl ResidentMb {
    /// Adds a reading (`None`: the process could not be read; kept out of the range).
    pub fn add(&mut self, reading: Option<f64>) {
        let Some(mb) = reading else { return };
        self.start = self.start.or(Some(mb));
        self.end = Some(mb);
        self.min = Some(self.min.map_or(mb, |m| m.min(mb)));
        self.max = Some(self.max.map_or(mb, |m| m.max(mb)));
    }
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
    fn a_phase_keeps_its_first_last_lowest_and_highest_readings() {
        let mut rss = ResidentMb::default();
        for reading in [
            None,
            Some(210.0),
            Some(250.0),
            None,
            Some(200.0),
            Some(205.0),
        ] {
            rss.add(reading);
        }
        assert_eq!(
            rss,
            ResidentMb {
                start: Some(210.0),
                end: Some(205.0),
                min: Some(200.0),
                max: Some(250.0),
            }
        );
    }

    #[test]
    fn reads_this_process() {
        if cfg!(target_os = "linux") {
            assert!(resident_mb(std::process::id()).is_some_and(|mb| mb > 0.0));
            assert!(load_average_1m().is_some_and(|load| load >= 0.0));
        }
    }
}
