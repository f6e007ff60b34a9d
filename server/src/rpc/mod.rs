//! The gRPC layer: the generated `graspd.v1` types, the `GraspPlanner` service implementation,
//! conversions between protobuf and domain types, and error-to-status mapping. Handlers are
//! thin: parse the request into domain types once, call the domain (the PlanGrasps pipeline,
//! kinematics, the learned policies), convert the answer; every error becomes a status in
//! `status`.

pub mod call;
pub mod convert;
mod grasps;
pub mod heavy;
mod kinematics;
mod policy;
mod status;

use std::sync::Arc;

use tonic::{Request, Response, Status, Streaming};

use graspd_pipeline::{Pipeline, RobotRegistry};

use crate::learned::{self, ModelKind, ServedModels};
use crate::limits::Limits;
use call::CallPermit;
use heavy::HeavyPool;

/// The generated protobuf and gRPC code of package `graspd.v1`.
#[allow(
    missing_docs,
    clippy::all,
    clippy::pedantic,
    clippy::unwrap_used,
    clippy::expect_used
)]
pub mod pb {
    tonic::include_proto!("graspd.v1");

    /// The encoded file descriptor set of `graspd.v1`, served by reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("graspd_descriptor");
}

pub use status::{ApiError, invalid};

/// What every handler shares: the loaded models and the PlanGrasps pipeline with its robots.
#[derive(Debug)]
pub struct Planner {
    models: Arc<ServedModels>,
    pipeline: Pipeline,
    heavy: Arc<HeavyPool>,
    limits: Limits,
    policy_batch_rows: usize,
}

impl Planner {
    /// A planner serving these models, planning grasps through `pipeline` on `heavy`'s threads
    /// (a pool planners may share), refusing calls past `limits`; StepPolicy calls are batched
    /// up to [`DEFAULT_POLICY_BATCH_ROWS`] rows a pass.
    pub fn new(
        models: Arc<ServedModels>,
        pipeline: Pipeline,
        heavy: Arc<HeavyPool>,
        limits: Limits,
    ) -> Self {
        Self {
            models,
            pipeline,
            heavy,
            limits,
            policy_batch_rows: crate::config::DEFAULT_POLICY_BATCH_ROWS,
        }
    }

    /// StepPolicy calls that arrive during a policy's forward pass share its next one, up to
    /// `rows` rows ([`LoadedModel::act_batched`](crate::learned::LoadedModel::act_batched));
    /// 0 or 1: each call runs alone.
    #[must_use]
    pub fn with_policy_batch_rows(mut self, rows: usize) -> Self {
        self.policy_batch_rows = rows;
        self
    }

    fn robots(&self) -> &Arc<RobotRegistry> {
        self.pipeline.robots()
    }
}

#[tonic::async_trait]
impl pb::grasp_planner_server::GraspPlanner for Planner {
    async fn solve_ik(
        &self,
        mut request: Request<pb::SolveIkRequest>,
    ) -> Result<Response<pb::SolveIkResponse>, Status> {
        let permit = CallPermit::of(&mut request);
        Ok(Response::new(
            kinematics::solve_ik(self.robots(), &self.limits, request.into_inner(), permit).await?,
        ))
    }

    async fn forward_kinematics(
        &self,
        request: Request<pb::ForwardKinematicsRequest>,
    ) -> Result<Response<pb::ForwardKinematicsResponse>, Status> {
        Ok(Response::new(kinematics::forward_kinematics(
            self.robots(),
            request.get_ref(),
        )?))
    }

    async fn register_robot(
        &self,
        mut request: Request<pb::RegisterRobotRequest>,
    ) -> Result<Response<pb::RegisterRobotResponse>, Status> {
        let permit = CallPermit::of(&mut request);
        Ok(Response::new(
            kinematics::register_robot(
                Arc::clone(self.robots()),
                &self.limits,
                request.into_inner(),
                permit,
            )
            .await?,
        ))
    }

    async fn list_robots(
        &self,
        _request: Request<pb::ListRobotsRequest>,
    ) -> Result<Response<pb::ListRobotsResponse>, Status> {
        Ok(Response::new(kinematics::list_robots(self.robots())))
    }

    async fn plan_grasps(
        &self,
        mut request: Request<pb::PlanGraspsRequest>,
    ) -> Result<Response<pb::PlanGraspsResponse>, Status> {
        let permit = CallPermit::of(&mut request);
        Ok(Response::new(
            grasps::plan_grasps(
                &self.pipeline,
                &self.heavy,
                &self.limits,
                request.into_inner(),
                permit,
            )
            .await?,
        ))
    }

    async fn step_policy(
        &self,
        request: Request<pb::StepPolicyRequest>,
    ) -> Result<Response<pb::StepPolicyResponse>, Status> {
        Ok(Response::new(
            policy::step_policy(
                &self.models.current(),
                request.into_inner(),
                self.policy_batch_rows,
            )
            .await?,
        ))
    }

    type StreamPolicyStream = policy::PolicySession;

    async fn stream_policy(
        &self,
        request: Request<Streaming<pb::PolicyStreamRequest>>,
    ) -> Result<Response<Self::StreamPolicyStream>, Status> {
        Ok(Response::new(policy::PolicySession::new(
            self.models.current(),
            request.into_inner(),
        )))
    }

    async fn list_models(
        &self,
        _request: Request<pb::ListModelsRequest>,
    ) -> Result<Response<pb::ListModelsResponse>, Status> {
        let registry = self.models.current();
        let default_grasp_model = self.pipeline.scorers().default_name().map(str::to_owned);
        let models = registry
            .iter()
            .map(|loaded| {
                let manifest = &loaded.manifest;
                pb::ModelInfo {
                    name: manifest.name.clone(),
                    kind: match manifest.kind {
                        ModelKind::GraspQuality => pb::ModelKind::GraspQuality,
                        ModelKind::Policy => pb::ModelKind::Policy,
                    }
                    .into(),
                    input_dim: u32::try_from(manifest.input_dim).unwrap_or(u32::MAX),
                    output_dim: u32::try_from(manifest.output_dim).unwrap_or(u32::MAX),
                    action_low: manifest.action_low.clone(),
                    action_high: manifest.action_high.clone(),
                    device: learned::device_name(loaded.model.device()).to_owned(),
                    manifest: loaded.manifest_text.clone(),
                    feature_spec: manifest.feature_spec.clone(),
                    is_default: manifest.kind == ModelKind::GraspQuality
                        && default_grasp_model.as_deref() == Some(&manifest.name),
                }
            })
            .collect();
        let refused = registry
            .refused()
            .iter()
            .map(|r| pb::RefusedModel {
                path: r.path.display().to_string(),
                reason: r.reason.clone(),
            })
            .collect();
        Ok(Response::new(pb::ListModelsResponse { models, refused }))
    }
}
