//! The open-loop schedule: when each call is due. A run is a list of phases (a ramp, steady
//! steps, idle settles between them), each a segment whose rate changes linearly from its start
//! rate to its end rate. Call `i` of a segment is due when the integral of the rate reaches `i`,
//! computed from `i` alone, so send times never drift however long the run, and they never
//! depend on when earlier calls were answered.

use std::time::Duration;

/// A stretch of time whose offered rate changes linearly from `start_rate` to `end_rate`
/// (calls per second).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Rate at the segment's start, calls per second.
    pub start_rate: f64,
    /// Rate at the segment's end, calls per second.
    pub end_rate: f64,
    /// How long the segment lasts.
    pub duration: Duration,
}

impl Segment {
    /// A segment at a constant rate.
    pub fn steady(rate: f64, duration: Duration) -> Self {
        Self {
            start_rate: rate,
            end_rate: rate,
            duration,
        }
    }

    /// Calls sent up to `t` seconds into the segment: the integral of the rate.
    fn integral(&self, t: f64) -> f64 {
        let d = self.duration.as_secs_f64();
        if d <= 0.0 {
            return 0.0;
        }
        let slope = (self.end_rate - self.start_rate) / d;
        self.start_rate * t + 0.5 * slope * t * t
    }

    /// How many calls are due in `[0, duration)`: call `i` is due at the time the integral
    /// reaches `i`, so this is the integral at the end, rounded up (an integral that lands on a
    /// whole number, within rounding, puts its last call at the end, outside).
    pub fn calls(&self) -> u64 {
        let total = self.integral(self.duration.as_secs_f64()).max(0.0);
        let nearest = total.round();
        let calls = if (total - nearest).abs() < 1e-6 {
            nearest
        } else {
            total.ceil()
        };
        calls as u64
    }

    /// When call `i` is due, from the segment's start. With rate r(t) = r0 + a·t the integral
    /// r0·t + a·t²/2 = i solves to t = 2i / (r0 + √(r0² + 2ai)), a form that is exact for a
    /// constant rate (a = 0) and stable for a falling one.
    pub fn offset(&self, i: u64) -> Duration {
        if i == 0 {
            return Duration::ZERO;
        }
        let d = self.duration.as_secs_f64();
        let slope = if d > 0.0 {
            (self.end_rate - self.start_rate) / d
        } else {
            0.0
        };
        let i = i as f64;
        let r0 = self.start_rate;
        let root = (r0 * r0 + 2.0 * slope * i).max(0.0).sqrt();
        let t = 2.0 * i / (r0 + root);
        if t.is_finite() && t >= 0.0 {
            Duration::from_secs_f64(t)
        } else {
            self.duration
        }
    }
}

/// What a phase of the run is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhaseKind {
    /// The rate rising (or falling) to the first step.
    Ramp,
    /// A steady rate, measured.
    Steady,
    /// No calls: time for the previous step's backlog to drain.
    Settle,
}

impl PhaseKind {
    /// The name the rows carry.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ramp => "ramp",
            Self::Steady => "steady",
            Self::Settle => "settle",
        }
    }
}

/// One phase: its segment, where it starts in the run, and which step it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    /// Ramp, steady or settle.
    pub kind: PhaseKind,
    /// The step (0-based) this phase leads to or measures.
    pub step: usize,
    /// Its rates and length.
    pub segment: Segment,
    /// When it starts, from the run's start.
    pub start: Duration,
}

/// The whole run: phases back to back.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    phases: Vec<Phase>,
}

impl Schedule {
    /// A ramp from `rate_start` to the first step's rate over `ramp` (left out when zero), then
    /// each rate of `steps` steady for `duration`, with `settle` of silence between steps.
    pub fn new(
        rate_start: f64,
        ramp: Duration,
        steps: &[f64],
        duration: Duration,
        settle: Duration,
    ) -> Self {
        let mut phases = Vec::new();
        let mut start = Duration::ZERO;
        let mut push = |kind, step, segment: Segment| {
            phases.push(Phase {
                kind,
                step,
                segment,
                start,
            });
            start += segment.duration;
        };
        if let Some(&first) = steps.first()
            && !ramp.is_zero()
        {
            push(
                PhaseKind::Ramp,
                0,
                Segment {
                    start_rate: rate_start,
                    end_rate: first,
                    duration: ramp,
                },
            );
        }
        for (step, &rate) in steps.iter().enumerate() {
            if step > 0 && !settle.is_zero() {
                push(PhaseKind::Settle, step, Segment::steady(0.0, settle));
            }
            push(PhaseKind::Steady, step, Segment::steady(rate, duration));
        }
        Self { phases }
    }

    /// The phases in order.
    pub fn phases(&self) -> &[Phase] {
        &self.phases
    }

    /// Calls due over the whole run.
    pub fn calls(&self) -> u64 {
        self.phases.iter().map(|p| p.segment.calls()).sum()
    }

    /// How long sending lasts.
    pub fn length(&self) -> Duration {
        self.phases
            .last()
            .map_or(Duration::ZERO, |p| p.start + p.segment.duration)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn offsets(segment: &Segment) -> Vec<f64> {
        (0..segment.calls())
            .map(|i| segment.offset(i).as_secs_f64())
            .collect()
    }

    fn in_window(times: &[f64], from: f64, to: f64) -> usize {
        times.iter().filter(|&&t| t >= from && t < to).count()
    }

    #[test]
    fn a_constant_rate_sends_rate_calls_every_second() {
        let segment = Segment::steady(1000.0, Duration::from_secs(10));
        assert_eq!(segment.calls(), 10_000);
        let times = offsets(&segment);
        for second in 0..10 {
            let second = f64::from(second);
            assert_eq!(in_window(&times, second, second + 1.0), 1000);
        }
        assert!(times.windows(2).all(|w| w[1] > w[0]));
        assert!((times[1] - 0.001).abs() < 1e-12);
        assert!(*times.last().unwrap() < 10.0);
    }

    #[test]
    fn a_fractional_total_rounds_up_and_stays_inside() {
        let segment = Segment::steady(3.0, Duration::from_millis(1500));
        assert_eq!(segment.calls(), 5); // 0, 1/3, 2/3, 1, 4/3
        assert!(segment.offset(4) < segment.duration);
        assert!(segment.offset(5) >= segment.duration);
    }

    #[test]
    fn send_times_do_not_drift_over_long_runs() {
        let segment = Segment::steady(20_000.0, Duration::from_secs(24 * 3600));
        for i in [1_u64, 1_000_000, 123_456_789, 1_727_999_999] {
            let expected = i as f64 / 20_000.0;
            let got = segment.offset(i).as_secs_f64();
            assert!(
                (got - expected).abs() < 1e-6,
                "call {i}: {got} vs {expected}"
            );
        }
        assert_eq!(segment.calls(), 20_000 * 24 * 3600);
    }

    #[test]
    fn a_linear_ramp_sends_the_integral_of_its_rate() {
        // 0 → 1000/s over 10 s: 5000 calls, a quarter of them in the first half.
        let segment = Segment {
            start_rate: 0.0,
            end_rate: 1000.0,
            duration: Duration::from_secs(10),
        };
        assert_eq!(segment.calls(), 5000);
        let times = offsets(&segment);
        assert!(times.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(in_window(&times, 0.0, 5.0), 1250);
        assert_eq!(in_window(&times, 5.0, 10.0), 3750);
        // The last second carries the mean of 900 and 1000 calls/s.
        assert_eq!(in_window(&times, 9.0, 10.0), 950);
    }

    #[test]
    fn a_falling_ramp_is_the_mirror_of_a_rising_one() {
        let segment = Segment {
            start_rate: 1000.0,
            end_rate: 200.0,
            duration: Duration::from_secs(4),
        };
        assert_eq!(segment.calls(), 2400);
        let times = offsets(&segment);
        assert!(times.windows(2).all(|w| w[1] > w[0]));
        // First second: 1000 → 800, mean 900.
        assert_eq!(in_window(&times, 0.0, 1.0), 900);
        assert_eq!(in_window(&times, 3.0, 4.0), 300);
    }

    #[test]
    fn a_silent_segment_sends_nothing() {
        assert_eq!(Segment::steady(0.0, Duration::from_secs(3)).calls(), 0);
        assert_eq!(Segment::steady(100.0, Duration::ZERO).calls(), 0);
    }

    #[test]
    fn phases_follow_each_other_without_gaps() {
        let schedule = Schedule::new(
            100.0,
            Duration::from_secs(2),
            &[1000.0, 2000.0],
            Duration::from_secs(5),
            Duration::from_secs(1),
        );
        let kinds: Vec<_> = schedule.phases().iter().map(|p| p.kind).collect();
        assert_eq!(
            kinds,
            [
                PhaseKind::Ramp,
                PhaseKind::Steady,
                PhaseKind::Settle,
                PhaseKind::Steady
            ]
        );
        for pair in schedule.phases().windows(2) {
            assert_eq!(pair[0].start + pair[0].segment.duration, pair[1].start);
        }
        assert_eq!(schedule.length(), Duration::from_secs(13));
        assert_eq!(schedule.calls(), 1100 + 5000 + 10_000);
        let no_ramp = Schedule::new(
            0.0,
            Duration::ZERO,
            &[50.0],
            Duration::from_secs(2),
            Duration::ZERO,
        );
        assert_eq!(no_ramp.phases().len(), 1);
        assert_eq!(no_ramp.calls(), 100);
    }
}
