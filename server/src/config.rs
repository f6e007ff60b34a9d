//! Server configuration: a TOML file, overridden by environment variables and command-line flags
//! (flags win). Every field has a default, so `graspd serve` runs with no file at all.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use crate::inspect::RerunTarget;
use crate::limits::Limits;
use crate::tls::TlsFiles;

/// Where TorchScript models run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    /// CUDA when libtorch sees a GPU, else the CPU.
    #[default]
    Auto,
    /// Always the CPU.
    Cpu,
    /// The first CUDA device; startup fails when there is none.
    Cuda,
}

/// How the threads PlanGrasps computes on are scheduled against the rest of the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "lowercase")]
pub enum HeavyPriority {
    /// Linux's `SCHED_IDLE`: a plan runs on every core nothing else wants, and a light call
    /// preempts it at once. In a container (a cgroup of its own) the plans yield to the
    /// server's own light calls; on a shared host, to every busy process of the same group.
    #[default]
    Idle,
    /// The same priority as the rest of the server.
    Normal,
}

/// How log lines are written to stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Text,
    /// One JSON object a line, for log collectors.
    Json,
}

/// The whole configuration of `graspd serve`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// gRPC listen address.
    pub listen: SocketAddr,
    /// Prometheus `/metrics` listen address; `None` turns the exporter off.
    pub metrics_listen: Option<SocketAddr>,
    /// Largest request or response message, bytes.
    pub max_message_bytes: usize,
    /// Calls served at once across all connections; more are refused with RESOURCE_EXHAUSTED.
    pub concurrency_limit: usize,
    /// PlanGrasps and RegisterRobot calls served at once (each computes for tens of
    /// milliseconds or more); more are refused with RESOURCE_EXHAUSTED at once, never queued.
    /// Default: the cores less one.
    pub heavy_concurrency_limit: usize,
    /// How the threads PlanGrasps computes on are scheduled.
    pub heavy_priority: HeavyPriority,
    /// What one call may cost.
    pub limits: Limits,
    /// Deadline of a unary call when the client sets none (a shorter client deadline wins).
    pub request_timeout_secs: f64,
    /// How long shutdown waits for in-flight calls before it stops anyway.
    pub shutdown_grace_secs: f64,
    /// Folder of TorchScript models and their manifests.
    pub models_dir: PathBuf,
    /// Folder of built-in robot descriptions (`robots.toml` and the files it names).
    pub robots_dir: PathBuf,
    /// Folder where registered robots are kept, shared by every server that mounts it and kept
    /// across restarts; `None`: in this process's memory only.
    pub robot_store: Option<PathBuf>,
    /// The grasp-quality model that ranks PlanGrasps calls naming none (empty: the first
    /// loaded, by name).
    pub grasp_model: String,
    /// Where models run.
    pub device: DeviceChoice,
    /// libtorch's intra-op threads on the CPU (small models answer fastest on one).
    pub torch_threads: usize,
    /// Rows of one batched policy forward pass: StepPolicy calls that arrive while a pass of
    /// their policy runs share the next one, up to this many rows (0 or 1: every call alone).
    pub policy_batch_rows: usize,
    /// Hold the CPU latency limit at 0 µs while serving (Linux `/dev/cpu_dma_latency`): idle
    /// cores poll instead of sleeping, so a call on an idle machine starts on a warm core.
    /// Costs an always-busy core; needs root or write access to the device.
    pub low_latency: bool,
    /// Log line format.
    pub log_format: LogFormat,
    /// Log filter in `tracing` syntax, e.g. `info` or `graspd=debug`.
    pub log_level: String,
    /// Recording of PlanGrasps calls: `off`, `save:DIR` or `connect:ADDR` (rerun).
    #[serde(deserialize_with = "rerun_target")]
    pub rerun: RerunTarget,
    /// PEM certificate chain of the gRPC listener (leaf first); with `tls_key`, the listener
    /// speaks TLS only. `None`: plaintext.
    pub tls_cert: Option<PathBuf>,
    /// PEM private key of `tls_cert`.
    pub tls_key: Option<PathBuf>,
    /// PEM CA certificates for mutual TLS: a client must present a certificate signed by one
    /// of them. Needs `tls_cert` and `tls_key`.
    pub tls_client_ca: Option<PathBuf>,
    /// Bearer tokens, one a line (`#` comments, blank lines skipped), re-read on SIGHUP: every
    /// call but health and reflection must carry `authorization: Bearer <token>` with one of
    /// them. An empty file refuses every such call. `None`: no token is asked for.
    pub tokens_file: Option<PathBuf>,
}

fn rerun_target<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<RerunTarget, D::Error> {
    let text = String::deserialize(deserializer)?;
    text.parse().map_err(serde::de::Error::custom)
}

/// The cores less one (at least one): what heavy calls may use at once by default.
fn default_heavy_limit() -> usize {
    std::thread::available_parallelism()
        .map_or(1, std::num::NonZeroUsize::get)
        .saturating_sub(1)
        .max(1)
}

/// The message size limit the service is designed for: large full-frame clouds fit.
pub const DEFAULT_MAX_MESSAGE_BYTES: usize = 64 * 1024 * 1024;

/// Default calls in flight ([`Config::concurrency_limit`]): what arrives in 51 ms at 20 000
/// calls/s or in 137 ms at 7 500, so a stall of the host shorter than that sheds nothing, and a
/// sustained overload is still refused as soon as it passes the limit.
pub const DEFAULT_CONCURRENCY_LIMIT: usize = 1024;

/// Default rows of one batched policy forward pass ([`Config::policy_batch_rows`]).
pub const DEFAULT_POLICY_BATCH_ROWS: usize = 256;

impl Default for Config {
    fn default() -> Self {
        Self {
            listen: SocketAddr::from(([0, 0, 0, 0], 50051)),
            metrics_listen: Some(SocketAddr::from(([0, 0, 0, 0], 9090))),
            max_message_bytes: DEFAULT_MAX_MESSAGE_BYTES,
            concurrency_limit: DEFAULT_CONCURRENCY_LIMIT,
            heavy_concurrency_limit: default_heavy_limit(),
            heavy_priority: HeavyPriority::Idle,
            limits: Limits::default(),
            request_timeout_secs: 30.0,
            shutdown_grace_secs: 30.0,
            models_dir: PathBuf::from("models"),
            robots_dir: PathBuf::from("robots"),
            robot_store: None,
            grasp_model: String::new(),
            device: DeviceChoice::Auto,
            torch_threads: 1,
            policy_batch_rows: DEFAULT_POLICY_BATCH_ROWS,
            low_latency: false,
            log_format: LogFormat::Text,
            log_level: "info".to_owned(),
            rerun: RerunTarget::Off,
            tls_cert: None,
            tls_key: None,
            tls_client_ca: None,
            tokens_file: None,
        }
    }
}

/// A configuration that cannot be used, with the field and the reason.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this configuration.
    #[error("config file {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why, with the line.
        source: Box<toml::de::Error>,
    },
    /// A value is out of range.
    #[error("config field `{field}`: {problem}")]
    Invalid {
        /// The field's name as written in the file.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

impl Config {
    /// Reads a TOML file; fields it leaves out keep their defaults.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text).map_err(|source| ConfigError::Parse {
            path: path.to_owned(),
            source: Box::new(source),
        })
    }

    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// Checks the values no type can: limits that must be positive and finite.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |field, problem: &str| ConfigError::Invalid {
            field,
            problem: problem.to_owned(),
        };
        if self.max_message_bytes < 4 * 1024 * 1024 {
            return Err(invalid(
                "max_message_bytes",
                "must be at least 4 MiB (4194304)",
            ));
        }
        if self.max_message_bytes > u32::MAX as usize {
            return Err(invalid(
                "max_message_bytes",
                "must fit in 32 bits (gRPC frame length)",
            ));
        }
        if self.torch_threads == 0 || self.torch_threads > 256 {
            return Err(invalid("torch_threads", "must be between 1 and 256"));
        }
        if self.policy_batch_rows > 65_536 {
            return Err(invalid("policy_batch_rows", "must be at most 65536"));
        }
        if self.concurrency_limit == 0 {
            return Err(invalid("concurrency_limit", "must be at least 1"));
        }
        if self.heavy_concurrency_limit == 0 {
            return Err(invalid("heavy_concurrency_limit", "must be at least 1"));
        }
        if let Some(field) = self.limits.zero() {
            return Err(invalid(field, "must be at least 1"));
        }
        for (field, secs) in [
            ("request_timeout_secs", self.request_timeout_secs),
            ("shutdown_grace_secs", self.shutdown_grace_secs),
        ] {
            if !(secs.is_finite() && secs > 0.0) {
                return Err(invalid(field, "must be a positive number of seconds"));
            }
        }
        match (&self.tls_cert, &self.tls_key) {
            (Some(_), None) => return Err(invalid("tls_key", "must be set with tls_cert")),
            (None, Some(_)) => return Err(invalid("tls_cert", "must be set with tls_key")),
            _ => {}
        }
        if self.tls_client_ca.is_some() && self.tls_cert.is_none() {
            return Err(invalid(
                "tls_client_ca",
                "needs tls_cert and tls_key: mutual TLS is TLS first",
            ));
        }
        Ok(())
    }

    /// The listener's TLS files, when TLS is configured.
    pub fn tls_files(&self) -> Option<TlsFiles> {
        Some(TlsFiles {
            cert: self.tls_cert.clone()?,
            key: self.tls_key.clone()?,
            client_ca: self.tls_client_ca.clone(),
        })
    }

    /// The unary-call deadline.
    pub fn request_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.request_timeout_secs)
    }

    /// The shutdown grace period.
    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_secs_f64(self.shutdown_grace_secs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_default() {
        assert_eq!(Config::from_toml("").unwrap(), Config::default());
    }

    #[test]
    fn fields_override_defaults() {
        let config = Config::from_toml(
            "listen = \"127.0.0.1:6000\"\nconcurrency_limit = 3\ndevice = \"cpu\"\nlog_format = \"json\"",
        )
        .unwrap();
        assert_eq!(config.listen, "127.0.0.1:6000".parse().unwrap());
        assert_eq!(config.concurrency_limit, 3);
        assert_eq!(config.device, DeviceChoice::Cpu);
        assert_eq!(config.log_format, LogFormat::Json);
        assert_eq!(config.max_message_bytes, DEFAULT_MAX_MESSAGE_BYTES);
        assert!(!config.low_latency);
        assert!(Config::from_toml("low_latency = true").unwrap().low_latency);
    }

    #[test]
    fn unknown_fields_are_refused() {
        let err = Config::from_toml("listen_addr = \"127.0.0.1:1\"").unwrap_err();
        assert!(err.to_string().contains("listen_addr"), "{err}");
    }

    #[test]
    fn validation_names_the_field() {
        let config = Config {
            concurrency_limit: 0,
            ..Config::default()
        };
        let err = config.validate().unwrap_err();
        assert!(err.to_string().contains("concurrency_limit"), "{err}");
        let config = Config {
            request_timeout_secs: f64::NAN,
            ..Config::default()
        };
        assert!(
            config
                .validate()
                .unwrap_err()
                .to_string()
                .contains("request_timeout_secs")
        );
    }

    #[test]
    fn tls_needs_cert_and_key_together() {
        assert_eq!(Config::default().tls_files(), None);
        let config = Config::from_toml("tls_cert = \"server.pem\"").unwrap();
        let err = config.validate().unwrap_err().to_string();
        assert!(err.contains("tls_key"), "{err}");
        let config = Config::from_toml("tls_key = \"server.key\"").unwrap();
        assert!(
            config
                .validate()
                .unwrap_err()
                .to_string()
                .contains("tls_cert")
        );
        let config = Config::from_toml("tls_client_ca = \"ca.pem\"").unwrap();
        let err = config.validate().unwrap_err().to_string();
        assert!(err.contains("tls_client_ca"), "{err}");
        let config = Config::from_toml(
            "tls_cert = \"s.pem\"\ntls_key = \"s.key\"\ntls_client_ca = \"ca.pem\"\ntokens_file = \"tokens\"",
        )
        .unwrap();
        config.validate().unwrap();
        let files = config.tls_files().unwrap();
        assert_eq!(files.cert, PathBuf::from("s.pem"));
        assert_eq!(files.client_ca, Some(PathBuf::from("ca.pem")));
        assert_eq!(config.tokens_file, Some(PathBuf::from("tokens")));
    }
}
