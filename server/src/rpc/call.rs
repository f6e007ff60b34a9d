//! The call layer around every gRPC method: admission under a global concurrency limit and, for
//! the calls that cost a core each (PlanGrasps, RegisterRobot), a tighter one of their own
//! (RESOURCE_EXHAUSTED past either, at once: no queue), the unary deadline (DEADLINE_EXCEEDED), the codes tonic's own
//! codec produces mapped onto graspd's documented set, and per-method Prometheus metrics
//! (`graspd_rpc_requests_total{method,code}`, `graspd_rpc_duration_seconds{method}`,
//! `graspd_rpc_in_flight`).

use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use graspd_perception::Cancel;
use http_body::{Body as HttpBody, Frame, SizeHint};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::body::Body;
use tonic::{Code, Status};
use tower::{Layer, Service};

/// Sets its flag when dropped: a handler future dropped (the client gone, the deadline passed)
/// stops the work it handed off (to the blocking pool, or the heavy pool) at the work's next
/// check.
pub(super) struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// A call's `work` made ready to hand off to another pool: the guard the call's future keeps
/// (dropping it cancels the token `work` is given), and the job to run there. The job gives the
/// call's slots (`permit`, see [`CallPermit`]) back as soon as `work` returns, before its answer
/// can reach the client, so a client that sends its next call on that answer finds them free
/// however long the pool's thread then waits for a core.
pub(super) fn hand_off<T, F>(
    permit: Option<CallPermit>,
    work: F,
) -> (CancelOnDrop, impl FnOnce() -> T + Send + 'static)
where
    F: FnOnce(Cancel) -> T + Send + 'static,
    T: Send + 'static,
{
    let (cancel, flag) = Cancel::new();
    let job = move || {
        let answer = work(cancel);
        drop(permit);
        answer
    };
    (CancelOnDrop(flag), job)
}

/// Runs a call's `work` on the blocking pool with the call's cancellation token, which is
/// cancelled when the call's future is dropped (the client gone, the deadline passed); `work`
/// should stop at its next check of it. The call's slots stay taken until `work` returns
/// ([`hand_off`]).
///
/// # Errors
/// The pool's join error when `work` panicked or the runtime is shutting down.
pub async fn run_blocking<T, F>(
    permit: Option<CallPermit>,
    work: F,
) -> Result<T, tokio::task::JoinError>
where
    F: FnOnce(Cancel) -> T + Send + 'static,
    T: Send + 'static,
{
    let (_guard, job) = hand_off(permit, work);
    tokio::task::spawn_blocking(job).await
}

/// An admitted call's slots: its permit of the global pool, and of the heavy pool for a heavy
/// call. The call layer puts a clone into the request's extensions, and a handler moves it into
/// the work it hands to the blocking pool: the slots then stay taken until that work stops, even
/// after the client has gone or the deadline has passed (the work stops at its next check, see
/// [`CancelOnDrop`]). Otherwise every client that leaves mid-call would free a slot while its
/// work still ran, and a stream of such clients could run any number of heavy calls at once.
#[derive(Debug, Clone)]
pub struct CallPermit(#[allow(dead_code)] Arc<Permits>);

impl CallPermit {
    /// The call's permit from the request's extensions (`None` for a call the layer did not
    /// admit: health and reflection, or a handler called directly).
    pub fn of<T>(request: &mut tonic::Request<T>) -> Option<Self> {
        request.extensions_mut().remove::<Self>()
    }
}

/// Metric: calls answered, by method and gRPC code.
pub const REQUESTS_TOTAL: &str = "graspd_rpc_requests_total";
/// Metric: call duration in seconds (until the last byte of the response), by method.
pub const DURATION_SECONDS: &str = "graspd_rpc_duration_seconds";
/// Metric: calls being served now.
pub const IN_FLIGHT: &str = "graspd_rpc_in_flight";

/// Methods never refused for load or cut by the deadline: a load balancer's health probe must
/// see the truth while the server is busy.
const EXEMPT_PREFIXES: [&str; 3] = [
    "/grpc.health.v1.Health/",
    "/grpc.reflection.v1.ServerReflection/",
    "/grpc.reflection.v1alpha.ServerReflection/",
];

/// Methods that take a core for tens of milliseconds or more: admitted under
/// [`CallLimits::heavy_concurrency_limit`] as well, so that a flood of them cannot take every
/// core from the light calls.
const HEAVY_METHODS: [&str; 2] = [
    "/graspd.v1.GraspPlanner/PlanGrasps",
    "/graspd.v1.GraspPlanner/RegisterRobot",
];

/// Settings of the call layer.
#[derive(Debug, Clone)]
pub struct CallLimits {
    /// Calls served at once.
    pub concurrency_limit: usize,
    /// Heavy calls served at once.
    pub heavy_concurrency_limit: usize,
    /// Deadline of a unary call when the client's `grpc-timeout` is longer or absent.
    pub request_timeout: Duration,
    /// The configured message limit, quoted in the error for oversized requests.
    pub max_message_bytes: usize,
}

/// A tower layer applying [`CallLimits`] and recording metrics.
#[derive(Debug, Clone)]
pub struct CallLayer {
    shared: Arc<Shared>,
}

#[derive(Debug)]
struct Shared {
    limits: CallLimits,
    permits: Arc<Semaphore>,
    heavy: Arc<Semaphore>,
}

impl CallLayer {
    /// A layer with these limits.
    pub fn new(limits: CallLimits) -> Self {
        let permits = Arc::new(Semaphore::new(limits.concurrency_limit));
        let heavy = Arc::new(Semaphore::new(limits.heavy_concurrency_limit));
        Self {
            shared: Arc::new(Shared {
                limits,
                permits,
                heavy,
            }),
        }
    }
}

impl<S> Layer<S> for CallLayer {
    type Service = CallService<S>;

    fn layer(&self, inner: S) -> Self::Service {
        CallService {
            inner,
            shared: Arc::clone(&self.shared),
        }
    }
}

/// The service [`CallLayer`] wraps around the router.
#[derive(Debug, Clone)]
pub struct CallService<S> {
    inner: S,
    shared: Arc<Shared>,
}

type BoxFuture<T> = Pin<Box<dyn Future<Output = T> + Send + 'static>>;

impl<S, B> Service<http::Request<B>> for CallService<S>
where
    S: Service<http::Request<B>, Response = http::Response<Body>, Error = Infallible>
        + Clone
        + Send
        + 'static,
    S::Future: Send + 'static,
    B: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = BoxFuture<Result<Self::Response, Infallible>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<B>) -> Self::Future {
        let method = request.uri().path().trim_start_matches('/').to_owned();
        let exempt = EXEMPT_PREFIXES
            .iter()
            .any(|prefix| request.uri().path().starts_with(prefix));
        let limits = self.shared.limits.clone();
        let deadline = client_timeout(request.headers()).map_or(limits.request_timeout, |client| {
            client.min(limits.request_timeout)
        });
        let heavy = HEAVY_METHODS.contains(&request.uri().path());
        let permit = if exempt {
            Admission::Exempt
        } else {
            self.shared.admit(heavy)
        };
        // The clone is the one that was made ready (tower's Clone-and-swap idiom).
        let clone = self.inner.clone();
        let mut inner = std::mem::replace(&mut self.inner, clone);
        let mut request = request;
        Box::pin(async move {
            let start = Instant::now();
            let permit = match permit {
                Admission::Refused => {
                    let status = Status::resource_exhausted(format!(
                        "server busy: {} calls in flight, the configured concurrency_limit; retry with backoff",
                        limits.concurrency_limit
                    ));
                    return Ok(observe(status.into_http(), method, start, None));
                }
                Admission::RefusedHeavy => {
                    let status = Status::resource_exhausted(format!(
                        "server busy: {} PlanGrasps or RegisterRobot calls in flight, the configured heavy_concurrency_limit; retry with backoff",
                        limits.heavy_concurrency_limit
                    ));
                    return Ok(observe(status.into_http(), method, start, None));
                }
                Admission::Admitted(permits) => {
                    let permit = CallPermit(Arc::new(permits));
                    request.extensions_mut().insert(permit.clone());
                    Some(permit)
                }
                Admission::Exempt => None,
            };
            if permit.is_some() {
                metrics::gauge!(IN_FLIGHT).increment(1.0);
            }
            let response = if exempt {
                inner.call(request).await
            } else {
                match tokio::time::timeout(deadline, inner.call(request)).await {
                    Ok(response) => response,
                    Err(_) => Ok(Status::deadline_exceeded(format!(
                        "{method} did not finish within its deadline of {:.3} s",
                        deadline.as_secs_f64()
                    ))
                    .into_http()),
                }
            };
            let response = match response {
                Ok(response) => normalise(response, limits.max_message_bytes),
                Err(never) => match never {},
            };
            Ok(observe(response, method, start, permit))
        })
    }
}

enum Admission {
    Admitted(Permits),
    Refused,
    RefusedHeavy,
    Exempt,
}

/// What an admitted call holds until its last byte is sent (and any work it handed off ends).
#[derive(Debug)]
struct Permits {
    _call: OwnedSemaphorePermit,
    _heavy: Option<OwnedSemaphorePermit>,
}

impl Shared {
    /// A permit of the global pool, and of the heavy pool for a heavy call; refused at once
    /// when either is used up.
    fn admit(&self, heavy: bool) -> Admission {
        let heavy = if heavy {
            match Arc::clone(&self.heavy).try_acquire_owned() {
                Ok(permit) => Some(permit),
                Err(_) => return Admission::RefusedHeavy,
            }
        } else {
            None
        };
        match Arc::clone(&self.permits).try_acquire_owned() {
            Ok(call) => Admission::Admitted(Permits {
                _call: call,
                _heavy: heavy,
            }),
            Err(_) => Admission::Refused,
        }
    }
}

/// Maps tonic's codec status for an oversized request (OUT_OF_RANGE) onto RESOURCE_EXHAUSTED,
/// the code the gRPC specification gives it, with the configured limit named.
fn normalise(response: http::Response<Body>, max_message_bytes: usize) -> http::Response<Body> {
    match Status::from_header_map(response.headers()) {
        Some(status)
            if status.code() == Code::OutOfRange
                && status
                    .message()
                    .contains("decoded message length too large") =>
        {
            Status::resource_exhausted(format!(
                "request message too large: {} (max_message_bytes = {max_message_bytes})",
                status
                    .message()
                    .trim_start_matches("Error, decoded message length too large: ")
            ))
            .into_http()
        }
        _ => response,
    }
}

/// Wraps the response body so the call is counted once, with the code from the trailers-only
/// headers or from the trailers, and the permit is held until the body's last frame: it is given
/// back as that frame is handed on, so a client's next call never finds it taken.
fn observe(
    response: http::Response<Body>,
    method: String,
    start: Instant,
    permit: Option<CallPermit>,
) -> http::Response<Body> {
    let (parts, body) = response.into_parts();
    let code = Status::from_header_map(&parts.headers).map(|status| status.code());
    let observed = ObservedBody {
        inner: body,
        record: Some(Record {
            method,
            start,
            code,
            counted_in_flight: permit.is_some(),
        }),
        permit,
    };
    http::Response::from_parts(parts, Body::new(observed))
}

struct Record {
    method: String,
    start: Instant,
    code: Option<Code>,
    counted_in_flight: bool,
}

impl Record {
    fn finish(self, code: Code) {
        let code_name = code_name(code);
        metrics::counter!(REQUESTS_TOTAL, "method" => self.method.clone(), "code" => code_name)
            .increment(1);
        metrics::histogram!(DURATION_SECONDS, "method" => self.method)
            .record(self.start.elapsed().as_secs_f64());
        if self.counted_in_flight {
            metrics::gauge!(IN_FLIGHT).decrement(1.0);
        }
    }
}

struct ObservedBody {
    inner: Body,
    record: Option<Record>,
    permit: Option<CallPermit>,
}

impl ObservedBody {
    /// The body's last frame is being handed on: the call is counted with `code` (once) and
    /// its slots are given back.
    fn last_frame(&mut self, code: Code) {
        if let Some(record) = self.record.take() {
            record.finish(code);
        }
        self.permit = None;
    }
}

impl HttpBody for ObservedBody {
    type Data = bytes::Bytes;
    type Error = Status;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        let polled = Pin::new(&mut self.inner).poll_frame(cx);
        match &polled {
            Poll::Ready(Some(Ok(frame))) => {
                if let Some(trailers) = frame.trailers_ref() {
                    let code = Status::from_header_map(trailers).map_or(Code::Ok, |s| s.code());
                    self.last_frame(code);
                }
            }
            Poll::Ready(Some(Err(_))) => self.last_frame(Code::Internal),
            Poll::Ready(None) => {
                let code = self
                    .record
                    .as_ref()
                    .and_then(|r| r.code)
                    .unwrap_or(Code::Ok);
                self.last_frame(code);
            }
            Poll::Pending => {}
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

impl Drop for ObservedBody {
    fn drop(&mut self) {
        // Dropped before the end: the client went away, or the headers carried the status.
        if let Some(record) = self.record.take() {
            let code = record.code.unwrap_or(Code::Cancelled);
            record.finish(code);
        }
    }
}

/// The gRPC name of a status code, as the metrics label it.
pub fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "OK",
        Code::Cancelled => "CANCELLED",
        Code::Unknown => "UNKNOWN",
        Code::InvalidArgument => "INVALID_ARGUMENT",
        Code::DeadlineExceeded => "DEADLINE_EXCEEDED",
        Code::NotFound => "NOT_FOUND",
        Code::AlreadyExists => "ALREADY_EXISTS",
        Code::PermissionDenied => "PERMISSION_DENIED",
        Code::ResourceExhausted => "RESOURCE_EXHAUSTED",
        Code::FailedPrecondition => "FAILED_PRECONDITION",
        Code::Aborted => "ABORTED",
        Code::OutOfRange => "OUT_OF_RANGE",
        Code::Unimplemented => "UNIMPLEMENTED",
        Code::Internal => "INTERNAL",
        Code::Unavailable => "UNAVAILABLE",
        Code::DataLoss => "DATA_LOSS",
        Code::Unauthenticated => "UNAUTHENTICATED",
    }
}

/// The client's `grpc-timeout` header: digits and a unit (H, M, S, m, u, n).
fn client_timeout(headers: &http::HeaderMap) -> Option<Duration> {
    let value = headers.get("grpc-timeout")?.to_str().ok()?;
    let split = value.len().checked_sub(1)?;
    let (digits, unit) = (value.get(..split)?, value.get(split..)?);
    let amount: u64 = digits.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(amount.saturating_mul(3600)),
        "M" => Duration::from_secs(amount.saturating_mul(60)),
        "S" => Duration::from_secs(amount),
        "m" => Duration::from_millis(amount),
        "u" => Duration::from_micros(amount),
        "n" => Duration::from_nanos(amount),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn handed_off_work_keeps_the_heavy_slot_after_its_client_leaves() {
        // Each call's work waits for a release on the blocking pool, as a long PlanGrasps does.
        let (release, released) = std::sync::mpsc::sync_channel::<()>(4);
        let released = Arc::new(std::sync::Mutex::new(released));
        let (started, mut starts) = tokio::sync::mpsc::channel::<()>(4);
        let inner = tower::service_fn(move |mut request: http::Request<Body>| {
            let (released, started) = (Arc::clone(&released), started.clone());
            async move {
                let permit = request.extensions_mut().remove::<CallPermit>();
                assert!(permit.is_some(), "the layer hands the call its permit");
                run_blocking(permit, move |_| {
                    let _ = started.try_send(());
                    released.lock().map(|rx| rx.recv()).ok();
                })
                .await
                .ok();
                Ok::<_, Infallible>(http::Response::new(Body::empty()))
            }
        });
        let mut service = CallLayer::new(CallLimits {
            concurrency_limit: 8,
            heavy_concurrency_limit: 1,
            request_timeout: Duration::from_secs(30),
            max_message_bytes: 1 << 20,
        })
        .layer(inner);
        let plan = || {
            http::Request::builder()
                .uri("/graspd.v1.GraspPlanner/PlanGrasps")
                .body(Body::empty())
                .unwrap()
        };
        let code = |response: &http::Response<Body>| {
            Status::from_header_map(response.headers()).map(|status| status.code())
        };
        let first = tokio::spawn(service.call(plan()));
        starts.recv().await.unwrap();
        // The client goes away: the call's future is dropped while its work goes on.
        first.abort();
        assert!(first.await.unwrap_err().is_cancelled());
        let refused = tokio::time::timeout(Duration::from_secs(5), service.call(plan()))
            .await
            .expect("refused at once, not admitted to wait on the work")
            .unwrap();
        assert_eq!(code(&refused), Some(Code::ResourceExhausted));
        // Once the work returns, the slot is free: the next call is admitted and runs.
        release.send(()).unwrap();
        release.send(()).unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let response = service.call(plan()).await.unwrap();
            if code(&response).is_none() {
                break;
            }
            assert!(Instant::now() < deadline, "the slot was never freed");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    #[tokio::test]
    async fn a_heavy_call_gives_its_slot_back_before_its_answer_arrives() {
        // A client that sends its next plan as soon as it has the last one's answer must be
        // admitted: the pool's thread (SCHED_IDLE, preempted by any busy thread) releases the
        // call's slots before it sends the answer, not after.
        let heavy = Arc::new(Semaphore::new(1));
        let calls = Arc::new(Semaphore::new(1));
        let pool =
            super::super::heavy::HeavyPool::new(1, crate::config::HeavyPriority::Idle).unwrap();
        for round in 0..500 {
            let permit = CallPermit(Arc::new(Permits {
                _call: Arc::clone(&calls).try_acquire_owned().unwrap(),
                _heavy: Some(Arc::clone(&heavy).try_acquire_owned().unwrap()),
            }));
            let answer = pool.run(Some(permit), move |_| round).await.unwrap();
            assert_eq!(answer, round);
            assert_eq!(
                (heavy.available_permits(), calls.available_permits()),
                (1, 1),
                "round {round}: the answer arrived while its call still held its slots"
            );
        }
    }

    #[test]
    fn parses_grpc_timeout() {
        let mut headers = http::HeaderMap::new();
        assert_eq!(client_timeout(&headers), None);
        for (value, expected) in [
            ("5S", Duration::from_secs(5)),
            ("250m", Duration::from_millis(250)),
            ("2M", Duration::from_secs(120)),
            ("7u", Duration::from_micros(7)),
        ] {
            headers.insert("grpc-timeout", http::HeaderValue::from_static(value));
            assert_eq!(client_timeout(&headers), Some(expected), "{value}");
        }
        headers.insert("grpc-timeout", http::HeaderValue::from_static("12x"));
        assert_eq!(client_timeout(&headers), None);
        headers.insert("grpc-timeout", http::HeaderValue::from_static("S"));
        assert_eq!(client_timeout(&headers), None);
    }

    #[test]
    fn oversized_request_becomes_resource_exhausted() {
        let status = Status::out_of_range(
            "Error, decoded message length too large: found 70000000 bytes, the limit is: 67108864 bytes",
        );
        let mapped = normalise(status.into_http(), 67_108_864);
        let mapped = Status::from_header_map(mapped.headers()).unwrap();
        assert_eq!(mapped.code(), Code::ResourceExhausted);
        assert!(
            mapped.message().contains("found 70000000 bytes"),
            "{}",
            mapped.message()
        );
        assert!(
            mapped.message().contains("max_message_bytes"),
            "{}",
            mapped.message()
        );
        // Other OUT_OF_RANGE answers are left as they are.
        let other = normalise(Status::out_of_range("joint 3 beyond limit").into_http(), 1);
        assert_eq!(
            Status::from_header_map(other.headers()).unwrap().code(),
            Code::OutOfRange
        );
    }
}
