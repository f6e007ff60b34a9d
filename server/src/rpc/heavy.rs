//! The threads PlanGrasps computes on: a rayon pool of the server's own whose threads run, by
//! default, under Linux's `SCHED_IDLE` policy, below the async workers that answer SolveIK and the
//! policies. A plan uses every core nothing else wants; when a light call arrives, the kernel
//! preempts the plan for it at once, so a flood of plans cannot hold SolveIK behind a scheduling
//! slice of theirs. Every parallel stage of a plan (perception, the sampler, the learned scorer's
//! split pass) runs on the pool that runs the plan.

use std::panic::AssertUnwindSafe;

use graspd_perception::Cancel;

use super::call::{CallPermit, hand_off};
use crate::config::HeavyPriority;

/// A heavy call's work that could not answer.
#[derive(Debug, thiserror::Error)]
pub enum HeavyError {
    /// The work panicked (a bug: the panic is caught so the server keeps serving).
    #[error("the planner's work panicked: {0}")]
    Panicked(String),
    /// The pool dropped the work without running it (the server is shutting down).
    #[error("the planner's pool dropped the work")]
    Dropped,
}

/// The pool heavy calls compute on.
#[derive(Debug)]
pub struct HeavyPool {
    pool: rayon::ThreadPool,
}

impl HeavyPool {
    /// A pool of `threads` threads (0: one per core) named `graspd-plan-N`, scheduled at
    /// `priority`.
    ///
    /// # Errors
    /// When the threads cannot be started.
    pub fn new(
        threads: usize,
        priority: HeavyPriority,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|index| format!("graspd-plan-{index}"))
            .start_handler(move |_| {
                if priority == HeavyPriority::Idle {
                    policy::idle();
                }
            })
            .build()?;
        Ok(Self { pool })
    }

    /// Threads of the pool.
    #[must_use]
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Runs `work` on the pool with the call's cancellation token, which is cancelled when the
    /// call's future is dropped (the client gone, the deadline passed); the call's slots
    /// (`permit`) stay taken until `work` returns. A panic in `work` is caught and answered as
    /// an error.
    ///
    /// # Errors
    /// [`HeavyError`] when `work` panicked or the pool dropped it.
    pub async fn run<T, F>(&self, permit: Option<CallPermit>, work: F) -> Result<T, HeavyError>
    where
        F: FnOnce(Cancel) -> T + Send + 'static,
        T: Send + 'static,
    {
        let (_guard, job) = hand_off(permit, work);
        let (answer, answered) = tokio::sync::oneshot::channel();
        self.pool.spawn(move || {
            let outcome = std::panic::catch_unwind(AssertUnwindSafe(job)).map_err(|panic| {
                let text = panic
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_owned())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                HeavyError::Panicked(text)
            });
            // The call may have gone: its answer is then dropped with nobody to read it.
            let _ = answer.send(outcome);
        });
        answered.await.map_err(|_| HeavyError::Dropped)?
    }
}

/// The calling thread's scheduling policy.
mod policy {
    /// Whether the calling thread runs under `SCHED_IDLE`.
    #[cfg(test)]
    pub fn is_idle() -> bool {
        #[cfg(target_os = "linux")]
        {
            use thread_priority::{NormalThreadSchedulePolicy, ThreadSchedulePolicy};
            thread_priority::thread_schedule_policy()
                == Ok(ThreadSchedulePolicy::Normal(
                    NormalThreadSchedulePolicy::Idle,
                ))
        }
        #[cfg(not(target_os = "linux"))]
        {
            false
        }
    }

    /// Moves the calling thread to `SCHED_IDLE`, which needs no privilege; where that fails
    /// (a sandbox that forbids the call), the thread keeps its policy and says so.
    pub fn idle() {
        #[cfg(target_os = "linux")]
        {
            use thread_priority::{
                NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
            };
            let idle = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
            // The crate also resets the nice value, which fails in a process started niced;
            // the policy is what counts, so it is read back rather than the result trusted.
            let set = thread_priority::set_thread_priority_and_policy(
                thread_priority::thread_native_id(),
                ThreadPriority::Min,
                idle,
            );
            if thread_priority::thread_schedule_policy() != Ok(idle) {
                tracing::warn!(
                    error = ?set.err(),
                    "cannot move a planner thread to SCHED_IDLE: it keeps its priority"
                );
            }
        }
        #[cfg(not(target_os = "linux"))]
        tracing::warn!("SCHED_IDLE is Linux's: the planner's threads keep their priority");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn work_runs_on_idle_threads_of_its_own() {
        let pool = HeavyPool::new(2, HeavyPriority::Idle).unwrap();
        let name = || std::thread::current().name().map(str::to_owned);
        let (thread, idle) = pool
            .run(None, move |_| (name(), policy::is_idle()))
            .await
            .unwrap();
        assert!(
            thread
                .as_deref()
                .is_some_and(|n| n.starts_with("graspd-plan-")),
            "{thread:?}"
        );
        assert_eq!(idle, cfg!(target_os = "linux"));
        assert!(!policy::is_idle(), "the caller keeps its policy");
        // Both halves of a parallel stage run on the pool, both at its priority.
        let (left, right) = pool
            .run(None, move |_| {
                rayon::join(
                    move || (name(), policy::is_idle()),
                    move || (name(), policy::is_idle()),
                )
            })
            .await
            .unwrap();
        for (thread, idle) in [left, right] {
            assert!(thread.is_some_and(|n| n.starts_with("graspd-plan-")));
            assert_eq!(idle, cfg!(target_os = "linux"));
        }
        let normal = HeavyPool::new(1, HeavyPriority::Normal).unwrap();
        assert!(!normal.run(None, |_| policy::is_idle()).await.unwrap());
    }

    #[tokio::test]
    async fn a_panic_is_answered_as_an_error_and_the_pool_keeps_serving() {
        let pool = HeavyPool::new(1, HeavyPriority::Normal).unwrap();
        let failed = pool
            .run(None, |_| -> u32 {
                std::panic::panic_any("boom".to_owned())
            })
            .await;
        assert!(
            matches!(&failed, Err(HeavyError::Panicked(text)) if text == "boom"),
            "{failed:?}"
        );
        assert_eq!(pool.run(None, |_| 7).await.unwrap(), 7);
    }

    #[tokio::test]
    async fn a_dropped_call_cancels_its_work() {
        let pool = HeavyPool::new(1, HeavyPriority::Normal).unwrap();
        let (seen, saw) = std::sync::mpsc::sync_channel(1);
        let (started, start) = std::sync::mpsc::sync_channel(1);
        let call = pool.run(None, move |cancel| {
            let _ = started.send(());
            let begin = std::time::Instant::now();
            while !cancel.is_cancelled() && begin.elapsed() < std::time::Duration::from_secs(10) {
                std::thread::yield_now();
            }
            let _ = seen.send(cancel.is_cancelled());
        });
        // Poll the call until its work has started, then drop it as a departing client does.
        let mut call = Box::pin(call);
        tokio::select! {
            _ = &mut call => panic!("the work cannot finish before it is cancelled"),
            () = async {
                while start.try_recv().is_err() {
                    tokio::time::sleep(std::time::Duration::from_millis(1)).await;
                }
            } => {}
        }
        drop(call);
        let cancelled = saw
            .recv_timeout(std::time::Duration::from_secs(10))
            .unwrap();
        assert!(cancelled, "the work saw its call cancelled");
    }
}
