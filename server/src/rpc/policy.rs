//! Handlers of policy serving: StepPolicy (a batch of observations → actions) and StreamPolicy
//! (one control loop on a bidirectional stream), both through the learned module.

use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, ready};

use tokio_stream::Stream;
use tonic::{Status, Streaming};

use super::convert::micros;
use super::pb;
use super::status::{ApiError, invalid};
use crate::learned::{LoadedModel, ModelRegistry};

/// StepPolicy: a batch of observations (`batch_size` rows, 0 meaning 1) → actions.
pub async fn step_policy(
    models: &ModelRegistry,
    request: pb::StepPolicyRequest,
    batch_rows: usize,
) -> Result<pb::StepPolicyResponse, ApiError> {
    let model = models.policy(&request.model)?;
    let rows = request.batch_size.max(1) as usize;
    let actions = model
        .act_batched("observations", request.observations, rows, batch_rows)
        .await?;
    Ok(pb::StepPolicyResponse {
        inference_us: micros(actions.inference),
        batch_size: u32::try_from(rows).unwrap_or(u32::MAX),
        action_dim: u32::try_from(actions.dim).unwrap_or(u32::MAX),
        actions: actions.values,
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
                let answer =
                    step_stream(&this.models, &mut this.model, &request).map_err(Status::from);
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
) -> Result<pb::PolicyStreamResponse, ApiError> {
    let model = match session {
        Some(model) if !request.model.is_empty() && request.model != model.manifest.name => {
            return Err(invalid(
                "model",
                format!(
                    "this stream serves `{}`; open another stream for `{}`",
                    model.manifest.name, request.model
                ),
            )
            .into());
        }
        Some(model) => Arc::clone(model),
        None => Arc::clone(session.insert(models.policy(&request.model)?)),
    };
    let actions = model.act("observation", &request.observation, 1)?;
    Ok(pb::PolicyStreamResponse {
        sequence: request.sequence,
        inference_us: micros(actions.inference),
        action: actions.values,
    })
}
