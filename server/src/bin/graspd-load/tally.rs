//! One tally of calls: an HDR histogram of successful calls' latencies (microseconds, from each
//! call's scheduled send time), one of the calls the server answered with an error (how fast a
//! refusal comes back), and counts of successes and of errors by class. Tallies kept apart
//! (one per connection) merge into exactly the tally one histogram of every value would give.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use crate::outcome::Outcome;

/// The largest latency told apart, microseconds (one hour); longer ones count as this.
const HIGHEST_US: u64 = 3_600_000_000;
/// Significant decimal digits the histogram keeps (0.1 % resolution).
const SIGNIFICANT_DIGITS: u8 = 3;

/// Calls of one RPC in one phase, or any union of them.
#[derive(Debug, Clone)]
pub struct Tally {
    latency_us: Histogram<u64>,
    /// Latencies of calls answered with an error status (not those never sent or unfinished).
    error_latency_us: Histogram<u64>,
    ok: u64,
    errors: BTreeMap<&'static str, u64>,
    last_done: Option<Instant>,
}

/// Whole microseconds of `duration`, at least 1 (the histogram's floor).
pub fn micros(duration: Duration) -> u64 {
    u64::try_from(duration.as_micros())
        .unwrap_or(u64::MAX)
        .max(1)
}

impl Tally {
    /// An empty tally: a histogram over 1 µs … 1 h at three significant digits. Clone an empty
    /// tally rather than make another where failure cannot be handled.
    pub fn new() -> Result<Self, hdrhistogram::CreationError> {
        Ok(Self {
            latency_us: Histogram::new_with_bounds(1, HIGHEST_US, SIGNIFICANT_DIGITS)?,
            error_latency_us: Histogram::new_with_bounds(1, HIGHEST_US, SIGNIFICANT_DIGITS)?,
            ok: 0,
            errors: BTreeMap::new(),
            last_done: None,
        })
    }

    /// Counts a call that ended with `outcome` at `done`, `latency` after it was due.
    pub fn record(&mut self, outcome: Outcome, latency: Duration, done: Instant) {
        match outcome.error_class() {
            None => {
                self.ok += 1;
                self.latency_us.saturating_record(micros(latency));
            }
            Some(class) => {
                self.add_errors(class, 1);
                self.error_latency_us.saturating_record(micros(latency));
            }
        }
        self.last_done = Some(self.last_done.map_or(done, |last| last.max(done)));
    }

    /// Counts `n` calls that ended with `outcome` and have no latency (not sent, unfinished);
    /// a success needs a latency and is not counted here.
    pub fn add_unmeasured(&mut self, outcome: Outcome, n: u64) {
        if let Some(class) = outcome.error_class() {
            self.add_errors(class, n);
        }
    }

    fn add_errors(&mut self, class: &'static str, n: u64) {
        if n > 0 {
            *self.errors.entry(class).or_insert(0) += n;
        }
    }

    /// Adds `other`'s calls to this tally.
    pub fn merge(&mut self, other: &Self) -> Result<(), hdrhistogram::AdditionError> {
        self.latency_us.add(&other.latency_us)?;
        self.error_latency_us.add(&other.error_latency_us)?;
        self.ok += other.ok;
        for (&class, &n) in &other.errors {
            self.add_errors(class, n);
        }
        self.last_done = match (self.last_done, other.last_done) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        Ok(())
    }

    /// Successful calls.
    pub fn ok(&self) -> u64 {
        self.ok
    }

    /// Failed calls by error class.
    pub fn errors(&self) -> &BTreeMap<&'static str, u64> {
        &self.errors
    }

    /// Calls counted, successes and errors.
    pub fn calls(&self) -> u64 {
        self.ok + self.errors.values().sum::<u64>()
    }

    /// When the last counted call ended.
    pub fn last_done(&self) -> Option<Instant> {
        self.last_done
    }

    /// The latency histogram of successful calls, microseconds.
    pub fn latency_us(&self) -> &Histogram<u64> {
        &self.latency_us
    }

    /// The latency at quantile `q` of successful calls, milliseconds (`None` without any).
    pub fn quantile_ms(&self, q: f64) -> Option<f64> {
        (self.ok > 0).then(|| self.latency_us.value_at_quantile(q) as f64 / 1000.0)
    }

    /// The slowest successful call, milliseconds.
    pub fn max_ms(&self) -> Option<f64> {
        (self.ok > 0).then(|| self.latency_us.max() as f64 / 1000.0)
    }

    /// The latency at quantile `q` of the calls answered with an error, milliseconds (`None`
    /// without any).
    pub fn error_quantile_ms(&self, q: f64) -> Option<f64> {
        (!self.error_latency_us.is_empty())
            .then(|| self.error_latency_us.value_at_quantile(q) as f64 / 1000.0)
    }

    /// The mean latency of successful calls, milliseconds.
    pub fn mean_ms(&self) -> Option<f64> {
        (self.ok > 0).then(|| self.latency_us.mean() / 1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng as _, SeedableRng as _};
    use tonic::Code;

    fn latencies(n: usize, seed: u64) -> Vec<Duration> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        // Log-uniform over 20 µs … 2 s, the spread of a loaded server.
        (0..n)
            .map(|_| Duration::from_secs_f64(10f64.powf(rng.random_range(-4.7..0.3))))
            .collect()
    }

    #[test]
    fn merged_shards_equal_one_histogram_of_every_value() {
        let now = Instant::now();
        let values = latencies(50_000, 1);
        let mut single = Tally::new().unwrap();
        let mut shards = vec![Tally::new().unwrap(); 4];
        for (i, &latency) in values.iter().enumerate() {
            let done = now + Duration::from_micros(i as u64);
            single.record(Outcome::Ok, latency, done);
            shards[i % 4].record(Outcome::Ok, latency, done);
            if i % 1000 == 0 {
                single.record(Outcome::Status(Code::Unavailable), latency, done);
                shards[(i + 1) % 4].record(Outcome::Status(Code::Unavailable), latency, done);
            }
        }
        let mut merged = Tally::new().unwrap();
        for shard in &shards {
            merged.merge(shard).unwrap();
        }
        assert!(merged.latency_us() == single.latency_us());
        for q in [0.0, 0.5, 0.9, 0.99, 0.999, 1.0] {
            assert_eq!(merged.quantile_ms(q), single.quantile_ms(q), "q = {q}");
        }
        assert_eq!(merged.ok(), 50_000);
        assert_eq!(merged.errors(), single.errors());
        assert_eq!(merged.calls(), single.calls());
        assert_eq!(merged.last_done(), single.last_done());
        assert_eq!(merged.max_ms(), single.max_ms());
        // Refusals have a histogram of their own, merged the same way.
        for q in [0.5, 0.99] {
            assert_eq!(merged.error_quantile_ms(q), single.error_quantile_ms(q));
        }
        assert!(merged.error_quantile_ms(0.5).is_some());
        assert!(Tally::new().unwrap().error_quantile_ms(0.5).is_none());
    }

    #[test]
    fn quantiles_are_within_the_histograms_precision() {
        let mut values = latencies(20_000, 2);
        let mut tally = Tally::new().unwrap();
        let now = Instant::now();
        for &v in &values {
            tally.record(Outcome::Ok, v, now);
        }
        values.sort();
        for q in [0.5, 0.99, 0.999] {
            let exact = values[((values.len() as f64 * q).ceil() as usize).min(values.len()) - 1];
            let exact_ms = exact.as_secs_f64() * 1000.0;
            let got = tally.quantile_ms(q).unwrap();
            assert!(
                (got - exact_ms).abs() <= exact_ms * 2e-3 + 1e-3,
                "q {q}: {got} vs {exact_ms}"
            );
        }
    }

    #[test]
    fn errors_are_counted_by_class_without_latency() {
        let mut tally = Tally::new().unwrap();
        let now = Instant::now();
        tally.record(Outcome::Ok, Duration::from_millis(2), now);
        tally.record(
            Outcome::Status(Code::ResourceExhausted),
            Duration::from_secs(9),
            now,
        );
        tally.record(Outcome::TimedOut, Duration::from_secs(9), now);
        tally.add_unmeasured(Outcome::NotSent, 3);
        tally.add_unmeasured(Outcome::Unfinished, 0);
        tally.add_unmeasured(Outcome::Ok, 5);
        assert_eq!(tally.calls(), 6);
        assert_eq!(tally.errors().get("RESOURCE_EXHAUSTED"), Some(&1));
        assert_eq!(tally.errors().get("DEADLINE_EXCEEDED"), Some(&1));
        assert_eq!(tally.errors().get("IN_FLIGHT_CAP"), Some(&3));
        assert!(!tally.errors().contains_key("UNFINISHED"));
        assert_eq!(tally.max_ms(), Some(2.0));
        assert_eq!(Tally::new().unwrap().quantile_ms(0.5), None);
    }
}
