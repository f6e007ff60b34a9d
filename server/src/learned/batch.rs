//! Opportunistic batching of policy calls: the calls that arrive while a policy's forward pass
//! runs, or while its runner yields to the runtime just before it, are answered together by one
//! pass. No call waits for a timer or a batch to fill: at a low rate each call is a batch of its
//! own, exactly as unbatched; under load one forward pass serves every call that queued
//! meanwhile, so the per-pass cost of libtorch is paid once for many calls. Rows must be
//! independent of each other, as they are in a feed-forward policy in evaluation mode; each call
//! is checked on its own before it joins a batch, so one bad call never fails the others.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use tokio::sync::oneshot;

use super::LearnedError;
use super::model::LoadedModel;
use super::policy::Actions;

/// Yields of the runner before its first pass at most, while calls keep joining.
const MAX_YIELDS: usize = 4;

/// One queued call.
struct Pending {
    observations: Vec<f32>,
    rows: usize,
    reply: oneshot::Sender<Result<Actions, LearnedError>>,
}

#[derive(Default)]
struct State {
    queue: Vec<Pending>,
    /// A forward pass of this model is running, and its runner will take what is queued.
    running: bool,
}

/// A policy's queue of calls waiting for the forward pass in progress.
#[derive(Default)]
pub struct Batcher {
    state: Mutex<State>,
}

impl std::fmt::Debug for Batcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Batcher").finish_non_exhaustive()
    }
}

impl Batcher {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl LoadedModel {
    /// [`LoadedModel::act`], batched with the calls of other clients that arrive while a forward
    /// pass of this model runs or its runner yields before one (see [`Self::run_queue`]), at
    /// most `max_rows` rows a pass (0 or 1: every call on its own).
    /// Answers equal [`LoadedModel::act`]'s (to floating-point rounding of the batched pass);
    /// [`Actions::inference`] is the time of the pass that served the call.
    ///
    /// # Errors
    /// As [`LoadedModel::act`]; a pass that fails fails every call it served.
    pub async fn act_batched(
        self: &Arc<Self>,
        field: &'static str,
        observations: Vec<f32>,
        rows: usize,
        max_rows: usize,
    ) -> Result<Actions, LearnedError> {
        self.check_observations(field, &observations, rows)?;
        if max_rows <= 1 || rows >= max_rows {
            return self.run(field, &observations, rows);
        }
        let (reply, answer) = oneshot::channel();
        let lead = {
            let mut state = self.batcher.lock();
            state.queue.push(Pending {
                observations,
                rows,
                reply,
            });
            !std::mem::replace(&mut state.running, true)
        };
        if lead {
            // The passes run on a task of their own: a lead call that goes away (its client
            // gone, its deadline passed) cannot strand the calls queued behind it.
            let model = Arc::clone(self);
            tokio::spawn(async move { model.run_queue(field, max_rows).await });
        }
        answer.await.unwrap_or_else(|_| {
            Err(LearnedError::Inference {
                model: self.manifest.name.clone(),
                reason: "the batched forward pass ended without an answer".to_owned(),
            })
        })
    }

    /// Runs passes until the queue is empty. Before the first, it yields while calls keep
    /// joining (at most [`MAX_YIELDS`] times): the calls this runtime worker has already
    /// received, or can read from its sockets, join the pass instead of waiting for the next.
    /// With nothing else to do, one yield returns at once.
    async fn run_queue(self: Arc<Self>, field: &'static str, max_rows: usize) {
        let mut queued = self.batcher.lock().queue.len();
        for _ in 0..MAX_YIELDS {
            tokio::task::yield_now().await;
            let now = self.batcher.lock().queue.len();
            if now == queued {
                break;
            }
            queued = now;
        }
        while self.run_pass(field, max_rows) {
            tokio::task::yield_now().await;
        }
    }

    /// Runs one pass over the queue's first calls, up to `max_rows` rows (at least one call),
    /// and answers them. Returns whether calls are still queued (the caller keeps the running
    /// flag and must run again); otherwise the flag is cleared.
    fn run_pass(&self, field: &'static str, max_rows: usize) -> bool {
        let batch: Vec<Pending> = {
            let mut state = self.batcher.lock();
            let mut rows = 0;
            let take = state
                .queue
                .iter()
                .take_while(|p| {
                    rows += p.rows;
                    rows <= max_rows
                })
                .count()
                .max(1)
                .min(state.queue.len());
            state.queue.drain(..take).collect()
        };
        self.answer(field, batch);
        let mut state = self.batcher.lock();
        if state.queue.is_empty() {
            state.running = false;
            false
        } else {
            true
        }
    }

    /// One forward pass over `batch`, its actions split back to each call.
    /// Every call was checked before it queued, so the pass runs unchecked.
    fn answer(&self, field: &'static str, mut batch: Vec<Pending>) {
        if batch.len() == 1 {
            if let Some(one) = batch.pop() {
                let _ = one.reply.send(self.run(field, &one.observations, one.rows));
            }
            return;
        }
        let rows: usize = batch.iter().map(|p| p.rows).sum();
        let mut input = Vec::with_capacity(rows * self.manifest.input_dim);
        for pending in &batch {
            input.extend_from_slice(&pending.observations);
        }
        let start = Instant::now();
        match self.run(field, &input, rows) {
            Ok(actions) => {
                let dim = actions.dim;
                let mut values = actions.values.into_iter();
                for pending in batch {
                    let mine: Vec<f32> = values.by_ref().take(pending.rows * dim).collect();
                    let _ = pending.reply.send(Ok(Actions {
                        values: mine,
                        dim,
                        inference: actions.inference,
                    }));
                }
            }
            Err(err) => {
                let reason = err.to_string();
                let elapsed = start.elapsed();
                for pending in batch {
                    let _ = pending.reply.send(Err(LearnedError::Inference {
                        model: self.manifest.name.clone(),
                        reason: format!("{reason} (batched pass of {rows} rows, {elapsed:?})"),
                    }));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::learned::ModelRegistry;

    /// The smoke policy `models/testdata/make_testdata.py` makes into `target/testdata`.
    fn affine() -> Arc<LoadedModel> {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/testdata");
        ModelRegistry::load_dir(&dir, tch::Device::Cpu)
            .policy("affine")
            .unwrap()
    }

    fn observations(n: usize, rows: usize) -> Vec<Vec<f32>> {
        (0..n)
            .map(|i| {
                (0..3 * rows)
                    .map(|j| (i * 7 + j) as f32 * 0.05 - 1.0)
                    .collect()
            })
            .collect()
    }

    fn assert_same(got: &Actions, want: &Actions) {
        assert_eq!(got.dim, want.dim);
        assert_eq!(got.values.len(), want.values.len());
        for (g, w) in got.values.iter().zip(&want.values) {
            assert!(
                (g - w).abs() < 1e-6,
                "{:?} vs {:?}",
                got.values,
                want.values
            );
        }
    }

    /// Each call's answer equals [`LoadedModel::act`] on its own observations.
    async fn assert_answers(
        model: &LoadedModel,
        obs: &[Vec<f32>],
        calls: Vec<tokio::task::JoinHandle<Result<Actions, LearnedError>>>,
        rows: usize,
    ) {
        assert_eq!(obs.len(), calls.len());
        for (o, call) in obs.iter().zip(calls) {
            assert_same(
                &call.await.unwrap().unwrap(),
                &model.act("observations", o, rows).unwrap(),
            );
        }
    }

    /// Queues `obs` as calls while a pass is marked running, and waits until all are queued.
    async fn queue_behind_a_pass(
        model: &Arc<LoadedModel>,
        obs: &[Vec<f32>],
        rows: usize,
        max_rows: usize,
    ) -> Vec<tokio::task::JoinHandle<Result<Actions, LearnedError>>> {
        model.batcher.lock().running = true;
        let calls = obs
            .iter()
            .cloned()
            .map(|o| {
                let model = Arc::clone(model);
                tokio::spawn(
                    async move { model.act_batched("observations", o, rows, max_rows).await },
                )
            })
            .collect();
        while model.batcher.lock().queue.len() < obs.len() {
            tokio::task::yield_now().await;
        }
        calls
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn calls_queued_during_a_pass_share_the_next_one() {
        let model = affine();
        let obs = observations(20, 1);
        let calls = queue_behind_a_pass(&model, &obs, 1, 256).await;
        assert!(
            !model.run_pass("observations", 256),
            "one pass takes every queued call"
        );
        assert!(!model.batcher.lock().running);
        assert_answers(&model, &obs, calls, 1).await;
    }

    #[tokio::test(flavor = "current_thread")]
    async fn calls_received_while_the_runner_yields_join_its_pass() {
        let model = affine();
        let obs = observations(8, 1);
        // All eight are ready before any runs: the first leads, the runner it spawns yields,
        // and the other seven queue meanwhile.
        let calls: Vec<_> = obs
            .iter()
            .cloned()
            .map(|o| {
                let model = Arc::clone(&model);
                tokio::spawn(async move { model.act_batched("observations", o, 1, 256).await })
            })
            .collect();
        let mut answers = Vec::new();
        for call in calls {
            answers.push(call.await.unwrap().unwrap());
        }
        // Every call reports the time of the pass that served it: one pass, one time.
        let first = answers[0].inference;
        assert!(
            answers.iter().all(|a| a.inference == first),
            "{:?}",
            answers.iter().map(|a| a.inference).collect::<Vec<_>>()
        );
        for (o, got) in obs.iter().zip(&answers) {
            assert_same(got, &model.act("observations", o, 1).unwrap());
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_lead_call_that_goes_away_strands_no_one() {
        let model = affine();
        let obs = observations(2, 1);
        // The first call leads, is polled until it waits for its answer, and is dropped (its
        // client gone) before its pass has run.
        let mut lead = Box::pin(model.act_batched("observations", obs[0].clone(), 1, 256));
        let waiting = std::future::poll_fn(|cx| {
            std::task::Poll::Ready(std::future::Future::poll(lead.as_mut(), cx).is_pending())
        })
        .await;
        assert!(waiting, "the lead waits for its pass");
        assert!(model.batcher.lock().running);
        drop(lead);
        let next = tokio::time::timeout(
            std::time::Duration::from_secs(10),
            model.act_batched("observations", obs[1].clone(), 1, 256),
        )
        .await
        .expect("the call behind a gone lead is answered")
        .unwrap();
        assert_same(&next, &model.act("observations", &obs[1], 1).unwrap());
        assert!(!model.batcher.lock().running);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_pass_takes_at_most_its_rows() {
        let model = affine();
        let obs = observations(10, 2);
        let calls = queue_behind_a_pass(&model, &obs, 2, 8).await;
        let mut passes = 1;
        while model.run_pass("observations", 8) {
            passes += 1;
            assert!(model.batcher.lock().running, "the runner keeps the flag");
        }
        assert_eq!(passes, 3, "4 calls of 2 rows a pass, then the last 2");
        assert_answers(&model, &obs, calls, 2).await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_bad_call_is_refused_alone_and_a_gone_client_harms_no_one() {
        let model = affine();
        let err = model
            .act_batched("observations", vec![1.0; 4], 1, 256)
            .await
            .unwrap_err();
        assert!(
            err.to_string().contains("expected 1 × 3 = 3 values"),
            "{err}"
        );
        let obs = observations(6, 1);
        let mut calls = queue_behind_a_pass(&model, &obs, 1, 256).await;
        let gone = calls.remove(0);
        gone.abort();
        let _ = gone.await;
        assert!(!model.run_pass("observations", 256));
        assert_answers(&model, &obs[1..], calls, 1).await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn many_concurrent_clients_all_get_their_own_answers() {
        let model = affine();
        let obs = observations(400, 1);
        let tasks: Vec<_> = obs
            .chunks(50)
            .map(|chunk| {
                let (model, chunk) = (Arc::clone(&model), chunk.to_vec());
                tokio::spawn(async move {
                    let calls = chunk.into_iter().map(|o| {
                        let model = Arc::clone(&model);
                        async move {
                            let got = model.act_batched("observations", o.clone(), 1, 64).await;
                            (o, got)
                        }
                    });
                    futures_util::future::join_all(calls).await
                })
            })
            .collect();
        for task in tasks {
            for (o, got) in task.await.unwrap() {
                assert_same(&got.unwrap(), &model.act("observations", &o, 1).unwrap());
            }
        }
        // The last runner clears the flag just after its answers went out.
        for _ in 0..1000 {
            if !model.batcher.lock().running {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(1)).await;
        }
        assert!(!model.batcher.lock().running, "nothing left running");
        assert!(model.batcher.lock().queue.is_empty());
    }
}
