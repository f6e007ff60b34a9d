//! Round trips over loopback gRPC against an in-process server (PROTOCOLS §1 and §4): SolveIK
//! for one UR5e target per call and for batches of 1000, StepPolicy unary, and StreamPolicy
//! paced at 1 kHz. Prints a table, then one JSON object per row.
//!
//! `cargo bench -p graspd --bench rpc -- [--policy NAME] [--models-dir DIR] [--calls N]`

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

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let calls: usize = arg("--calls").and_then(|c| c.parse().ok()).unwrap_or(2000);
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let models_dir = arg("--models-dir").map_or_else(|| repo.join("models/testdata"), Into::into);
    let policy = arg("--policy").unwrap_or_else(|| "affine".to_owned());
    let config = Config {
        metrics_listen: None,
        models_dir,
        robots_dir: repo.join("robots"),
        log_level: "warn".into(),
        ..Config::default()
    };
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let addr = listener.local_addr()?;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(graspd::server::serve_on(config, listener, async {
        let _ = stop_rx.await;
    }));
    let channel = loop {
        if let Ok(channel) = Channel::from_shared(format!("http://{addr}"))?
            .connect()
            .await
        {
            break channel;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let mut client = GraspPlannerClient::new(channel).max_decoding_message_size(64 << 20);
    let mut rows = Vec::new();

    // SolveIK, one target per call.
    let targets = ik_targets(&mut client, 1000).await;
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
    rows.push(("SolveIK ur5e, 1 target".to_owned(), p50, p99, format!(
        r#"{{"protocol":"ik_rpc","robot":"ur5e","solver":"graspd-analytic","targets_per_call":1,"calls":{calls},"p50_us":{p50:.1},"p99_us":{p99:.1},"targets_per_s":{single_rate:.0}}}"#
    )));
    // SolveIK, batches of 1000.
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

    // StepPolicy unary.
    let models = client
        .list_models(pb::ListModelsRequest {})
        .await?
        .into_inner()
        .models;
    if let Some(model) = models.iter().find(|m| m.name == policy) {
        let obs = vec![0.1_f32; model.input_dim as usize];
        let request = pb::StepPolicyRequest {
            model: policy.clone(),
            observations: obs.clone(),
            batch_size: 1,
        };
        for _ in 0..200 {
            client.step_policy(request.clone()).await?;
        }
        let mut us = Vec::with_capacity(calls);
        for _ in 0..calls {
            let start = Instant::now();
            client.step_policy(request.clone()).await?;
            us.push(start.elapsed().as_secs_f64() * 1e6);
        }
        let (p50, p99, _) = stats(us);
        rows.push(("StepPolicy".to_owned(), p50, p99, format!(
            r#"{{"protocol":"policy","rpc":"StepPolicy","model":"{policy}","calls":{calls},"p50_us":{p50:.1},"p99_us":{p99:.1},"missed_ticks":0}}"#
        )));

        // StreamPolicy paced at 1 kHz for 10 s: a tick is missed when its answer is not back
        // before the next tick is due.
        let ticks = 10_000_u64;
        let (tx, rx) = tokio::sync::mpsc::channel::<pb::PolicyStreamRequest>(4);
        let mut answers = client
            .stream_policy(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await?
            .into_inner();
        let mut us = Vec::with_capacity(ticks as usize);
        let mut missed = 0_u64;
        let period = Duration::from_millis(1);
        let start = Instant::now();
        for sequence in 0..ticks {
            let due = start + period * sequence as u32;
            tokio::time::sleep_until(due.into()).await;
            let sent = Instant::now();
            tx.send(pb::PolicyStreamRequest {
                model: if sequence == 0 {
                    policy.clone()
                } else {
                    String::new()
                },
                sequence,
                observation: obs.clone(),
            })
            .await?;
            let answer = answers
                .message()
                .await?
                .ok_or_else(|| anyhow::anyhow!("stream ended"))?;
            assert_eq!(answer.sequence, sequence);
            let now = Instant::now();
            us.push((now - sent).as_secs_f64() * 1e6);
            if now > due + period {
                missed += 1;
            }
        }
        drop(tx);
        let (p50, p99, _) = stats(us);
        rows.push((format!("StreamPolicy 1 kHz, {missed} missed"), p50, p99, format!(
            r#"{{"protocol":"policy","rpc":"StreamPolicy","model":"{policy}","calls":{ticks},"p50_us":{p50:.1},"p99_us":{p99:.1},"missed_ticks":{missed}}}"#
        )));
    } else {
        rows.push((
            format!("(no policy `{policy}`)"),
            f64::NAN,
            f64::NAN,
            format!(r#"{{"protocol":"policy","skipped":"no policy named {policy}"}}"#),
        ));
    }

    let _ = stop_tx.send(());
    let _ = server.await;
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<36} {:>10} {:>10}",
        "round trip", "p50 µs", "p99 µs"
    )?;
    for (label, p50, p99, _) in &rows {
        writeln!(out, "{label:<36} {p50:>10.1} {p99:>10.1}")?;
    }
    for (_, _, _, json) in &rows {
        writeln!(out, "{json}")?;
    }
    Ok(())
}
