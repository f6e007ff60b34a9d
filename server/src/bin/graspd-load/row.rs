//! The report: one JSON row per (RPC, phase) on stdout, in the `load` format of the measurement
//! protocols (offered and achieved rate, p50/p99/p999, errors by code, server RSS), and a human
//! table of the same rows on stderr.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::driver::PhaseReport;
use crate::mix::Rpc;
use crate::schedule::PhaseKind;

/// What every row of a run shares.
#[derive(Debug, Clone)]
pub struct RunFacts {
    /// `loopback` or `compose`.
    pub target: &'static str,
    /// The address called.
    pub address: String,
    /// The mix as `ik=…,plan=…,policy=…`.
    pub mix: String,
    /// HTTP/2 connections.
    pub connections: usize,
    /// The in-flight cap.
    pub in_flight_cap: usize,
    /// Worker threads of the client runtime.
    pub client_threads: usize,
    /// Each call's deadline, seconds.
    pub timeout_s: f64,
}

/// One row.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Always `load`.
    pub protocol: &'static str,
    /// `loopback` or `compose`.
    pub target: &'static str,
    /// The address called.
    pub address: String,
    /// The method.
    pub rpc: &'static str,
    /// The mix of the run.
    pub mix: String,
    /// `ramp` or `steady`.
    pub phase: &'static str,
    /// 1-based step of the run.
    pub step: usize,
    /// Calls of this RPC scheduled per second of the phase.
    pub offered_rps: f64,
    /// Successful calls per second, from the phase's start to its last call's end (at least
    /// the phase's length).
    pub achieved_rps: f64,
    /// The phase's length, seconds.
    pub duration_s: f64,
    /// Calls scheduled.
    pub calls: u64,
    /// Calls sent (scheduled less those over the in-flight cap).
    pub sent: u64,
    /// Calls answered OK.
    pub ok: u64,
    /// Latency quantiles of successful calls from their due time, milliseconds.
    pub p50_ms: Option<f64>,
    /// 90th percentile.
    pub p90_ms: Option<f64>,
    /// 99th percentile.
    pub p99_ms: Option<f64>,
    /// 99.9th percentile.
    pub p999_ms: Option<f64>,
    /// The slowest.
    pub max_ms: Option<f64>,
    /// The mean.
    pub mean_ms: Option<f64>,
    /// Failed calls by error class.
    pub errors: BTreeMap<&'static str, u64>,
    /// How fast calls answered with an error came back (the server's refusals), from their due
    /// time: median and 99th percentile, milliseconds.
    pub error_p50_ms: Option<f64>,
    /// 99th percentile of the same.
    pub error_p99_ms: Option<f64>,
    /// HTTP/2 connections.
    pub connections: usize,
    /// The in-flight cap.
    pub in_flight_cap: usize,
    /// Client runtime worker threads.
    pub client_threads: usize,
    /// Each call's deadline, seconds.
    pub timeout_s: f64,
    /// How late the sender was at the 99th percentile of all this phase's calls, milliseconds
    /// (the generator's own limit: large values mean the client, not the server, fell behind).
    pub send_lag_p99_ms: f64,
    /// The latest send.
    pub send_lag_max_ms: f64,
    /// Server resident memory at the phase's start, MiB (`--server-pid`).
    pub rss_mb_start: Option<f64>,
    /// And at its end.
    pub rss_mb_end: Option<f64>,
    /// The lowest of its readings every 250 ms over the phase (what the server keeps, not what
    /// a request in flight holds for a moment).
    pub rss_mb_min: Option<f64>,
    /// The highest of them.
    pub rss_mb_max: Option<f64>,
    /// The machine's one-minute load average at the phase's end (what else competed for it).
    pub loadavg_1m: Option<f64>,
}

fn round(value: f64, decimals: i32) -> f64 {
    let scale = 10f64.powi(decimals);
    (value * scale).round() / scale
}

/// The rows of `reports`: every measured phase × every RPC the mix sends.
pub fn rows(reports: &[PhaseReport], facts: &RunFacts, sent_rpcs: &[Rpc]) -> Vec<Row> {
    let mut rows = Vec::new();
    for report in reports {
        if report.phase.kind == PhaseKind::Settle {
            continue;
        }
        let duration_s = report.phase.segment.duration.as_secs_f64();
        let lag_p99 = report.send_lag_us.value_at_quantile(0.99) as f64 / 1000.0;
        let lag_max = report.send_lag_us.max() as f64 / 1000.0;
        for &rpc in sent_rpcs {
            let i = rpc.index();
            let (Some(tally), Some(&calls), Some(&sent)) = (
                report.tallies.get(i),
                report.scheduled.get(i),
                report.sent.get(i),
            ) else {
                continue;
            };
            let span = tally
                .last_done()
                .map_or(0.0, |done| {
                    done.saturating_duration_since(report.started).as_secs_f64()
                })
                .max(duration_s);
            let rate = |count: u64| {
                if span > 0.0 {
                    round(count as f64 / span, 1)
                } else {
                    0.0
                }
            };
            rows.push(Row {
                protocol: "load",
                target: facts.target,
                address: facts.address.clone(),
                rpc: rpc.method(),
                mix: facts.mix.clone(),
                phase: report.phase.kind.name(),
                step: report.phase.step + 1,
                offered_rps: if duration_s > 0.0 {
                    round(calls as f64 / duration_s, 1)
                } else {
                    0.0
                },
                achieved_rps: rate(tally.ok()),
                duration_s: round(duration_s, 3),
                calls,
                sent,
                ok: tally.ok(),
                p50_ms: tally.quantile_ms(0.5),
                p90_ms: tally.quantile_ms(0.9),
                p99_ms: tally.quantile_ms(0.99),
                p999_ms: tally.quantile_ms(0.999),
                max_ms: tally.max_ms(),
                mean_ms: tally.mean_ms().map(|m| round(m, 3)),
                errors: tally.errors().clone(),
                error_p50_ms: tally.error_quantile_ms(0.5),
                error_p99_ms: tally.error_quantile_ms(0.99),
                connections: facts.connections,
                in_flight_cap: facts.in_flight_cap,
                client_threads: facts.client_threads,
                timeout_s: facts.timeout_s,
                send_lag_p99_ms: lag_p99,
                send_lag_max_ms: lag_max,
                rss_mb_start: report.rss_mb.start.map(|mb| round(mb, 1)),
                rss_mb_end: report.rss_mb.end.map(|mb| round(mb, 1)),
                rss_mb_min: report.rss_mb.min.map(|mb| round(mb, 1)),
                rss_mb_max: report.rss_mb.max.map(|mb| round(mb, 1)),
                loadavg_1m: report.load_1m,
            });
        }
    }
    rows
}

/// Writes each row as one JSON object a line.
pub fn write_json(rows: &[Row], out: &mut impl std::io::Write) -> anyhow::Result<()> {
    for row in rows {
        serde_json::to_writer(&mut *out, row)?;
        writeln!(out)?;
    }
    out.flush()?;
    Ok(())
}

/// The rows as a table for people.
pub fn table(rows: &[Row]) -> String {
    let ms = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"));
    let mut text = format!(
        "{:<11} {:<7} {:>4} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9} {:>9}  errors\n",
        "rpc",
        "phase",
        "step",
        "offered/s",
        "achieved/s",
        "p50 ms",
        "p99 ms",
        "p999 ms",
        "max ms",
        "lag p99"
    );
    for row in rows {
        let errors: Vec<String> = row.errors.iter().map(|(k, v)| format!("{k}={v}")).collect();
        text.push_str(&format!(
            "{:<11} {:<7} {:>4} {:>10.1} {:>10.1} {:>9} {:>9} {:>9} {:>9} {:>9.3}  {}\n",
            row.rpc,
            row.phase,
            row.step,
            row.offered_rps,
            row.achieved_rps,
            ms(row.p50_ms),
            ms(row.p99_ms),
            ms(row.p999_ms),
            ms(row.max_ms),
            row.send_lag_p99_ms,
            if errors.is_empty() {
                "none".to_owned()
            } else {
                errors.join(" ")
            }
        ));
    }
    text
}
