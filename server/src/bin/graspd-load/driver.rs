//! The open-loop driver: one sender task per connection walks its share of the schedule (call
//! `g` of the run goes to connection `g mod N`) and sends each call when it falls due, without
//! waiting for earlier answers; the calls it has out are polled on the same task, so sending
//! costs no thread hand-off and no task spawn, and a sender that falls behind sends the late
//! calls back to back (still counting those that end, and yielding now and then). A call's latency runs from its due time, so a
//! server that falls behind shows its queue instead of slowing the sender. The sender wakes on
//! the runtime's millisecond timer: calls due within one tick go out together, and how late each
//! went out is measured (`send_lag`). Calls beyond the in-flight cap are not sent and are
//! counted; when sending ends, calls in flight get the drain timeout, and what is still out then
//! is counted as unfinished. A `disconnect` fault opens a connection of its own, sends a full
//! frame on it and closes it after its cut time, as a client that goes away mid-call does.

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use futures_util::stream::FuturesUnordered;
use futures_util::{FutureExt as _, StreamExt as _};
use graspd::rpc::pb::grasp_planner_client::GraspPlannerClient;
use hdrhistogram::Histogram;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::transport::{Channel, Endpoint};

use crate::ledger::{Key, Ledger};
use crate::mix::{KINDS, Mix, Rpc};
use crate::outcome::{Outcome, UNFINISHED};
use crate::procfs::ResidentMb;
use crate::schedule::{Phase, Schedule};
use crate::tally::Tally;
use crate::workload::{Call, Workload};

/// A client of one connection.
pub type Client = GraspPlannerClient<Channel>;

/// How the run is driven.
#[derive(Debug, Clone)]
pub struct Settings {
    /// Which RPCs, in what proportion.
    pub mix: Mix,
    /// Seed of the RPC draw.
    pub seed: u64,
    /// Calls in flight at most; a call due beyond it is not sent (counted `IN_FLIGHT_CAP`).
    pub max_in_flight: usize,
    /// Each call's deadline.
    pub call_timeout: Duration,
    /// How long calls in flight may finish once sending has ended.
    pub drain: Duration,
    /// The server process, for its resident memory.
    pub server_pid: Option<u32>,
    /// Print a progress line to stderr every second.
    pub progress: bool,
    /// The server's URI, for the connections `disconnect` faults open of their own.
    pub uri: String,
}

/// What one phase of the run came to.
#[derive(Debug)]
pub struct PhaseReport {
    /// The phase.
    pub phase: Phase,
    /// When it started.
    pub started: Instant,
    /// Calls scheduled, by RPC ([`Rpc::index`]).
    pub scheduled: [u64; KINDS],
    /// Calls sent (scheduled less those refused by the cap), by RPC.
    pub sent: [u64; KINDS],
    /// Every scheduled call's end, by RPC.
    pub tallies: [Tally; KINDS],
    /// How late calls were sent after their due time, microseconds.
    pub send_lag_us: Histogram<u64>,
    /// The server's resident memory over the phase.
    pub rss_mb: ResidentMb,
    /// The machine's one-minute load average at the phase's end.
    pub load_1m: Option<f64>,
}

/// Counters the progress line reads.
#[derive(Debug, Default)]
struct Progress {
    phase: AtomicUsize,
    sent: AtomicU64,
    not_sent: AtomicU64,
    ok: AtomicU64,
    failed: AtomicU64,
}

/// What every sender reads.
struct Shared {
    workload: Arc<Workload>,
    schedule: Schedule,
    settings: Settings,
    connections: u64,
    permits: Arc<Semaphore>,
    progress: Progress,
    t0: Instant,
    ledger: Ledger,
}

/// A call that ended.
struct Finished {
    key: Key,
    outcome: Outcome,
    latency: Duration,
    done: Instant,
}

/// Runs `schedule` against `clients` and returns one report per phase.
pub async fn run(
    clients: Vec<Client>,
    workload: Arc<Workload>,
    schedule: &Schedule,
    settings: &Settings,
) -> anyhow::Result<Vec<PhaseReport>> {
    anyhow::ensure!(!clients.is_empty(), "no connection");
    // A short lead so the first calls are not late for the tasks' start.
    let t0 = Instant::now() + Duration::from_millis(20);
    let shared = Arc::new(Shared {
        workload,
        schedule: schedule.clone(),
        settings: settings.clone(),
        connections: clients.len() as u64,
        permits: Arc::new(Semaphore::new(settings.max_in_flight)),
        progress: Progress::default(),
        t0,
        ledger: Ledger::new().context("latency histogram")?,
    });
    let done = Arc::new(AtomicBool::new(false));
    let reporter = settings
        .progress
        .then(|| tokio::spawn(report_progress(shared.clone(), done.clone())));
    let clock = tokio::spawn(phase_clock(shared.clone()));
    let senders: Vec<_> = clients
        .into_iter()
        .enumerate()
        .map(|(connection, client)| tokio::spawn(sender(connection as u64, client, shared.clone())))
        .collect();

    let mut ledger = shared.ledger.clone();
    for sender in senders {
        let part = sender.await.context("sender task")?;
        ledger.merge(&part).context("merging histograms")?;
    }
    let clock = clock.await.context("phase clock")?;
    done.store(true, Ordering::Relaxed);
    if let Some(reporter) = reporter {
        let _ = reporter.await;
    }

    let mut reports = Vec::with_capacity(schedule.phases().len());
    for (index, phase) in schedule.phases().iter().enumerate() {
        let counts = Rpc::ALL.map(|rpc| ledger.counts((index, rpc)));
        for rpc in Rpc::ALL {
            let (counted, scheduled) = (
                ledger.tally((index, rpc)).calls(),
                ledger.counts((index, rpc)).scheduled,
            );
            if counted != scheduled {
                stderr_line(&format!(
                    "phase {index} {}: {scheduled} calls scheduled but {counted} counted",
                    rpc.method()
                ));
            }
        }
        reports.push(PhaseReport {
            phase: *phase,
            started: t0 + phase.start,
            scheduled: counts.map(|c| c.scheduled),
            sent: counts.map(|c| c.sent),
            tallies: Rpc::ALL.map(|rpc| ledger.tally((index, rpc))),
            send_lag_us: ledger.send_lag_us(index),
            rss_mb: clock.get(index).map_or_else(ResidentMb::default, |r| r.rss),
            load_1m: clock.get(index).and_then(|r| r.load_1m),
        });
    }
    Ok(reports)
}

/// One connection's sender: its share of every phase's calls, each sent when due, and the calls
/// it has out polled in between; then the drain.
async fn sender(connection: u64, client: Client, shared: Arc<Shared>) -> Ledger {
    let mut ledger = shared.ledger.clone();
    let mut in_flight = FuturesUnordered::new();
    let n = shared.connections.max(1);
    let mut before = 0_u64; // calls of the run before this phase
    for (index, phase) in shared.schedule.phases().iter().enumerate() {
        let start = shared.t0 + phase.start;
        let calls = phase.segment.calls();
        let mut i = (connection + n - before % n) % n;
        let mut burst = 0_u32;
        while i < calls {
            let due = start + phase.segment.offset(i);
            if due > Instant::now() {
                burst = 0;
                let wake = tokio::time::sleep_until(due.into());
                tokio::pin!(wake);
                loop {
                    tokio::select! {
                        biased;
                        () = &mut wake => break,
                        Some(finished) = in_flight.next() => finish(&mut ledger, &shared, finished),
                    }
                }
            }
            let global = before + i;
            let rpc = shared.settings.mix.pick(shared.settings.seed, global);
            let key = (index, rpc);
            ledger.due(key, Instant::now().saturating_duration_since(due));
            match shared.permits.clone().try_acquire_owned() {
                Ok(permit) => {
                    ledger.sent(key);
                    shared.progress.sent.fetch_add(1, Ordering::Relaxed);
                    let call = shared.workload.call(rpc, global);
                    in_flight.push(call_future(client.clone(), call, key, due, permit, &shared));
                }
                Err(_) => {
                    ledger.not_sent(key);
                    shared.progress.not_sent.fetch_add(1, Ordering::Relaxed);
                }
            }
            i += n;
            // Behind schedule, calls go out back to back: still count the ones that ended, and
            // let the connection's own tasks run now and then.
            while let Some(Some(finished)) = in_flight.next().now_or_never() {
                finish(&mut ledger, &shared, finished);
            }
            burst += 1;
            if burst.is_multiple_of(32) {
                tokio::task::yield_now().await;
            }
        }
        before += calls;
    }
    let give_up = shared.t0 + shared.schedule.length() + shared.settings.drain;
    let deadline = tokio::time::sleep_until(give_up.into());
    tokio::pin!(deadline);
    while !in_flight.is_empty() {
        tokio::select! {
            biased;
            Some(finished) = in_flight.next() => finish(&mut ledger, &shared, finished),
            () = &mut deadline => {
                let left = in_flight.len();
                stderr_line(&format!(
                    "connection {connection}: drain timeout over with {left} calls in flight, \
                     counted as {UNFINISHED}"
                ));
                break;
            }
        }
    }
    ledger.give_up_in_flight();
    ledger
}

fn finish(ledger: &mut Ledger, shared: &Shared, finished: Finished) {
    let counter = match finished.outcome {
        Outcome::Ok => &shared.progress.ok,
        _ => &shared.progress.failed,
    };
    counter.fetch_add(1, Ordering::Relaxed);
    ledger.finished(
        finished.key,
        finished.outcome,
        finished.latency,
        finished.done,
    );
}

/// One call with its deadline, holding its in-flight permit until it ends.
fn call_future(
    client: Client,
    call: Option<Call>,
    key: Key,
    due: Instant,
    permit: OwnedSemaphorePermit,
    shared: &Shared,
) -> impl Future<Output = Finished> + use<> {
    let timeout = shared.settings.call_timeout;
    let uri = shared.settings.uri.clone();
    async move {
        let outcome = match call {
            Some(Call::Disconnect(request, cut)) => disconnect(&uri, *request, cut, timeout).await,
            Some(call) => send(client, call, timeout).await,
            None => Outcome::Status(tonic::Code::Internal),
        };
        let done = Instant::now();
        drop(permit);
        Finished {
            key,
            outcome,
            latency: done.saturating_duration_since(due),
            done,
        }
    }
}

/// One call with its deadline, sent as `grpc-timeout` and kept by the client too.
async fn send(mut client: Client, call: Call, timeout: Duration) -> Outcome {
    fn request<T>(message: T, timeout: Duration) -> tonic::Request<T> {
        let mut request = tonic::Request::new(message);
        request.set_timeout(timeout);
        request
    }
    let answer = async {
        match call {
            Call::SolveIk(r) => client.solve_ik(request(r, timeout)).await.map(drop),
            Call::PlanGrasps(r) => client.plan_grasps(request(*r, timeout)).await.map(drop),
            Call::StepPolicy(r) => client.step_policy(request(r, timeout)).await.map(drop),
            Call::Disconnect(r, _) => client.plan_grasps(request(*r, timeout)).await.map(drop),
        }
    };
    match tokio::time::timeout(timeout, answer).await {
        Err(_) => Outcome::TimedOut,
        Ok(Ok(())) => Outcome::Ok,
        Ok(Err(status)) => Outcome::Status(status.code()),
    }
}

/// A PlanGrasps on a new connection, dropped with the connection after `cut` unless answered
/// first. A connection that cannot be opened counts as UNAVAILABLE.
async fn disconnect(
    uri: &str,
    request: graspd::rpc::pb::PlanGraspsRequest,
    cut: Duration,
    timeout: Duration,
) -> Outcome {
    let Ok(endpoint) = Endpoint::from_shared(uri.to_owned()) else {
        return Outcome::Status(tonic::Code::InvalidArgument);
    };
    let Ok(channel) = endpoint
        .connect_timeout(timeout)
        .tcp_nodelay(true)
        .connect()
        .await
    else {
        return Outcome::Status(tonic::Code::Unavailable);
    };
    let client = Client::new(channel);
    let call = send(client, Call::PlanGrasps(Box::new(request)), timeout);
    // Dropping the call drops the last handle on the channel: its connection closes.
    tokio::time::timeout(cut, call)
        .await
        .unwrap_or(Outcome::Disconnected)
}

/// What the phase clock read during one phase.
struct PhaseReading {
    rss: ResidentMb,
    load_1m: Option<f64>,
}

/// How often the phase clock reads the server's resident memory.
const RSS_PERIOD: Duration = Duration::from_millis(250);

/// Marks phase changes for the progress line, reads the server's memory at each phase's start,
/// every [`RSS_PERIOD`] and at its end, and the machine's load at its end.
async fn phase_clock(shared: Arc<Shared>) -> Vec<PhaseReading> {
    let rss = || {
        shared
            .settings
            .server_pid
            .and_then(crate::procfs::resident_mb)
    };
    let mut out = Vec::with_capacity(shared.schedule.phases().len());
    for (index, phase) in shared.schedule.phases().iter().enumerate() {
        let start = shared.t0 + phase.start;
        tokio::time::sleep_until(start.into()).await;
        shared.progress.phase.store(index, Ordering::Relaxed);
        let end = start + phase.segment.duration;
        let mut readings = ResidentMb::default();
        readings.add(rss());
        let mut next = start + RSS_PERIOD;
        while next < end {
            tokio::time::sleep_until(next.into()).await;
            readings.add(rss());
            next += RSS_PERIOD;
        }
        tokio::time::sleep_until(end.into()).await;
        readings.add(rss());
        out.push(PhaseReading {
            rss: readings,
            load_1m: crate::procfs::load_average_1m(),
        });
    }
    out
}

/// A line on stderr (progress and warnings; stdout carries the rows only).
pub fn stderr_line(text: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "graspd-load: {text}");
}

/// Prints what has been sent and answered every second until `done`.
async fn report_progress(shared: Arc<Shared>, done: Arc<AtomicBool>) {
    let mut ticks = tokio::time::interval(Duration::from_secs(1));
    ticks.tick().await;
    loop {
        ticks.tick().await;
        if done.load(Ordering::Relaxed) {
            break;
        }
        let progress = &shared.progress;
        let index = progress.phase.load(Ordering::Relaxed);
        let phase = shared
            .schedule
            .phases()
            .get(index)
            .map_or_else(String::new, |p| {
                format!(
                    "{} {} @ {:.0}/s",
                    p.kind.name(),
                    p.step + 1,
                    p.segment.end_rate
                )
            });
        let cap = shared.settings.max_in_flight;
        stderr_line(&format!(
            "{:6.1} s  {phase}: sent {}, ok {}, failed {}, not sent {}, in flight {}",
            Instant::now()
                .saturating_duration_since(shared.t0)
                .as_secs_f64(),
            progress.sent.load(Ordering::Relaxed),
            progress.ok.load(Ordering::Relaxed),
            progress.failed.load(Ordering::Relaxed),
            progress.not_sent.load(Ordering::Relaxed),
            cap.saturating_sub(shared.permits.available_permits()),
        ));
    }
}
