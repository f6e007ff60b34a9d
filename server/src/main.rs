//! The `graspd` binary: `graspd serve` runs the service; `graspd health` asks a running server's
//! gRPC health service (the container HEALTHCHECK); `graspd --version` reports the build.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use graspd::config::{Config, DeviceChoice, HeavyPriority, LogFormat};

/// The process heap: jemalloc (feature `jemalloc`, on by default; see [`graspd::heap`]).
#[cfg(feature = "jemalloc")]
#[global_allocator]
static HEAP: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

#[derive(Debug, Parser)]
#[command(
    name = "graspd",
    about = "Grasp-planning service for robot cells",
    disable_version_flag = true
)]
struct Cli {
    /// Print the version, the libtorch version and whether CUDA is available.
    #[arg(short = 'V', long = "version")]
    version: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Serve the gRPC API.
    Serve(Box<ServeArgs>),
    /// Ask a running server's health service; exits 0 when it is SERVING.
    Health(HealthArgs),
}

/// Flags and environment variables override the TOML file field by field.
#[derive(Debug, Args)]
struct ServeArgs {
    /// TOML configuration file.
    #[arg(long, short, env = "GRASPD_CONFIG")]
    config: Option<PathBuf>,
    /// gRPC listen address.
    #[arg(long, env = "GRASPD_LISTEN")]
    listen: Option<SocketAddr>,
    /// Prometheus /metrics listen address, or `off`.
    #[arg(long, env = "GRASPD_METRICS_LISTEN")]
    metrics_listen: Option<String>,
    /// Largest request or response message, bytes.
    #[arg(long, env = "GRASPD_MAX_MESSAGE_BYTES")]
    max_message_bytes: Option<usize>,
    /// Calls served at once; more are refused with RESOURCE_EXHAUSTED.
    #[arg(long, env = "GRASPD_CONCURRENCY_LIMIT")]
    concurrency_limit: Option<usize>,
    /// PlanGrasps and RegisterRobot calls served at once (default: the cores less one).
    #[arg(long, env = "GRASPD_HEAVY_CONCURRENCY_LIMIT")]
    heavy_concurrency_limit: Option<usize>,
    /// How the threads PlanGrasps computes on are scheduled (default: idle).
    #[arg(long, value_enum, env = "GRASPD_HEAVY_PRIORITY")]
    heavy_priority: Option<HeavyPriority>,
    /// Points of a packed cloud.
    #[arg(long, env = "GRASPD_MAX_CLOUD_POINTS")]
    max_cloud_points: Option<usize>,
    /// Pixels of a depth image.
    #[arg(long, env = "GRASPD_MAX_IMAGE_PIXELS")]
    max_image_pixels: Option<usize>,
    /// IK targets of one SolveIK call.
    #[arg(long, env = "GRASPD_MAX_IK_TARGETS")]
    max_ik_targets: Option<usize>,
    /// Largest per-target IK budget a request may ask for, microseconds.
    #[arg(long, env = "GRASPD_MAX_IK_TIMEOUT_US")]
    max_ik_timeout_us: Option<u32>,
    /// Bytes of a URDF in RegisterRobot.
    #[arg(long, env = "GRASPD_MAX_URDF_BYTES")]
    max_urdf_bytes: Option<usize>,
    /// Joint elements of a URDF in RegisterRobot.
    #[arg(long, env = "GRASPD_MAX_URDF_JOINTS")]
    max_urdf_joints: Option<usize>,
    /// Deadline of a unary call, seconds.
    #[arg(long, env = "GRASPD_REQUEST_TIMEOUT_SECS")]
    request_timeout_secs: Option<f64>,
    /// How long shutdown waits for in-flight calls, seconds.
    #[arg(long, env = "GRASPD_SHUTDOWN_GRACE_SECS")]
    shutdown_grace_secs: Option<f64>,
    /// Folder of TorchScript models and manifests.
    #[arg(long, env = "GRASPD_MODELS_DIR")]
    models_dir: Option<PathBuf>,
    /// Folder of built-in robots.
    #[arg(long, env = "GRASPD_ROBOTS_DIR")]
    robots_dir: Option<PathBuf>,
    /// Folder of registered robots shared by replicas and kept across restarts (`off`: memory).
    #[arg(long, env = "GRASPD_ROBOT_STORE")]
    robot_store: Option<String>,
    /// The grasp-quality model of requests that name none.
    #[arg(long, env = "GRASPD_GRASP_MODEL")]
    grasp_model: Option<String>,
    /// Where models run.
    #[arg(long, env = "GRASPD_DEVICE")]
    device: Option<DeviceChoice>,
    /// libtorch CPU threads.
    #[arg(long, env = "GRASPD_TORCH_THREADS")]
    torch_threads: Option<usize>,
    /// Rows of one batched policy forward pass (StepPolicy calls arriving during a pass share
    /// the next); 0 or 1: every call alone.
    #[arg(long, env = "GRASPD_POLICY_BATCH_ROWS")]
    policy_batch_rows: Option<usize>,
    /// Hold the CPU latency limit at 0 µs while serving (`/dev/cpu_dma_latency`): idle cores
    /// poll, so calls on an idle machine start at once. Needs root.
    #[arg(long, env = "GRASPD_LOW_LATENCY", num_args = 0..=1, default_missing_value = "true",
          value_parser = clap::builder::BoolishValueParser::new())]
    low_latency: Option<bool>,
    /// Log line format.
    #[arg(long, env = "GRASPD_LOG_FORMAT")]
    log_format: Option<LogFormat>,
    /// Log filter, e.g. `info` or `graspd=debug`.
    #[arg(long, env = "GRASPD_LOG")]
    log_level: Option<String>,
    /// Record PlanGrasps calls to rerun: off, save:DIR or connect:ADDR.
    #[arg(long, env = "GRASPD_RERUN")]
    rerun: Option<graspd::inspect::RerunTarget>,
    /// PEM certificate chain of the listener (with --tls-key: TLS only), or `off`.
    #[arg(long, env = "GRASPD_TLS_CERT")]
    tls_cert: Option<String>,
    /// PEM private key of --tls-cert, or `off`.
    #[arg(long, env = "GRASPD_TLS_KEY")]
    tls_key: Option<String>,
    /// PEM CA of client certificates: mutual TLS, or `off`.
    #[arg(long, env = "GRASPD_TLS_CLIENT_CA")]
    tls_client_ca: Option<String>,
    /// Bearer tokens, one a line, re-read on SIGHUP, or `off` (no token asked for).
    #[arg(long, env = "GRASPD_TOKENS_FILE")]
    tokens_file: Option<String>,
}

#[derive(Debug, Args)]
struct HealthArgs {
    /// The server's address.
    #[arg(long, default_value = "http://127.0.0.1:50051", env = "GRASPD_ADDRESS")]
    address: String,
    /// The service to ask about; empty means the whole server.
    #[arg(long, default_value = "")]
    service: String,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 3.0)]
    timeout_secs: f64,
    /// PEM CA that signs the server's certificate (an `https://` address; default: the
    /// system's roots).
    #[arg(long, env = "GRASPD_TLS_CA")]
    tls_ca: Option<PathBuf>,
    /// PEM client certificate, for a server asking for mutual TLS (with --tls-key).
    #[arg(long, env = "GRASPD_TLS_CLIENT_CERT", requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// PEM private key of --tls-cert.
    #[arg(long, env = "GRASPD_TLS_CLIENT_KEY", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// The name the server's certificate must carry, when not the address's host.
    #[arg(long)]
    tls_server_name: Option<String>,
}

impl ServeArgs {
    fn into_config(self) -> anyhow::Result<Config> {
        let mut config = match &self.config {
            Some(path) => Config::from_file(path)?,
            None => Config::default(),
        };
        if let Some(listen) = self.listen {
            config.listen = listen;
        }
        let path_or_off = |value: String| match value.as_str() {
            "off" | "" => None,
            path => Some(PathBuf::from(path)),
        };
        macro_rules! path {
            ($($field:ident),*) => { $(if let Some(value) = self.$field { config.$field = path_or_off(value); })* };
        }
        path!(robot_store, tls_cert, tls_key, tls_client_ca, tokens_file);
        if let Some(metrics) = self.metrics_listen {
            config.metrics_listen = match metrics.as_str() {
                "off" | "" => None,
                addr => Some(addr.parse().with_context(|| {
                    format!("--metrics-listen: `{addr}` is not an address or `off`")
                })?),
            };
        }
        macro_rules! set {
            ($($field:ident),*) => { $(if let Some(value) = self.$field { config.$field = value; })* };
        }
        macro_rules! limit {
            ($($field:ident),*) => { $(if let Some(value) = self.$field { config.limits.$field = value; })* };
        }
        limit!(
            max_cloud_points,
            max_image_pixels,
            max_ik_targets,
            max_ik_timeout_us,
            max_urdf_bytes,
            max_urdf_joints
        );
        set!(
            max_message_bytes,
            concurrency_limit,
            heavy_concurrency_limit,
            heavy_priority,
            request_timeout_secs,
            shutdown_grace_secs,
            models_dir,
            robots_dir,
            grasp_model,
            device,
            torch_threads,
            policy_batch_rows,
            low_latency,
            log_format,
            log_level,
            rerun
        );
        config.validate()?;
        Ok(config)
    }
}

fn init_logging(config: &Config) -> anyhow::Result<()> {
    let filter = tracing_subscriber::EnvFilter::try_new(&config.log_level)
        .with_context(|| format!("log_level: `{}` is not a valid filter", config.log_level))?;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let installed = match config.log_format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
    installed.map_err(|err| anyhow::anyhow!("cannot install logger: {err}"))
}

fn version_text() -> String {
    format!(
        "graspd {} (libtorch {}, CUDA available: {}, heap: {})",
        env!("CARGO_PKG_VERSION"),
        graspd::learned::LIBTORCH_VERSION,
        if graspd::learned::cuda_available() {
            "yes"
        } else {
            "no"
        },
        graspd::heap::describe()
    )
}

async fn health(args: HealthArgs) -> anyhow::Result<bool> {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::health_client::HealthClient;
    let timeout = Duration::from_secs_f64(args.timeout_secs.max(0.001));
    let mut endpoint = tonic::transport::Endpoint::from_shared(args.address.clone())
        .with_context(|| format!("--address: `{}` is not a URI", args.address))?;
    if let Some(tls) = client_tls(&args)? {
        endpoint = endpoint.tls_config(tls).context("TLS")?;
    }
    let channel = endpoint
        .connect_timeout(timeout)
        .timeout(timeout)
        .connect()
        .await
        .with_context(|| format!("cannot connect to {}", args.address))?;
    let response = HealthClient::new(channel)
        .check(tonic_health::pb::HealthCheckRequest {
            service: args.service.clone(),
        })
        .await
        .with_context(|| format!("health check of `{}` at {}", args.service, args.address))?;
    let status =
        ServingStatus::try_from(response.into_inner().status).unwrap_or(ServingStatus::Unknown);
    writeln_stdout(status.as_str_name())?;
    Ok(status == ServingStatus::Serving)
}

/// The client TLS of `graspd health`: for an `https://` address.
fn client_tls(args: &HealthArgs) -> anyhow::Result<Option<tonic::transport::ClientTlsConfig>> {
    use tonic::transport::{Certificate, ClientTlsConfig, Identity};
    let flags = args.tls_ca.is_some() || args.tls_cert.is_some() || args.tls_server_name.is_some();
    if !args.address.starts_with("https://") {
        if flags {
            anyhow::bail!(
                "--tls-ca, --tls-cert and --tls-server-name need an https:// --address, not `{}`",
                args.address
            );
        }
        return Ok(None);
    }
    let read = |flag: &str, path: &PathBuf| {
        std::fs::read(path).with_context(|| format!("{flag} {}", path.display()))
    };
    let mut tls = ClientTlsConfig::new();
    tls = match &args.tls_ca {
        Some(path) => tls.ca_certificate(Certificate::from_pem(read("--tls-ca", path)?)),
        None => tls.with_native_roots(),
    };
    if let (Some(cert), Some(key)) = (&args.tls_cert, &args.tls_key) {
        tls = tls.identity(Identity::from_pem(
            read("--tls-cert", cert)?,
            read("--tls-key", key)?,
        ));
    }
    if let Some(name) = &args.tls_server_name {
        tls = tls.domain_name(name.clone());
    }
    Ok(Some(tls))
}

fn writeln_stdout(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{text}").context("stdout")
}

fn main() -> anyhow::Result<std::process::ExitCode> {
    let cli = Cli::parse();
    if cli.version {
        writeln_stdout(&version_text())?;
        return Ok(std::process::ExitCode::SUCCESS);
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("graspd-rt")
        .build()
        .context("tokio runtime")?;
    match cli.command {
        None => {
            writeln_stdout(&version_text())?;
            writeln_stdout("usage: graspd serve | graspd health | graspd --help")?;
            Ok(std::process::ExitCode::from(2))
        }
        Some(Command::Serve(args)) => {
            let config = (*args).into_config()?;
            init_logging(&config)?;
            tracing::info!(heap = %graspd::heap::describe(), "heap");
            runtime.block_on(graspd::server::serve(
                config,
                graspd::server::termination_signal(),
            ))?;
            Ok(std::process::ExitCode::SUCCESS)
        }
        Some(Command::Health(args)) => {
            let serving = runtime.block_on(health(args))?;
            Ok(if serving {
                std::process::ExitCode::SUCCESS
            } else {
                std::process::ExitCode::FAILURE
            })
        }
    }
}
