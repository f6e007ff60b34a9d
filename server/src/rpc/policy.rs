//! Handlers of policy serving: StepPolicy (a batch of observations → actions) and StreamPolicy
//! (one control loop on a bidirectional stream), both through the learned module.

use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, ready};
use std::time::Instant;

use tokio_stream::Stream;
use tonic::{Status, Streaming};

use super::pb;
use super::status::invalid;
use crate::learned::{ModelKind, ModelRegistry, model::LoadedModel};

/// The policy of this name, or NOT_FOUND listing the loaded ones.
fn policy(models: &ModelRegistry, name: &str) -> Result<Arc<LoadedModel>, Status> {
    if name.is_empty() {
        return Err(invalid("model", "missing: name a policy (see ListModels)"));
    }
    models
        .get(name)
        .filter(|m| m.manifest.kind == ModelKind::Policy)
        .ok_or_else(|| {
            let policies: Vec<&str> = models
                .iter()
                .filter(|m| m.manifest.kind == ModelKind::Policy)
                .map(|m| m.manifest.name.as_str())
                .collect();
            Status::not_found(format!(
                "model `{name}` is not a loaded policy; loaded policies: [{}]",
                policies.join(", ")
            ))
        })
}

/// Runs `rows` observations through the policy; actions clamped to the manifest's bounds.
fn act(
    model: &LoadedModel,
    field: &'static str,
    observations: &[f32],
    rows: usize,
) -> Result<(Vec<f32>, u32), Status> {
    let manifest = &model.manifest;
    let cols = manifest.input_dim;
    if observations.len() != rows * cols {
        return Err(invalid(
            field,
            format!(
                "expected {rows} × {cols} = {} values (model `{}` takes {cols} per observation), got {}",
                rows * cols,
                manifest.name,
                observations.len()
            ),
        ));
    }
    if let Some(i) = observations.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            field,
            format!(
                "value {i} is {}",
                observations.get(i).copied().unwrap_or(f32::NAN)
            ),
        ));
    }
    let start = Instant::now();
    let (mut actions, out_cols) = model.model.forward(field, observations, rows, cols)?;
    let elapsed = u32::try_from(start.elapsed().as_micros()).unwrap_or(u32::MAX);
    if out_cols != manifest.output_dim {
        return Err(Status::internal(format!(
            "model `{}` returned {out_cols} values per row, its manifest says {}",
            manifest.name, manifest.output_dim
        )));
    }
    if !manifest.action_low.is_empty() && !manifest.action_high.is_empty() {
        for (i, a) in actions.iter_mut().enumerate() {
            let j = i % out_cols;
            if let (Some(lo), Some(hi)) = (manifest.action_low.get(j), manifest.action_high.get(j))
            {
                *a = a.clamp(*lo, *hi);
            }
        }
    }
    Ok((actions, elapsed))
}

/// StepPolicy.
pub fn step_policy(
    models: &ModelRegistry,
    request: &pb::StepPolicyRequest,
) -> Result<pb::StepPolicyResponse, Status> {
    let model = policy(models, &request.model)?;
    let rows = request.batch_size.max(1) as usize;
    let (actions, inference_us) = act(&model, "observations", &request.observations, rows)?;
    Ok(pb::StepPolicyResponse {
        actions,
        batch_size: u32::try_from(rows).unwrap_or(u32::MAX),
        action_dim: u32::try_from(model.manifest.output_dim).unwrap_or(u32::MAX),
        inference_us,
    })
}

/// StreamPolicy: one control loop's session. Each observation is answered in order, inside
/// the poll of the answer stream itself (no task or channel between them, so an answer leaves in
/// the same wake-up that read its observation); the first message names the model. The session
/// ends after the first error it answers, and when the client goes away (the server goes on
/// serving others).
pub struct PolicySession {
    models: Arc<ModelRegistry>,
    inbound: Streaming<pb::PolicyStreamRequest>,
    model: Option<Arc<LoadedModel>>,
    ended: bool,
}

impl PolicySession {
    /// A session reading observations from `inbound`.
    pub fn new(models: Arc<ModelRegistry>, inbound: Streaming<pb::PolicyStreamRequest>) -> Self {
        Self {
            models,
            inbound,
            model: None,
            ended: false,
        }
    }
}

impl Stream for PolicySession {
    type Item = Result<pb::PolicyStreamResponse, Status>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        if self.ended {
            return Poll::Ready(None);
        }
        let this = &mut *self;
        match ready!(Pin::new(&mut this.inbound).poll_next(cx)) {
            None => Poll::Ready(None),
            Some(Err(status)) => {
                tracing::debug!(%status, "policy stream ended by the client");
                this.ended = true;
                Poll::Ready(None)
            }
            Some(Ok(request)) => {
                let answer = step_stream(&this.models, &mut this.model, &request);
                this.ended = answer.is_err();
                Poll::Ready(Some(answer))
            }
        }
    }
}

fn step_stream(
    models: &ModelRegistry,
    session: &mut Option<Arc<LoadedModel>>,
    request: &pb::PolicyStreamRequest,
) -> Result<pb::PolicyStreamResponse, Status> {
    let model = match session {
        Some(model) => {
            if !request.model.is_empty() && request.model != model.manifest.name {
                return Err(invalid(
                    "model",
                    format!(
                        "this stream serves `{}`; open another stream for `{}`",
                        model.manifest.name, request.model
                    ),
                ));
            }
            Arc::clone(model)
        }
        None => {
            let model = policy(models, &request.model)?;
            *session = Some(Arc::clone(&model));
            model
        }
    };
    let (action, inference_us) = act(&model, "observation", &request.observation, 1)?;
    Ok(pb::PolicyStreamResponse {
        sequence: request.sequence,
        action,
        inference_us,
    })
}
