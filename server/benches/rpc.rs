//! Round trips over loopback gRPC against an in-process server (PROTOCOLS §1 and §4): SolveIK
//! for one UR5e target per call and for batches of 1000, StepPolicy unary, and StreamPolicy
//! paced at 1 kHz beside the same pacing with no call (what the machine misses by itself).
//! `--low-latency` serves with the CPU latency limit held at 0 µs. Prints a table, then one
//! JSON object per row.
//!
//! `cargo bench -p graspd --bench rpc -- [--policy NAME] [--models-dir DIR] [--calls N]
//! [--torch-threads N] [--low-latency]`

// A benchmark harness, not library code: a failed call should stop it loudly.
#![allow(clippy::indexing_slicing, clippy::expect_used, missing_docs)]

use std::time::{Duration, Instant};

use graspd::config::Config;
use graspd::rpc::pb;
use graspd::rpc::pb::grasp_planner_client::GraspPlannerClient;
use tonic::transport::Channel;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn stats(mut us: Vec<f64>) -> (f64, f64, f64) {
    us.sort_by(f64::total_cmp);
    let mean = us.iter().sum::<f64>() / us.len().max(1) as f64;
    (percentile(&us, 0.5), percentile(&us, 0.99), mean)
}

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// The floor: a 100-byte message echoed over loopback TCP between the same two runtimes.
async fn tcp_floor(
    addr: std::net::SocketAddr,
    calls: usize,
) -> anyhow::Result<(String, f64, f64, String)> {
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
    let mut socket = tokio::net::TcpStream::connect(addr).await?;
    socket.set_nodelay(true)?;
    let message = [7_u8; 100];
    let mut answer = [0_u8; 100];
    let mut us = Vec::with_capacity(calls);
    for i in 0..calls + 100 {
        let start = Instant::now();
        socket.write_all(&message).await?;
        socket.read_exact(&mut answer).await?;
        if i >= 100 {
            us.push(start.elapsed().as_secs_f64() * 1e6);
        }
    }
    let (p50, p99, _) = stats(us);
    Ok((
        "TCP echo (floor)".to_owned(),
        p50,
        p99,
        format!(
            r#"{{"protocol":"loopback_floor","transport":"tcp echo, 100 B","calls":{calls},"p50_us":{p50:.1},"p99_us":{p99:.1}}}"#
        ),
    ))
}

async fn ik_targets(client: &mut GraspPlannerClient<Channel>, n: usize) -> Vec<pb::Pose> {
    // FK of a deterministic spread of configurations within the UR5e's limits.
    let configurations = (0..n)
        .map(|i| {
            let t = i as f64 * 0.618_033_988_75;
            pb::JointPositions {
                positions: (0..6)
                    .map(|j| ((t * (j as f64 + 1.3)).fract() - 0.5) * 4.0)
                    .collect(),
            }
        })
        .collect();
    let response = client
        .forward_kinematics(pb::ForwardKinematicsRequest {
            robot: "ur5e".into(),
            configurations,
            all_links: false,
            tip_from_tcp: None,
        })
        .await
        .expect("FK of the targets");
    response
        .into_inner()
        .results
        .into_iter()
        .filter_map(|r| r.tcp_in_base)
        .collect()
}

/// The server's two addresses: gRPC, and a plain TCP echo on the same runtime (the floor).
struct Served {
    grpc: std::net::SocketAddr,
    echo: std::net::SocketAddr,
    stop: tokio::sync::oneshot::Sender<()>,
    thread: std::thread::JoinHandle<()>,
}

/// Echoes every read back on each connection: the loopback round trip with no HTTP/2 or gRPC.
async fn echo(listener: tokio::net::TcpListener) {
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
    while let Ok((mut socket, _)) = listener.accept().await {
        let _ = socket.set_nodelay(true);
        tokio::spawn(async move {
            let mut buffer = [0_u8; 256];
            while let Ok(n) = socket.read(&mut buffer).await {
                if n == 0 || socket.write_all(&buffer[..n]).await.is_err() {
                    break;
                }
            }
        });
    }
}

/// Starts the server on its own multi-threaded runtime and thread, as a separate process would
/// have it: the client's runtime below never shares a worker with it.
fn start_server(config: Config) -> anyhow::Result<Served> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    listener.set_nonblocking(true)?;
    let grpc = listener.local_addr()?;
    let echo_listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    echo_listener.set_nonblocking(true)?;
    let echo_addr = echo_listener.local_addr()?;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let thread = std::thread::Builder::new()
        .name("server".into())
        .spawn(move || {
            let served = runtime.block_on(async move {
                tokio::spawn(echo(tokio::net::TcpListener::from_std(echo_listener)?));
                let listener = tokio::net::TcpListener::from_std(listener)?;
                graspd::server::serve_on(config, listener, async {
                    let _ = stop_rx.await;
                })
                .await
            });
            if let Err(err) = served {
                eprintln!("server failed: {err:#}");
            }
        })?;
    Ok(Served {
        grpc,
        echo: echo_addr,
        stop: stop_tx,
        thread,
    })
}

/// Sleeps until `due` with the OS's high-resolution timer (tokio's timer wheel rounds to whole
/// milliseconds, too coarse to pace a 1 kHz loop).
fn sleep_until(due: Instant) {
    let now = Instant::now();
    if due > now {
        std::thread::sleep(due - now);
    }
}

/// What a paced loop loses outside its own code, read before and after it: CPU time the
/// hypervisor took from the machine (`/proc/stat`'s steal, in 10 ms ticks) and how long the
/// loop's thread waited for a CPU inside it (`/proc/thread-self/schedstat`). `None` off Linux.
struct Stalls {
    steal_ms: Option<u64>,
    run_delay_ms: Option<f64>,
}

impl Stalls {
    fn now() -> Self {
        let steal = std::fs::read_to_string("/proc/stat").ok();
        let schedstat = std::fs::read_to_string("/proc/thread-self/schedstat").ok();
        Self {
            steal_ms: steal.as_deref().and_then(|stat| {
                let ticks: u64 = stat
                    .lines()
                    .next()?
                    .split_whitespace()
                    .nth(8)?
                    .parse()
                    .ok()?;
                Some(ticks * 10)
            }),
            run_delay_ms: schedstat.as_deref().and_then(|stat| {
                let ns: f64 = stat.split_whitespace().nth(1)?.parse().ok()?;
                Some(ns / 1e6)
            }),
        }
    }

    /// Both since `self`, as JSON fields (`null` when unknown).
    fn json_since(&self) -> String {
        let now = Self::now();
        let steal = match (self.steal_ms, now.steal_ms) {
            (Some(before), Some(now)) => now.saturating_sub(before).to_string(),
            _ => "null".to_owned(),
        };
        let run_delay = match (self.run_delay_ms, now.run_delay_ms) {
            (Some(before), Some(now)) => format!("{:.1}", now - before),
            _ => "null".to_owned(),
        };
        format!(r#""steal_ms":{steal},"loop_run_delay_ms":{run_delay}"#)
    }
}

/// One row of the report: label, p50 and p99 (µs), and its JSON object.
type Row = (String, f64, f64, String);

/// SolveIK for the UR5e: one target per call, then batches of 1000.
async fn solve_ik_rows(
    client: &mut GraspPlannerClient<Channel>,
    calls: usize,
) -> anyhow::Result<Vec<Row>> {
    let targets = ik_targets(client, 1000).await;
    let single = |pose: &pb::Pose| pb::SolveIkRequest {
        robot: "ur5e".into(),
        targets_in_base: vec![*pose],
        ..Default::default()
    };
    for pose in targets.iter().take(100) {
        client.solve_ik(single(pose)).await?;
    }
    let mut us = Vec::with_capacity(calls);
    for i in 0..calls {
        let start = Instant::now();
        client.solve_ik(single(&targets[i % targets.len()])).await?;
        us.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let (p50, p99, mean) = stats(us);
    let single_rate = 1e6 / mean;
    let mut rows = vec![(
        "SolveIK ur5e, 1 target".to_owned(),
        p50,
        p99,
        format!(
            r#"{{"protocol":"ik_rpc","robot":"ur5e","solver":"graspd-analytic","targets_per_call":1,"calls":{calls},"p50_us":{p50:.1},"p99_us":{p99:.1},"targets_per_s":{single_rate:.0}}}"#
        ),
    )];
    let batch = pb::SolveIkRequest {
        robot: "ur5e".into(),
        targets_in_base: targets.clone(),
        ..Default::default()
    };
    let mut us = Vec::new();
    for _ in 0..30 {
        let start = Instant::now();
        let answer = client.solve_ik(batch.clone()).await?;
        us.push(start.elapsed().as_secs_f64() * 1e6);
        assert_eq!(answer.into_inner().results.len(), targets.len());
    }
    let (p50, p99, mean) = stats(us);
    let batch_rate = targets.len() as f64 * 1e6 / mean;
    rows.push((format!("SolveIK ur5e, {} targets", targets.len()), p50, p99, format!(
        r#"{{"protocol":"ik_rpc","robot":"ur5e","solver":"graspd-analytic","targets_per_call":{},"calls":30,"p50_us":{p50:.1},"p99_us":{p99:.1},"targets_per_s":{batch_rate:.0},"vs_single":{:.1}}}"#,
        targets.len(),
        batch_rate / single_rate
    )));
    Ok(rows)
}

/// StepPolicy unary, one observation per call.
async fn step_policy_row(
    client: &mut GraspPlannerClient<Channel>,
    policy: &str,
    obs: &[f32],
    calls: usize,
) -> anyhow::Result<Row> {
    let request = pb::StepPolicyRequest {
        model: policy.to_owned(),
        observations: obs.to_vec(),
        batch_size: 1,
    };
    for _ in 0..200 {
        client.step_policy(request.clone()).await?;
    }
    let mut us = Vec::with_capacity(calls);
    let mut inference = Vec::with_capacity(calls);
    for _ in 0..calls {
        let start = Instant::now();
        let answer = client.step_policy(request.clone()).await?;
        us.push(start.elapsed().as_secs_f64() * 1e6);
        inference.push(f64::from(answer.into_inner().inference_us));
    }
    let (p50, p99, _) = stats(us);
    let inference_p50 = stats(inference).0;
    Ok((
        "StepPolicy".to_owned(),
        p50,
        p99,
        format!(
            r#"{{"protocol":"policy","rpc":"StepPolicy","model":"{policy}","calls":{calls},"p50_us":{p50:.1},"p99_us":{p99:.1},"missed_ticks":0,"inference_p50_us":{inference_p50:.0}}}"#
        ),
    ))
}

/// The same forward pass in this process, no RPC: back to back, after each 1 ms of sleep as a
/// 1 kHz loop has it, and after 1 ms of spinning (the thread never sleeps). What a gap costs is
/// the machine's, and every paced figure below carries it.
fn forward_rows(
    models_dir: &std::path::Path,
    policy: &str,
    obs: &[f32],
    calls: usize,
    torch_threads: usize,
) -> anyhow::Result<Vec<Row>> {
    graspd::learned::set_cpu_threads(torch_threads);
    let registry = graspd::learned::ModelRegistry::load_dir(models_dir, tch::Device::Cpu);
    let loaded = registry
        .get(policy)
        .ok_or_else(|| anyhow::anyhow!("no {policy}"))?;
    let gap = Duration::from_millis(1);
    let mut rows = Vec::new();
    for (label, gap_kind) in [
        ("back to back", "none"),
        ("after 1 ms asleep", "sleep"),
        ("after 1 ms spinning", "spin"),
    ] {
        let mut us = Vec::with_capacity(calls);
        for _ in 0..calls {
            match gap_kind {
                "sleep" => std::thread::sleep(gap),
                "spin" => {
                    let until = Instant::now() + gap;
                    while Instant::now() < until {
                        std::hint::spin_loop();
                    }
                }
                _ => {}
            }
            let start = Instant::now();
            loaded.model.forward("observations", obs, 1, obs.len())?;
            us.push(start.elapsed().as_secs_f64() * 1e6);
        }
        let (p50, p99, _) = stats(us);
        let gap_us = if gap_kind == "none" {
            0
        } else {
            gap.as_micros()
        };
        rows.push((format!("forward in-process, {label}"), p50, p99, format!(
            r#"{{"protocol":"policy","rpc":"none (in-process forward)","model":"{policy}","gap":"{gap_kind}","gap_us":{gap_us},"calls":{calls},"p50_us":{p50:.1},"p99_us":{p99:.1},"missed_ticks":0}}"#
        )));
    }
    Ok(rows)
}

/// Ticks of the paced rows, one a millisecond.
const TICKS: u64 = 10_000;
const PERIOD: Duration = Duration::from_millis(1);

/// The pacing alone, no RPC: how often this machine wakes a 1 kHz loop more than a period late
/// by itself. Both paced rows say how much CPU the hypervisor took meanwhile (`steal_ms`) and
/// how long the loop's thread waited for a CPU in this machine (`loop_run_delay_ms`).
fn pacing_row() -> Row {
    let stalls = Stalls::now();
    let mut lateness = Vec::with_capacity(TICKS as usize);
    let start = Instant::now();
    for tick in 0..TICKS {
        let due = start + PERIOD * tick as u32;
        sleep_until(due);
        lateness.push(Instant::now().saturating_duration_since(due).as_secs_f64() * 1e6);
    }
    let stalled = stalls.json_since();
    let floor_missed = lateness.iter().filter(|&&late| late > 1000.0).count();
    let late_max = lateness.iter().copied().fold(0.0, f64::max);
    let (late_p50, late_p99, _) = stats(lateness);
    (
        format!("1 kHz pacing alone, {floor_missed} missed"),
        late_p50,
        late_p99,
        format!(
            r#"{{"protocol":"policy","rpc":"none (pacing only)","calls":{TICKS},"late_p50_us":{late_p50:.1},"late_p99_us":{late_p99:.1},"late_max_us":{late_max:.0},"missed_ticks":{floor_missed},{stalled}}}"#
        ),
    )
}

/// StreamPolicy paced at 1 kHz for 10 s: a tick is missed when its answer is not back before
/// the next tick is due; `missed_before_send` of them were already missed when the loop woke to
/// send.
async fn stream_row(
    client: &mut GraspPlannerClient<Channel>,
    policy: &str,
    obs: &[f32],
) -> anyhow::Result<Row> {
    let (tx, rx) = tokio::sync::mpsc::channel::<pb::PolicyStreamRequest>(4);
    let mut answers = client
        .stream_policy(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await?
        .into_inner();
    let mut us = Vec::with_capacity(TICKS as usize);
    let mut inference = Vec::with_capacity(TICKS as usize);
    let mut lateness = Vec::with_capacity(TICKS as usize);
    let (mut missed, mut missed_before_send) = (0_u64, 0_u64);
    let stalls = Stalls::now();
    let start = Instant::now();
    for sequence in 0..TICKS {
        let due = start + PERIOD * sequence as u32;
        sleep_until(due);
        let sent = Instant::now();
        tx.send(pb::PolicyStreamRequest {
            model: if sequence == 0 {
                policy.to_owned()
            } else {
                String::new()
            },
            sequence,
            observation: obs.to_vec(),
        })
        .await?;
        let answer = answers
            .message()
            .await?
            .ok_or_else(|| anyhow::anyhow!("stream ended"))?;
        assert_eq!(answer.sequence, sequence);
        inference.push(f64::from(answer.inference_us));
        let now = Instant::now();
        us.push((now - sent).as_secs_f64() * 1e6);
        lateness.push((now - due).as_secs_f64() * 1e6);
        if now > due + PERIOD {
            missed += 1;
            if sent > due + PERIOD {
                missed_before_send += 1;
            }
        }
    }
    drop(tx);
    let stalled = stalls.json_since();
    let (p50, p99, _) = stats(us);
    let inference_p50 = stats(inference).0;
    let late_max = lateness.iter().copied().fold(0.0, f64::max);
    let (_, late_p99, _) = stats(lateness);
    Ok((
        format!("StreamPolicy 1 kHz, {missed} missed"),
        p50,
        p99,
        format!(
            r#"{{"protocol":"policy","rpc":"StreamPolicy","model":"{policy}","calls":{TICKS},"p50_us":{p50:.1},"p99_us":{p99:.1},"missed_ticks":{missed},"missed_before_send":{missed_before_send},"late_p99_us":{late_p99:.1},"late_max_us":{late_max:.0},{stalled},"inference_p50_us":{inference_p50:.0}}}"#
        ),
    ))
}

/// Connects to the in-process server, stopping if it failed to start.
async fn connect(server: &Served) -> anyhow::Result<Channel> {
    loop {
        if server.thread.is_finished() {
            anyhow::bail!("the server stopped before it answered (its error is above)");
        }
        if let Ok(channel) = Channel::from_shared(format!("http://{}", server.grpc))?
            .tcp_nodelay(true)
            .connect()
            .await
        {
            return Ok(channel);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The table, then every row's JSON with the serving settings it ran under.
fn print(rows: &[Row], torch_threads: usize, low_latency: bool) -> std::io::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<36} {:>10} {:>10}",
        "round trip", "p50 µs", "p99 µs"
    )?;
    for (label, p50, p99, _) in rows {
        writeln!(out, "{label:<36} {p50:>10.1} {p99:>10.1}")?;
    }
    for (_, _, _, json) in rows {
        let settings = format!(r#","torch_threads":{torch_threads},"low_latency":{low_latency}}}"#);
        let json = json
            .strip_suffix('}')
            .map_or_else(|| json.clone(), |j| format!("{j}{settings}"));
        writeln!(out, "{json}")?;
    }
    Ok(())
}

// The client runs alone on one thread, like a robot cell's control process.
#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let calls: usize = arg("--calls").and_then(|c| c.parse().ok()).unwrap_or(2000);
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let models_dir: std::path::PathBuf =
        arg("--models-dir").map_or_else(|| repo.join("target/testdata"), Into::into);
    let policy = arg("--policy").unwrap_or_else(|| "affine".to_owned());
    let torch_threads: usize = arg("--torch-threads")
        .and_then(|t| t.parse().ok())
        .unwrap_or(1);
    let low_latency = std::env::args().any(|a| a == "--low-latency");
    let config = Config {
        metrics_listen: None,
        torch_threads,
        low_latency,
        models_dir: models_dir.clone(),
        robots_dir: repo.join("robots"),
        log_level: "warn".into(),
        ..Config::default()
    };
    let server = start_server(config)?;
    let channel = connect(&server).await?;
    let mut rows = vec![tcp_floor(server.echo, calls).await?];
    let mut client = GraspPlannerClient::new(channel).max_decoding_message_size(64 << 20);
    rows.extend(solve_ik_rows(&mut client, calls).await?);
    let models = client
        .list_models(pb::ListModelsRequest {})
        .await?
        .into_inner()
        .models;
    if let Some(model) = models.iter().find(|m| m.name == policy) {
        let obs = vec![0.1_f32; model.input_dim as usize];
        rows.push(step_policy_row(&mut client, &policy, &obs, calls).await?);
        rows.extend(forward_rows(
            &models_dir,
            &policy,
            &obs,
            calls,
            torch_threads,
        )?);
        rows.push(pacing_row());
        rows.push(stream_row(&mut client, &policy, &obs).await?);
    } else {
        rows.push((
            format!("(no policy `{policy}`)"),
            f64::NAN,
            f64::NAN,
            format!(r#"{{"protocol":"policy","skipped":"no policy named {policy}"}}"#),
        ));
    }
    // The server drains open connections for its grace period: close ours first.
    drop(client);
    let _ = server.stop.send(());
    let _ = server.thread.join();
    print(&rows, torch_threads, low_latency)?;
    Ok(())
}
