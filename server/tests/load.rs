//! `graspd-load` end to end: a real server on loopback (in this process, on its own runtime and
//! thread), the load generator as a separate process against it, and its JSON rows checked.
// Test set-up: a failure to bind or start should stop the test loudly.
#![allow(clippy::unwrap_used)]

use std::process::Command;

use graspd::config::Config;

/// A server on 127.0.0.1 (port chosen by the kernel) with the shipped robots and models; it
/// stops when the returned sender is dropped or fired.
fn start_server() -> (
    std::net::SocketAddr,
    tokio::sync::oneshot::Sender<()>,
    std::thread::JoinHandle<()>,
) {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let config = Config {
        metrics_listen: None,
        models_dir: repo.join("models"),
        robots_dir: repo.join("robots"),
        log_level: "warn".into(),
        shutdown_grace_secs: 1.0,
        ..Config::default()
    };
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.set_nonblocking(true).unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let thread = std::thread::Builder::new()
        .name("server".into())
        .spawn(move || {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap();
            runtime
                .block_on(async move {
                    let listener = tokio::net::TcpListener::from_std(listener)?;
                    graspd::server::serve_on(config, listener, async {
                        let _ = stopped.await;
                    })
                    .await
                })
                .unwrap();
        })
        .unwrap();
    (addr, stop, thread)
}

fn rows(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect()
}

#[test]
fn two_seconds_of_solve_ik_are_all_answered_on_schedule() {
    let (addr, stop, server) = start_server();
    let output = Command::new(env!("CARGO_BIN_EXE_graspd-load"))
        .args(["--target", &addr.to_string()])
        .args(["--mix", "ik=1", "--rate", "200", "--duration", "2"])
        .args(["--connections", "2", "--drain", "5", "--quiet"])
        .output()
        .unwrap();
    let _ = stop.send(());
    server.join().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "graspd-load failed: {stderr}");
    let rows = rows(&output.stdout);
    assert_eq!(rows.len(), 1, "{rows:?}");
    let row = &rows[0];
    assert_eq!(row["protocol"], "load");
    assert_eq!(row["target"], "loopback");
    assert_eq!(row["rpc"], "SolveIK");
    assert_eq!(row["phase"], "steady");
    assert_eq!(row["connections"], 2);
    let calls = row["calls"].as_u64().unwrap();
    assert!(
        (392..=408).contains(&calls),
        "{calls} calls, expected 400 ± 2 %"
    );
    assert_eq!(row["ok"].as_u64().unwrap(), calls, "{row}");
    assert_eq!(row["errors"], serde_json::json!({}), "{row}");
    let achieved = row["achieved_rps"].as_f64().unwrap();
    assert!((180.0..=204.0).contains(&achieved), "{row}");
    let p50 = row["p50_ms"].as_f64().unwrap();
    let p99 = row["p99_ms"].as_f64().unwrap();
    assert!(0.0 < p50 && p50 <= p99 && p99 <= row["max_ms"].as_f64().unwrap());
}

#[test]
fn a_target_off_loopback_is_refused_before_connecting() {
    let output = Command::new(env!("CARGO_BIN_EXE_graspd-load"))
        .args([
            "--target",
            "192.0.2.1:50051",
            "--rate",
            "1",
            "--duration",
            "1",
        ])
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!output.status.success());
    assert!(output.stdout.is_empty());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("not a loopback address"), "{stderr}");
}
