//! The CPU latency request of a low-latency server: Linux's PM QoS limit of 0 µs, held through
//! `/dev/cpu_dma_latency` for as long as the server runs. Under it an idle core polls instead
//! of entering a sleep state, so a call that arrives on an idle machine starts at once and runs
//! on a warm core. The kernel drops the request when the file closes, so it cannot outlive the
//! process. The price is a core that never sleeps: power, and CPU time a hypervisor bills.

use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};

/// The kernel's CPU latency QoS device.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// Why the request could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CpuLatencyError {
    /// The device cannot be opened for writing.
    #[error(
        "low_latency: cannot open {path}: {source} (it needs root or write access to the device; a container needs the device passed through)"
    )]
    Open {
        /// The device.
        path: PathBuf,
        /// The operating system's error (permission, no such device).
        source: std::io::Error,
    },
    /// The device refused the value.
    #[error("low_latency: cannot write the {limit_us} µs request to {path}: {source}")]
    Write {
        /// The device.
        path: PathBuf,
        /// The limit asked for.
        limit_us: i32,
        /// The operating system's error.
        source: std::io::Error,
    },
}

/// A held CPU latency limit; dropping it closes the device and ends the request.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _device: std::fs::File,
}

impl CpuLatencyRequest {
    /// Holds the 0 µs limit: idle cores poll.
    pub fn hold_zero() -> Result<Self, CpuLatencyError> {
        Self::hold(Path::new(DEVICE), 0)
    }

    /// Writes `limit_us` to `path` (the device takes a native-endian 32-bit integer) and keeps
    /// the file open.
    pub fn hold(path: &Path, limit_us: i32) -> Result<Self, CpuLatencyError> {
        let mut device = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|source| CpuLatencyError::Open {
                path: path.to_owned(),
                source,
            })?;
        device
            .write_all(&limit_us.to_ne_bytes())
            .map_err(|source| CpuLatencyError::Write {
                path: path.to_owned(),
                limit_us,
                source,
            })?;
        Ok(Self { _device: device })
    }
}

/// The limit in force on the machine, µs, as the device reports it (the strictest request held
/// by any process; 2 000 000 000 when none is).
pub fn current_limit_us(path: &Path) -> std::io::Result<i32> {
    let mut value = [0_u8; 4];
    std::fs::File::open(path)?.read_exact(&mut value)?;
    Ok(i32::from_ne_bytes(value))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_request_is_a_native_endian_integer() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("latency");
        std::fs::write(&path, b"").unwrap();
        let request = CpuLatencyRequest::hold(&path, 7).unwrap();
        assert_eq!(current_limit_us(&path).unwrap(), 7);
        drop(request);
    }

    #[test]
    fn a_device_that_is_not_there_is_named() {
        let err =
            CpuLatencyRequest::hold(Path::new("/nonexistent/cpu_dma_latency"), 0).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("/nonexistent/cpu_dma_latency"), "{text}");
        assert!(text.contains("low_latency"), "{text}");
    }

    /// Where the device can be written (Linux, as root) the kernel takes the request and drops
    /// it with the file; elsewhere the refusal says what is missing.
    #[test]
    fn the_kernel_holds_the_limit_while_the_request_lives() {
        let device = Path::new(DEVICE);
        let writable = std::fs::OpenOptions::new().write(true).open(device).is_ok();
        if !writable {
            let err = CpuLatencyRequest::hold_zero().unwrap_err();
            assert!(err.to_string().contains(DEVICE), "{err}");
            return;
        }
        let before = current_limit_us(device).unwrap();
        let request = CpuLatencyRequest::hold_zero().unwrap();
        assert_eq!(current_limit_us(device).unwrap(), 0);
        drop(request);
        assert_eq!(current_limit_us(device).unwrap(), before);
    }
}
