//! Serving: binds the gRPC listener, stacks the call layer, health, reflection and the
//! `GraspPlanner` service behind TLS and the bearer-token check when configured, exports
//! Prometheus metrics, reloads the tokens on SIGHUP, and shuts down gracefully (health turns
//! NOT_SERVING, in-flight calls drain within the grace period).

use std::future::Future;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use anyhow::Context as _;
use tokio::net::TcpListener;
use tonic::codec::CompressionEncoding;
use tonic::transport::Server;
use tonic::transport::server::TcpIncoming;

use crate::auth::{self, AuthLayer, TokenStore};
use crate::config::Config;
use crate::cpu_latency::{self, CpuLatencyRequest};
use graspd_pipeline::{Pipeline, RobotRegistry, RobotStore};

use crate::inspect::Inspector;
use crate::learned::{self, ModelRegistry, ServedModels};
use crate::rpc::call::{CallLayer, CallLimits, DURATION_SECONDS};
use crate::rpc::heavy::HeavyPool;
use crate::rpc::pb::grasp_planner_server::GraspPlannerServer;
use crate::rpc::{Planner, pb};

/// HTTP/2 flow-control windows. The HTTP/2 layer ends a connection (GOAWAY, "too many small
/// DATA frames") once the framing overhead of the small frames it holds unread passes half the
/// connection window. A stream's window bounds what one stream can leave unread, so with a
/// 256 KiB stream window and a 16 MiB connection window a client streaming the smallest
/// observations faster than it reads the answers is slowed by flow control instead of being
/// cut off. 256 KiB a stream still moves a full-frame cloud at hundreds of MB/s on a LAN.
const STREAM_WINDOW_BYTES: u32 = 256 * 1024;
const CONNECTION_WINDOW_BYTES: u32 = 16 * 1024 * 1024;

/// Buckets of the call-duration histogram, seconds: 100 µs … 30 s.
const DURATION_BUCKETS: [f64; 14] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0, 5.0, 30.0,
];

/// Metric: bytes in the heap's live allocations.
pub const HEAP_ALLOCATED_BYTES: &str = "graspd_heap_allocated_bytes";
/// Metric: bytes of the heap's resident pages (live, metadata, freed pages not yet returned).
pub const HEAP_RESIDENT_BYTES: &str = "graspd_heap_resident_bytes";
/// How often the heap gauges are read.
const HEAP_PERIOD: std::time::Duration = std::time::Duration::from_secs(1);

/// Installs the Prometheus recorder and serves `/metrics` on `addr`, with the heap's gauges
/// read every [`HEAP_PERIOD`] where the heap reports them (see [`crate::heap::usage`]).
pub fn install_metrics(addr: SocketAddr) -> anyhow::Result<()> {
    metrics_exporter_prometheus::PrometheusBuilder::new()
        .with_http_listener(addr)
        .set_buckets_for_metric(
            metrics_exporter_prometheus::Matcher::Full(DURATION_SECONDS.to_owned()),
            &DURATION_BUCKETS,
        )
        .context("metrics buckets")?
        .install()
        .with_context(|| format!("cannot serve metrics on {addr}"))?;
    tracing::info!(%addr, "metrics on http://{addr}/metrics");
    if crate::heap::usage().is_some() {
        tokio::spawn(async {
            let mut ticks = tokio::time::interval(HEAP_PERIOD);
            loop {
                ticks.tick().await;
                if let Some(usage) = crate::heap::usage() {
                    #[allow(clippy::cast_precision_loss)] // exact below 2^53 bytes
                    {
                        metrics::gauge!(HEAP_ALLOCATED_BYTES).set(usage.allocated as f64);
                        metrics::gauge!(HEAP_RESIDENT_BYTES).set(usage.resident as f64);
                    }
                }
            }
        });
    }
    Ok(())
}

/// Binds `config.listen` and runs the server until `shutdown` resolves, then drains for at most
/// the grace period.
pub async fn serve(
    config: Config,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let listener = TcpListener::bind(config.listen)
        .await
        .with_context(|| format!("cannot listen on {}", config.listen))?;
    serve_on(config, listener, shutdown).await
}

/// Runs the server on a bound listener (an in-process server for benchmarks and tests binds
/// port 0 and reads the port from the listener first).
pub async fn serve_on(
    config: Config,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    config.validate()?;
    let tls = config
        .tls_files()
        .map(|files| files.server_config())
        .transpose()?;
    let tokens = config
        .tokens_file
        .as_deref()
        .map(TokenStore::load)
        .transpose()?
        .map(Arc::new);
    // Built now, so a key that is not the certificate's stops the server before models load.
    let mut builder = Server::builder()
        .initial_stream_window_size(STREAM_WINDOW_BYTES)
        .initial_connection_window_size(CONNECTION_WINDOW_BYTES);
    if let Some(tls) = tls {
        builder = builder.tls_config(tls).with_context(|| {
            let shown = |path: Option<&Path>| {
                path.map_or_else(|| "(none)".to_owned(), |p| p.display().to_string())
            };
            format!(
                "TLS: cannot serve with tls_cert {}, tls_key {} and tls_client_ca {}",
                shown(config.tls_cert.as_deref()),
                shown(config.tls_key.as_deref()),
                shown(config.tls_client_ca.as_deref()),
            )
        })?;
    }

    // Held until the server stops: the kernel ends the request when the device closes.
    let _latency_request = latency_request(&config)?;
    if let Some(addr) = config.metrics_listen {
        install_metrics(addr)?;
    }
    log_security(&config, tokens.as_deref());
    let (planner, inspector, reloadable) = planner(&config)?;
    let _reload = reload_on_hangup(tokens.clone(), reloadable)?;
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<GraspPlannerServer<Planner>>().await;
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection_v1 = reflection().build_v1().context("reflection service")?;
    let reflection_v1alpha = reflection().build_v1alpha().context("reflection service")?;
    let planner_service = GraspPlannerServer::new(planner)
        .max_decoding_message_size(config.max_message_bytes)
        .max_encoding_message_size(config.max_message_bytes)
        .accept_compressed(CompressionEncoding::Gzip);

    let local = listener.local_addr().context("listener address")?;
    tracing::info!(addr = %local, version = env!("CARGO_PKG_VERSION"), "graspd listening on {local}");

    let (drain_tx, drain_rx) = tokio::sync::watch::channel(false);
    let grace = config.shutdown_grace();
    let on_signal = async move {
        shutdown.await;
        tracing::info!(
            grace_secs = grace.as_secs_f64(),
            "shutting down: draining in-flight calls"
        );
        health
            .set_not_serving::<GraspPlannerServer<Planner>>()
            .await;
        // Ignore the error: nobody waits on the grace timer once the server has stopped.
        let _ = drain_tx.send(true);
    };
    // The call layer is outside the token check, so refused calls are counted and timed like
    // any other (code UNAUTHENTICATED).
    let server = builder
        .layer(CallLayer::new(CallLimits {
            concurrency_limit: config.concurrency_limit,
            heavy_concurrency_limit: config.heavy_concurrency_limit,
            request_timeout: config.request_timeout(),
            max_message_bytes: config.max_message_bytes,
        }))
        .layer(AuthLayer::new(tokens))
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(planner_service)
        .serve_with_incoming_shutdown(
            // Answers are small frames written back to back: without TCP_NODELAY, Nagle holds
            // the trailers of a unary answer until the client acknowledges its data.
            TcpIncoming::from(listener).with_nodelay(Some(true)),
            on_signal,
        );
    let grace_timer = async move {
        let mut drain_rx = drain_rx;
        while !*drain_rx.borrow() {
            if drain_rx.changed().await.is_err() {
                std::future::pending::<()>().await;
            }
        }
        tokio::time::sleep(grace).await;
    };
    tokio::select! {
        result = server => result.context("gRPC server")?,
        () = grace_timer => tracing::warn!("grace period over: stopping with calls still in flight"),
    }
    inspector.flush();
    tracing::info!("stopped");
    Ok(())
}

/// Logs how the listener is secured, and warns when tokens would travel in plaintext.
fn log_security(config: &Config, tokens: Option<&TokenStore>) {
    match (&config.tls_cert, &config.tls_client_ca) {
        (Some(cert), Some(ca)) => tracing::info!(
            tls_cert = %cert.display(),
            tls_client_ca = %ca.display(),
            "mutual TLS: clients must present a certificate signed by tls_client_ca"
        ),
        (Some(cert), None) => tracing::info!(tls_cert = %cert.display(), "TLS on"),
        (None, _) => tracing::info!("TLS off: the listener speaks plaintext"),
    }
    if let Some(store) = tokens {
        metrics::gauge!(auth::TOKENS).set(store.len() as f64);
        tracing::info!(
            tokens = store.len(),
            tokens_file = %store.path().display(),
            "bearer tokens required (health and reflection stay open); SIGHUP reloads the file"
        );
        if store.is_empty() {
            tracing::warn!(
                tokens_file = %store.path().display(),
                "the token file holds no token: every call but health and reflection is refused"
            );
        }
        if config.tls_cert.is_none() {
            tracing::warn!(
                "bearer tokens without TLS travel in plaintext: set tls_cert and tls_key, or \
                 terminate TLS in front of the server"
            );
        }
    }
}

/// Aborts the task when dropped: the SIGHUP listener ends with the server.
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Listens for SIGHUP from now on (so a SIGHUP never kills the server) and re-reads the token
/// file on each; a file that cannot be read or parsed leaves the previous tokens in force.
fn reload_on_hangup(
    tokens: Option<Arc<TokenStore>>,
    models: Reloadable,
) -> anyhow::Result<Option<AbortOnDrop>> {
    #[cfg(unix)]
    {
        let mut hangup = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())
            .context("cannot listen for SIGHUP")?;
        let task = tokio::spawn(async move {
            while hangup.recv().await.is_some() {
                match &tokens {
                    Some(store) => store.reload_logged(),
                    None => tracing::info!("SIGHUP: no tokens_file to reload"),
                }
                let (served, pipeline) = (Arc::clone(&models.0), models.1.clone());
                // Loading TorchScript files blocks: off the async workers.
                let reloaded =
                    tokio::task::spawn_blocking(move || served.reload_logged(&pipeline)).await;
                if let Err(err) = reloaded {
                    tracing::error!(%err, "SIGHUP: the model reload failed");
                }
            }
        });
        Ok(Some(AbortOnDrop(task)))
    }
    #[cfg(not(unix))]
    {
        drop((tokens, models));
        Ok(None)
    }
}

/// What SIGHUP reloads the models of: the served models and the pipeline ranking with them.
type Reloadable = (Arc<ServedModels>, Pipeline);

/// With `low_latency`, the CPU latency request at 0 µs.
fn latency_request(config: &Config) -> anyhow::Result<Option<CpuLatencyRequest>> {
    let request = config
        .low_latency
        .then(CpuLatencyRequest::hold_zero)
        .transpose()?;
    if request.is_some() {
        tracing::info!(
            device = cpu_latency::DEVICE,
            "low latency: CPU latency limit held at 0 µs, idle cores poll"
        );
    }
    Ok(request)
}

/// The service's state: the models (on the configured device), the built-in robots, and the
/// PlanGrasps pipeline recording through the inspector.
fn planner(config: &Config) -> anyhow::Result<(Planner, Arc<Inspector>, Reloadable)> {
    let device = learned::resolve_device(config.device)?;
    learned::set_cpu_threads(config.torch_threads);
    let models = ModelRegistry::load_dir(&config.models_dir, device);
    for refused in models.refused() {
        tracing::error!(path = %refused.path.display(), reason = %refused.reason, "model refused");
    }
    let scorers = models.scorers(Some(config.grasp_model.as_str()).filter(|n| !n.is_empty()));
    if !config.grasp_model.is_empty() && scorers.default_name() != Some(&config.grasp_model) {
        tracing::error!(grasp_model = %config.grasp_model, loaded = ?scorers.names(),
            "the configured grasp model is not loaded; the default is the first loaded");
    }
    tracing::info!(
        device = learned::device_name(device),
        models = ?models.names(),
        refused = models.refused().len(),
        grasp_model = scorers.default_name().unwrap_or("none: learned ranking is refused"),
        models_dir = %config.models_dir.display(),
        "models loaded"
    );
    let mut robots = RobotRegistry::with_builtins(&config.robots_dir)
        .with_context(|| format!("robots_dir {}", config.robots_dir.display()))?;
    if let Some(dir) = &config.robot_store {
        robots = robots.with_store(RobotStore::open(dir).context("robot_store")?);
        tracing::info!(robot_store = %dir.display(), "registered robots are kept in the store");
    }
    tracing::info!(robots = ?robots.names(), robots_dir = %config.robots_dir.display(), "robots loaded");
    let inspector = Arc::new(Inspector::open(&config.rerun)?);
    let pipeline = Pipeline::new(Arc::new(robots), scorers, Arc::clone(&inspector) as _);
    let served = Arc::new(ServedModels::new(
        models,
        config.models_dir.clone(),
        device,
        Some(config.grasp_model.clone()).filter(|n| !n.is_empty()),
    ));
    let heavy = HeavyPool::new(0, config.heavy_priority).context("the planner's threads")?;
    tracing::info!(
        threads = heavy.threads(),
        priority = ?config.heavy_priority,
        "PlanGrasps computes on threads of its own"
    );
    let planner = Planner::new(
        Arc::clone(&served),
        pipeline.clone(),
        Arc::new(heavy),
        config.limits,
    )
    .with_policy_batch_rows(config.policy_batch_rows);
    Ok((planner, inspector, (served, pipeline)))
}

/// Resolves on SIGTERM or SIGINT (Ctrl-C).
pub async fn termination_signal() {
    let ctrl_c = async {
        if let Err(err) = tokio::signal::ctrl_c().await {
            tracing::error!(%err, "cannot listen for SIGINT");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(err) => {
                tracing::error!(%err, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => tracing::info!("SIGINT received"),
        () = term => tracing::info!("SIGTERM received"),
    }
}
