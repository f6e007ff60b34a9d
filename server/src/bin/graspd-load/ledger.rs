//! What one connection's sender counted: for every (phase, RPC), the calls scheduled, sent and
//! still in flight, and the tally of how they ended; for every phase, how late calls were sent.
//! Each sender owns its ledger outright (no lock on the hot path); ledgers merge at the end into
//! exactly the counts and histograms a single ledger of every call would hold.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use crate::mix::Rpc;
use crate::outcome::Outcome;
use crate::tally::{Tally, micros};

/// Which tally a call belongs to: the phase it was scheduled in and its RPC.
pub type Key = (usize, Rpc);

/// Calls of one key by stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Due in the schedule.
    pub scheduled: u64,
    /// Sent (scheduled less those over the in-flight cap).
    pub sent: u64,
    /// Sent and not yet ended.
    pub in_flight: u64,
}

/// The calls of one sender, or of several merged.
#[derive(Debug, Clone)]
pub struct Ledger {
    empty: Tally,
    tallies: HashMap<Key, Tally>,
    counts: HashMap<Key, Counts>,
    send_lag_us: HashMap<usize, Histogram<u64>>,
}

impl Ledger {
    /// An empty ledger.
    pub fn new() -> Result<Self, hdrhistogram::CreationError> {
        Ok(Self {
            empty: Tally::new()?,
            tallies: HashMap::new(),
            counts: HashMap::new(),
            send_lag_us: HashMap::new(),
        })
    }

    fn tally_mut(&mut self, key: Key) -> &mut Tally {
        let empty = &self.empty;
        self.tallies.entry(key).or_insert_with(|| empty.clone())
    }

    /// A call of `key` came due and the sender reached it `lag` late.
    pub fn due(&mut self, key: Key, lag: Duration) {
        self.counts.entry(key).or_default().scheduled += 1;
        let empty = self.empty.latency_us();
        self.send_lag_us
            .entry(key.0)
            .or_insert_with(|| empty.clone())
            .saturating_record(micros(lag));
    }

    /// The due call was not sent: the in-flight cap was reached.
    pub fn not_sent(&mut self, key: Key) {
        self.tally_mut(key).add_unmeasured(Outcome::NotSent, 1);
    }

    /// The due call was sent.
    pub fn sent(&mut self, key: Key) {
        let counts = self.counts.entry(key).or_default();
        counts.sent += 1;
        counts.in_flight += 1;
    }

    /// A sent call ended with `outcome` at `done`, `latency` after it was due.
    pub fn finished(&mut self, key: Key, outcome: Outcome, latency: Duration, done: Instant) {
        let counts = self.counts.entry(key).or_default();
        counts.in_flight = counts.in_flight.saturating_sub(1);
        self.tally_mut(key).record(outcome, latency, done);
    }

    /// Counts every call still in flight as unfinished (the drain timeout is over).
    pub fn give_up_in_flight(&mut self) {
        let stuck: Vec<(Key, u64)> = self
            .counts
            .iter_mut()
            .filter(|(_, c)| c.in_flight > 0)
            .map(|(&key, c)| (key, std::mem::take(&mut c.in_flight)))
            .collect();
        for (key, n) in stuck {
            self.tally_mut(key).add_unmeasured(Outcome::Unfinished, n);
        }
    }

    /// Adds `other`'s calls to this ledger.
    pub fn merge(&mut self, other: &Self) -> Result<(), hdrhistogram::AdditionError> {
        for (&key, tally) in &other.tallies {
            self.tally_mut(key).merge(tally)?;
        }
        for (&key, counts) in &other.counts {
            let mine = self.counts.entry(key).or_default();
            mine.scheduled += counts.scheduled;
            mine.sent += counts.sent;
            mine.in_flight += counts.in_flight;
        }
        for (&phase, lag) in &other.send_lag_us {
            match self.send_lag_us.get_mut(&phase) {
                Some(mine) => mine.add(lag)?,
                None => {
                    self.send_lag_us.insert(phase, lag.clone());
                }
            }
        }
        Ok(())
    }

    /// The tally of `key` (empty when no call of it ended).
    pub fn tally(&self, key: Key) -> Tally {
        self.tallies
            .get(&key)
            .cloned()
            .unwrap_or_else(|| self.empty.clone())
    }

    /// The counts of `key`.
    pub fn counts(&self, key: Key) -> Counts {
        self.counts.get(&key).copied().unwrap_or_default()
    }

    /// How late calls of `phase` were sent, microseconds.
    pub fn send_lag_us(&self, phase: usize) -> Histogram<u64> {
        self.send_lag_us
            .get(&phase)
            .cloned()
            .unwrap_or_else(|| self.empty.latency_us().clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::Code;

    /// The same calls, spread over `senders` ledgers by call number, then merged.
    fn spread(senders: usize, now: Instant) -> Ledger {
        let mut ledgers = vec![Ledger::new().unwrap(); senders];
        for i in 0..3000_u64 {
            let ledger = &mut ledgers[i as usize % senders];
            let key = ((i % 2) as usize, Rpc::SolveIk);
            ledger.due(key, Duration::from_micros(i % 50));
            match (i / 2) % 100 {
                0 => ledger.not_sent(key),
                1 => ledger.sent(key), // never answered
                2 => {
                    ledger.sent(key);
                    let outcome = Outcome::Status(Code::ResourceExhausted);
                    ledger.finished(key, outcome, Duration::from_micros(80), now);
                }
                _ => {
                    ledger.sent(key);
                    let latency = Duration::from_micros(100 + i);
                    ledger.finished(key, Outcome::Ok, latency, now + latency);
                }
            }
        }
        let mut total = Ledger::new().unwrap();
        for ledger in &mut ledgers {
            ledger.give_up_in_flight();
            total.merge(ledger).unwrap();
        }
        total
    }

    #[test]
    fn merged_ledgers_equal_one_ledger_of_every_call() {
        let now = Instant::now();
        let single = spread(1, now);
        let merged = spread(4, now);
        for phase in 0..2 {
            let key = (phase, Rpc::SolveIk);
            let (a, b) = (single.tally(key), merged.tally(key));
            assert!(a.latency_us() == b.latency_us());
            assert_eq!(a.errors(), b.errors());
            assert_eq!(a.ok(), b.ok());
            assert_eq!(a.last_done(), b.last_done());
            assert_eq!(single.counts(key), merged.counts(key));
            assert!(single.send_lag_us(phase) == merged.send_lag_us(phase));
        }
    }

    #[test]
    fn every_due_call_is_accounted_for() {
        let ledger = spread(3, Instant::now());
        for phase in 0..2 {
            let key = (phase, Rpc::SolveIk);
            let counts = ledger.counts(key);
            let tally = ledger.tally(key);
            assert_eq!(counts.scheduled, 1500);
            assert_eq!(counts.in_flight, 0);
            assert_eq!(tally.calls(), counts.scheduled);
            assert_eq!(counts.scheduled - counts.sent, 15);
            assert_eq!(tally.errors().get("IN_FLIGHT_CAP").copied(), Some(15));
            let unfinished = tally.errors().get("UNFINISHED").copied().unwrap_or(0);
            let exhausted = tally
                .errors()
                .get("RESOURCE_EXHAUSTED")
                .copied()
                .unwrap_or(0);
            assert_eq!((unfinished, exhausted), (15, 15));
            assert_eq!(tally.ok(), 1500 - 45);
        }
        assert_eq!(ledger.counts((5, Rpc::PlanGrasps)), Counts::default());
        assert_eq!(ledger.tally((5, Rpc::PlanGrasps)).calls(), 0);
    }
}
