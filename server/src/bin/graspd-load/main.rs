//! `graspd-load`: an open-loop gRPC load generator for graspd. It sends a mix of SolveIK,
//! PlanGrasps and StepPolicy calls at a fixed offered rate (optionally ramped, optionally in
//! several steps), measures every call's latency from its scheduled send time into HDR
//! histograms, counts errors by status code, and prints one JSON row per (RPC, phase) on stdout.
//! It only sends to loopback, and stops by itself.

mod driver;
mod ledger;
mod mix;
mod outcome;
mod procfs;
mod row;
mod schedule;
mod tally;
mod target;
mod workload;

use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context as _, bail, ensure};
use clap::Parser;
use tonic::transport::Endpoint;

use crate::driver::{Client, Settings, stderr_line};
use crate::mix::{Mix, Rpc};
use crate::schedule::Schedule;
use crate::target::TargetKind;
use crate::workload::{Workload, WorkloadSpec};

/// The highest offered rate accepted, calls per second.
const MAX_RATE: f64 = 1_000_000.0;

#[derive(Debug, Parser)]
#[command(
    name = "graspd-load",
    version,
    about = "Open-loop gRPC load generator for graspd (loopback targets only)",
    long_about = "Open-loop gRPC load generator for graspd. Calls are sent at their scheduled \
                  times whether or not earlier calls have been answered, and each call's \
                  latency runs from its scheduled time (no coordinated omission). Prints one \
                  JSON row per (RPC, phase) on stdout and progress on stderr.\n\n\
                  Targets: only loopback addresses (127.0.0.0/8, [::1], localhost). A compose \
                  deployment is load-tested through the port its balancer publishes on \
                  loopback (--compose); any other address is refused before a connection is \
                  tried.\n\n\
                  The run stops by itself: ramp + steps x duration (+ settles), then at most \
                  --drain seconds for calls in flight. Every scheduled call is counted: OK, an \
                  error by status code, IN_FLIGHT_CAP (not sent: --max-in-flight calls were \
                  out) or UNFINISHED (still out after the drain)."
)]
struct Cli {
    /// The server, host:port on loopback: 127.0.0.0/8, [::1] or localhost. Nothing else.
    #[arg(long, default_value = "127.0.0.1:50051")]
    target: String,
    /// The target is a compose deployment's balancer, reached through its port published on
    /// loopback (rows say target=compose). The loopback rule still holds.
    #[arg(long, alias = "allow-compose")]
    compose: bool,
    /// Call weights: ik (SolveIK, one target), plan (PlanGrasps, full D435 frame), policy
    /// (StepPolicy, one observation); and the faults of a soak: invalid (malformed requests of
    /// every RPC), oversized (past the server's default limits), disconnect (a full frame on a
    /// connection of its own, closed after 1-40 ms).
    #[arg(long, default_value = "ik=1,plan=0,policy=0")]
    mix: Mix,
    /// Steady offered rate, calls per second, all RPCs together.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Several steady rates run one after another, each for --duration (instead of --rate),
    /// e.g. 5000,10000,20000.
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    steps: Vec<f64>,
    /// Rate at the start of the ramp, calls per second.
    #[arg(long, default_value_t = 0.0)]
    rate_start: f64,
    /// Seconds over which the rate rises linearly from --rate-start to the first steady rate
    /// (its calls are reported as phase "ramp"); 0: no ramp.
    #[arg(long, default_value_t = 0.0)]
    ramp: f64,
    /// Seconds each steady rate lasts.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Seconds of silence between steps, for a backlog to drain.
    #[arg(long, default_value_t = 0.0)]
    settle: f64,
    /// HTTP/2 connections, used in turn.
    #[arg(long, default_value_t = 4)]
    connections: usize,
    /// Calls in flight at most; a call due beyond it is not sent and counts as IN_FLIGHT_CAP.
    #[arg(long, default_value_t = 1024)]
    max_in_flight: usize,
    /// Each call's deadline, seconds (sent as grpc-timeout; DEADLINE_EXCEEDED past it).
    #[arg(long, default_value_t = 10.0)]
    timeout: f64,
    /// Seconds calls in flight may finish after sending ends; later ones count as UNFINISHED.
    #[arg(long, default_value_t = 10.0)]
    drain: f64,
    /// Refuse a run that would schedule more calls than this.
    #[arg(long, default_value_t = 20_000_000)]
    max_calls: u64,
    /// Worker threads of the client runtime (default: one per core; 1: a single-threaded
    /// runtime).
    #[arg(long)]
    threads: Option<usize>,
    /// The robot of SolveIK calls (targets: its forward kinematics of random joints).
    #[arg(long, default_value = "ur5e")]
    robot: String,
    /// The policy of StepPolicy calls (random observations of its input size).
    #[arg(long, default_value = "grasp_lift")]
    policy: String,
    /// Distinct 640x480 depth frames (random boxes on a table) for PlanGrasps.
    #[arg(long, default_value_t = 4)]
    frames: usize,
    /// Seed of targets, observations, frames and the RPC draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The server's process id, to report its resident memory (rss_mb_start, rss_mb_end).
    #[arg(long)]
    server_pid: Option<u32>,
    /// No progress lines on stderr.
    #[arg(long, short)]
    quiet: bool,
}

/// A finite, non-negative number of seconds.
fn seconds(name: &str, value: f64) -> anyhow::Result<Duration> {
    ensure!(
        value.is_finite() && (0.0..=86_400.0).contains(&value),
        "--{name}: {value} is not between 0 and 86400 seconds"
    );
    Ok(Duration::from_secs_f64(value))
}

/// The checked plan of a run: schedule and driver settings.
fn plan(cli: &Cli) -> anyhow::Result<(Schedule, Settings)> {
    let steps = if cli.steps.is_empty() {
        vec![cli.rate]
    } else {
        cli.steps.clone()
    };
    for &rate in steps.iter().chain([&cli.rate_start]) {
        ensure!(
            rate.is_finite() && (0.0..=MAX_RATE).contains(&rate),
            "rates must be between 0 and {MAX_RATE} calls/s, not {rate}"
        );
    }
    ensure!(
        steps.iter().all(|&r| r > 0.0),
        "steady rates must be positive"
    );
    let duration = seconds("duration", cli.duration)?;
    ensure!(!duration.is_zero(), "--duration must be positive");
    let schedule = Schedule::new(
        cli.rate_start,
        seconds("ramp", cli.ramp)?,
        &steps,
        duration,
        seconds("settle", cli.settle)?,
    );
    ensure!(
        schedule.calls() <= cli.max_calls,
        "the run would schedule {} calls, more than --max-calls {}",
        schedule.calls(),
        cli.max_calls
    );
    ensure!(
        (1..=256).contains(&cli.connections),
        "--connections must be between 1 and 256"
    );
    ensure!(
        (1..=1_000_000).contains(&cli.max_in_flight),
        "--max-in-flight must be between 1 and 1000000"
    );
    let call_timeout = seconds("timeout", cli.timeout)?;
    ensure!(!call_timeout.is_zero(), "--timeout must be positive");
    let settings = Settings {
        mix: cli.mix.clone(),
        seed: cli.seed,
        max_in_flight: cli.max_in_flight,
        call_timeout,
        drain: seconds("drain", cli.drain)?,
        server_pid: cli.server_pid,
        progress: !cli.quiet,
        uri: String::new(),
    };
    Ok((schedule, settings))
}

/// `n` HTTP/2 connections to `uri`, each its own channel.
async fn connect(uri: &str, n: usize, buffer: usize) -> anyhow::Result<Vec<Client>> {
    let endpoint = Endpoint::from_shared(uri.to_owned())
        .with_context(|| format!("`{uri}` is not a URI"))?
        .tcp_nodelay(true)
        .connect_timeout(Duration::from_secs(5))
        .buffer_size(buffer);
    let mut clients = Vec::with_capacity(n);
    for _ in 0..n {
        let channel = endpoint
            .connect()
            .await
            .with_context(|| format!("cannot connect to {uri}"))?;
        clients.push(Client::new(channel).max_decoding_message_size(64 << 20));
    }
    Ok(clients)
}

/// One call of every RPC the mix sends, before the clock starts: a workload the server refuses
/// stops the run here with the server's message, not as a million errors.
async fn probe(client: &Client, workload: &Workload, mix: &Mix) -> anyhow::Result<()> {
    for rpc in Rpc::ALL
        .into_iter()
        .filter(|&rpc| mix.sends(rpc) && !rpc.is_fault())
    {
        let Some(call) = workload.call(rpc, 0) else {
            bail!("no {} request was prepared", rpc.method());
        };
        let mut client = client.clone();
        let answer = match call {
            workload::Call::SolveIk(r) => client.solve_ik(r).await.map(drop),
            workload::Call::PlanGrasps(r) => client.plan_grasps(*r).await.map(drop),
            workload::Call::StepPolicy(r) => client.step_policy(r).await.map(drop),
            workload::Call::Disconnect(..) => continue,
        };
        answer.map_err(|status| {
            anyhow::anyhow!(
                "probe {} failed: {} {}",
                rpc.method(),
                outcome::code_name(status.code()),
                status.message()
            )
        })?;
    }
    Ok(())
}

async fn load(cli: Cli, client_threads: usize) -> anyhow::Result<()> {
    let kind = if cli.compose {
        TargetKind::Compose
    } else {
        TargetKind::Loopback
    };
    let target = target::parse(&cli.target, kind).context("--target")?;
    let (schedule, mut settings) = plan(&cli)?;
    settings.uri = target.uri();
    let clients = connect(&target.uri(), cli.connections, cli.max_in_flight).await?;
    let first = clients.first().context("no connection")?;
    let spec = WorkloadSpec {
        robot: cli.robot.clone(),
        ik_targets: 1000,
        policy: cli.policy.clone(),
        observations: 256,
        frames: cli.frames,
        seed: cli.seed,
    };
    let workload = Workload::prepare(&mut first.clone(), &cli.mix, &spec).await?;
    probe(first, &workload, &cli.mix).await?;
    if let Some(pixels) = workload.frame_pixels() {
        stderr_line(&format!(
            "PlanGrasps: {} depth frames of {pixels} pixels",
            cli.frames.max(1)
        ));
    }
    stderr_line(&format!(
        "{} calls over {:.1} s to {} ({}), mix {}, {} connections, at most {} in flight",
        schedule.calls(),
        schedule.length().as_secs_f64(),
        target.addr,
        kind.name(),
        cli.mix,
        clients.len(),
        cli.max_in_flight
    ));
    let reports = driver::run(clients, Arc::new(workload), &schedule, &settings).await?;
    let facts = row::RunFacts {
        target: kind.name(),
        address: target.addr.to_string(),
        mix: cli.mix.to_string(),
        connections: cli.connections,
        in_flight_cap: cli.max_in_flight,
        client_threads,
        timeout_s: cli.timeout,
    };
    let sent: Vec<Rpc> = Rpc::ALL
        .into_iter()
        .filter(|&rpc| cli.mix.sends(rpc))
        .collect();
    let rows = row::rows(&reports, &facts, &sent);
    {
        use std::io::Write as _;
        let _ = write!(std::io::stderr().lock(), "{}", row::table(&rows));
    }
    row::write_json(&rows, &mut std::io::stdout().lock()).context("stdout")
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let threads = match cli.threads {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(2, std::num::NonZero::get),
    };
    // One thread: a current-thread runtime, with no hand-offs between workers at all.
    let mut builder = if threads == 1 {
        tokio::runtime::Builder::new_current_thread()
    } else {
        let mut builder = tokio::runtime::Builder::new_multi_thread();
        builder.worker_threads(threads);
        builder
    };
    let runtime = builder
        .thread_name("graspd-load")
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let result = runtime.block_on(load(cli, threads));
    // Calls still out after the drain are abandoned, not awaited.
    runtime.shutdown_timeout(Duration::from_millis(100));
    result
}
