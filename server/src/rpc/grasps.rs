//! The PlanGrasps handler: request → checked [`PlanRequest`], the pipeline on the blocking pool,
//! answer → `PlanGraspsResponse`.

use std::sync::Arc;

use graspd_grasp::{Constraints, Gripper, NmsParams, PlanParams, Ranking, SamplerParams};
use graspd_perception::{
    Aabb, CameraIntrinsics, DepthEncoding, DepthImage, ImageMask, PerceptionError,
    PerceptionParams, Target,
};
use nalgebra::{Isometry3, Point3, Vector3};
use tonic::Status;

use super::convert::{isometry, optional_isometry, pose};
use super::kinematics::robot;
use super::pb;
use super::status::invalid;
use crate::inspect::Inspector;
use crate::planning::{self, PlanOut, PlanRequest, PlanningError, Reach};
use crate::robots::RobotRegistry;

/// Most grasps a call may ask for.
const MAX_GRASPS: u32 = 100;
/// Most candidates a call may sample.
const MAX_SAMPLES: u32 = 20_000;

fn perception_status(err: PerceptionError) -> Status {
    // Every perception error names its request field already.
    Status::invalid_argument(err.to_string())
}

fn planning_status(err: PlanningError) -> Status {
    match err {
        PlanningError::Perception(err) => perception_status(err),
        PlanningError::Plan(graspd_grasp::PlanError::Gripper(err)) => {
            Status::invalid_argument(err.to_string())
        }
        PlanningError::Plan(err @ graspd_grasp::PlanError::NoScorer) => {
            Status::failed_precondition(err.to_string())
        }
        PlanningError::Plan(err) => Status::internal(err.to_string()),
        PlanningError::Scene(err) => Status::internal(err.to_string()),
    }
}

fn aabb(field: &str, b: &pb::Box3) -> Result<Aabb, Status> {
    let corner = |name: &str, v: Option<&pb::Vector3>| -> Result<Point3<f32>, Status> {
        let v = v.ok_or_else(|| invalid(format!("{field}.{name}"), "missing"))?;
        if ![v.x, v.y, v.z].iter().all(|c| c.is_finite()) {
            return Err(invalid(format!("{field}.{name}"), "not finite"));
        }
        Ok(Point3::new(v.x as f32, v.y as f32, v.z as f32))
    };
    let (lo, hi) = (
        corner("min", b.min.as_ref())?,
        corner("max", b.max.as_ref())?,
    );
    if lo.x > hi.x || lo.y > hi.y || lo.z > hi.z {
        return Err(invalid(field, "min must not exceed max on any axis"));
    }
    Ok(Aabb { min: lo, max: hi })
}

fn or_default<T: PartialEq + Default + Copy>(value: T, default: T) -> T {
    if value == T::default() {
        default
    } else {
        value
    }
}

fn positive(field: &str, value: f64) -> Result<f64, Status> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(invalid(
            field,
            format!("{value} is not a non-negative number"),
        ))
    }
}

fn gripper(request: &pb::PlanGraspsRequest) -> Result<Gripper, Status> {
    match &request.gripper {
        None => Ok(Gripper::franka_hand()),
        Some(pb::plan_grasps_request::Gripper::GripperName(name)) => Gripper::builtin(name)
            .ok_or_else(|| {
                invalid(
                    "gripper_name",
                    format!(
                        "unknown gripper `{name}`; built-in: {}",
                        Gripper::BUILTIN_NAMES.join(", ")
                    ),
                )
            }),
        Some(pb::plan_grasps_request::Gripper::GripperGeometry(g)) => {
            let gripper = Gripper {
                name: "custom".to_owned(),
                max_width: g.max_width as f32,
                min_width: g.min_width as f32,
                finger_length: g.finger_length as f32,
                finger_width: g.finger_width as f32,
                finger_thickness: g.finger_thickness as f32,
                palm_depth: g.palm_depth as f32,
                palm_width: g.palm_width as f32,
                palm_length: or_default(g.palm_length, g.max_width + 2.0 * g.finger_thickness)
                    as f32,
                flange_to_tcp: g.flange_to_tcp as f32,
                tcp_to_fingertip: g.tcp_to_fingertip as f32,
            };
            gripper
                .validate()
                .map_err(|err| Status::invalid_argument(err.to_string()))?;
            Ok(gripper)
        }
    }
}

fn perception_params(
    p: Option<&pb::PerceptionParams>,
    seed: u64,
) -> Result<PerceptionParams, Status> {
    let defaults = PerceptionParams::default();
    let Some(p) = p else {
        return Ok(PerceptionParams { seed, ..defaults });
    };
    let params = PerceptionParams {
        voxel_size: or_default(
            positive("perception.voxel_size", p.voxel_size)? as f32,
            defaults.voxel_size,
        ),
        outlier_neighbours: or_default(p.outlier_neighbours as usize, defaults.outlier_neighbours),
        outlier_std_ratio: or_default(
            positive("perception.outlier_std_ratio", p.outlier_std_ratio)? as f32,
            defaults.outlier_std_ratio,
        ),
        plane_distance: or_default(
            positive("perception.plane_distance", p.plane_distance)? as f32,
            defaults.plane_distance,
        ),
        cluster_tolerance: or_default(
            positive("perception.cluster_tolerance", p.cluster_tolerance)? as f32,
            defaults.cluster_tolerance,
        ),
        min_cluster_points: or_default(p.min_cluster_points as usize, defaults.min_cluster_points),
        normal_neighbours: or_default(p.normal_neighbours as usize, defaults.normal_neighbours),
        seed,
        ..defaults
    };
    params.validate().map_err(perception_status)?;
    Ok(params)
}

fn plan_params(
    request: &pb::PlanGraspsRequest,
    workspace: Option<&Aabb>,
    has_model: bool,
) -> Result<PlanParams, Status> {
    let defaults = SamplerParams::default();
    let g = request.grasp.unwrap_or_default();
    if g.num_samples > MAX_SAMPLES {
        return Err(invalid(
            "grasp.num_samples",
            format!("{} is more than the {MAX_SAMPLES} allowed", g.num_samples),
        ));
    }
    let friction = or_default(
        positive("grasp.friction", g.friction)?,
        f64::from(defaults.friction),
    );
    if friction > 2.0 {
        return Err(invalid("grasp.friction", format!("{friction} is above 2")));
    }
    let approach = match &g.approach_in_world {
        None => None,
        Some(v) => {
            let direction = Vector3::new(v.x, v.y, v.z);
            let direction = direction.try_normalize(1e-9).ok_or_else(|| {
                invalid(
                    "grasp.approach_in_world",
                    "must be a non-zero, finite direction",
                )
            })?;
            let angle = or_default(
                positive("grasp.max_approach_angle", g.max_approach_angle)?,
                30_f64.to_radians(),
            );
            if angle > std::f64::consts::PI {
                return Err(invalid(
                    "grasp.max_approach_angle",
                    format!("{angle} rad is more than π"),
                ));
            }
            Some((direction.cast::<f32>(), angle as f32))
        }
    };
    let workspace = workspace.map(|b| (b.min, b.max));
    let nms = NmsParams::default();
    let ranking = match pb::Ranking::try_from(request.ranking) {
        Ok(pb::Ranking::Auto) if has_model => Ranking::Learned,
        Ok(pb::Ranking::Auto | pb::Ranking::Analytic) => Ranking::Analytic,
        Ok(pb::Ranking::Learned) => Ranking::Learned,
        Ok(pb::Ranking::Random) => Ranking::Random,
        Err(_) => {
            return Err(invalid(
                "ranking",
                format!("{} is not a Ranking", request.ranking),
            ));
        }
    };
    if request.max_grasps > MAX_GRASPS {
        return Err(invalid(
            "max_grasps",
            format!(
                "{} is more than the {MAX_GRASPS} allowed",
                request.max_grasps
            ),
        ));
    }
    Ok(PlanParams {
        sampler: SamplerParams {
            num_samples: or_default(g.num_samples as usize, defaults.num_samples),
            friction: friction as f32,
            min_points_in_hand: or_default(g.min_points_in_hand, defaults.min_points_in_hand),
            seed: request.seed,
            ..defaults
        },
        constraints: Constraints {
            approach,
            workspace,
        },
        nms: NmsParams {
            distance: or_default(
                positive("grasp.nms_distance", g.nms_distance)? as f32,
                nms.distance,
            ),
            angle: or_default(positive("grasp.nms_angle", g.nms_angle)? as f32, nms.angle),
        },
        max_grasps: or_default(request.max_grasps, 10) as usize,
        ranking,
    })
}

fn reach(registry: &RobotRegistry, r: Option<&pb::Reachability>) -> Result<Option<Reach>, Status> {
    let Some(r) = r.filter(|r| !r.robot.is_empty()) else {
        return Ok(None);
    };
    let robot = robot(registry, &r.robot).map_err(|status| {
        if status.code() == tonic::Code::NotFound {
            Status::not_found(format!("reachability.robot: {}", status.message()))
        } else {
            status
        }
    })?;
    Ok(Some(Reach {
        robot,
        world_from_base: optional_isometry(
            "reachability.world_from_base",
            r.world_from_base.as_ref(),
        )?
        .unwrap_or_else(Isometry3::identity),
        pregrasp_distance: or_default(
            positive("reachability.pregrasp_distance", r.pregrasp_distance)?,
            0.10,
        ),
        lift_distance: or_default(
            positive("reachability.lift_distance", r.lift_distance)?,
            0.20,
        ),
        waypoints_per_segment: or_default(r.waypoints_per_segment.min(100), 10) as usize,
    }))
}

/// PlanGrasps.
pub async fn plan_grasps(
    registry: &RobotRegistry,
    scorer: Option<Arc<dyn graspd_grasp::Scorer>>,
    inspector: Arc<Inspector>,
    request: pb::PlanGraspsRequest,
) -> Result<pb::PlanGraspsResponse, Status> {
    let gripper = gripper(&request)?;
    let world_from_camera = match request.world_from_camera.as_ref() {
        Some(p) => isometry("world_from_camera", Some(p))?,
        None => Isometry3::identity(),
    };
    let workspace = request
        .workspace_in_world
        .as_ref()
        .map(|b| aabb("workspace_in_world", b))
        .transpose()?;
    let mut perception = perception_params(request.perception.as_ref(), request.seed)?;
    if request.world_from_camera.is_none() {
        // Without the camera pose "up" is unknown: take the dominant plane at any tilt.
        perception.plane_max_tilt = std::f32::consts::FRAC_PI_2;
    }
    let plan = plan_params(&request, workspace.as_ref(), scorer.is_some())?;
    if plan.ranking == Ranking::Learned && scorer.is_none() {
        return Err(Status::failed_precondition(
            "ranking: LEARNED needs a grasp-quality model and none is loaded (see ListModels)",
        ));
    }
    let reach = reach(registry, request.reachability.as_ref())?;
    let request = Arc::new(request);
    let worker_request = Arc::clone(&request);
    let out = tokio::task::spawn_blocking(move || -> Result<PlanOut, Status> {
        let request = worker_request.as_ref();
        let cloud = match &request.input {
            None => return Err(invalid("input", "missing: set point_cloud or depth_image")),
            Some(pb::plan_grasps_request::Input::PointCloud(cloud)) => {
                graspd_perception::decode_point_cloud(&cloud.xyz, &cloud.rgb)
                    .map_err(perception_status)?
            }
            Some(pb::plan_grasps_request::Input::DepthImage(image)) => {
                let k = image
                    .intrinsics
                    .as_ref()
                    .ok_or_else(|| invalid("depth_image.intrinsics", "missing"))?;
                let encoding = match pb::DepthEncoding::try_from(image.encoding) {
                    Ok(pb::DepthEncoding::Uint16) => DepthEncoding::Uint16 {
                        depth_scale: or_default(
                            image.depth_scale,
                            graspd_perception::DEFAULT_DEPTH_SCALE,
                        ),
                    },
                    Ok(pb::DepthEncoding::Float32) => DepthEncoding::Float32,
                    _ => return Err(invalid("depth_image.encoding", "set UINT16 or FLOAT32")),
                };
                let depth = DepthImage {
                    intrinsics: CameraIntrinsics {
                        width: k.width,
                        height: k.height,
                        fx: k.fx,
                        fy: k.fy,
                        cx: k.cx,
                        cy: k.cy,
                    },
                    encoding,
                    data: &image.data,
                    rgb: &image.rgb,
                };
                graspd_perception::deproject_depth(&depth).map_err(perception_status)?
            }
        };
        let target = match &request.target {
            None => None,
            Some(pb::plan_grasps_request::Target::ObjectId(id)) => Some(Target::Object(*id)),
            Some(pb::plan_grasps_request::Target::Mask(mask)) => Some(Target::Mask(ImageMask {
                width: mask.width,
                height: mask.height,
                data: &mask.data,
            })),
            Some(pb::plan_grasps_request::Target::BoxInWorld(b)) => {
                Some(Target::BoxInWorld(aabb("box_in_world", b)?))
            }
        };
        planning::plan(
            PlanRequest {
                cloud,
                world_from_camera,
                workspace,
                target,
                gripper,
                perception,
                plan,
                reach,
            },
            scorer.as_deref(),
            &inspector,
        )
        .map_err(planning_status)
    })
    .await
    .map_err(|err| Status::internal(format!("planning worker failed: {err}")))??;
    Ok(response(&out, &world_from_camera))
}

fn vector(p: &Point3<f32>) -> pb::Vector3 {
    pb::Vector3 {
        x: f64::from(p.x),
        y: f64::from(p.y),
        z: f64::from(p.z),
    }
}

fn count(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

fn response(out: &PlanOut, world_from_camera: &Isometry3<f64>) -> pb::PlanGraspsResponse {
    let camera_from_world = world_from_camera.inverse();
    let camera_from_world_f32: Isometry3<f32> = camera_from_world.cast();
    let grasps = out
        .grasps
        .iter()
        .map(|g| {
            let q = &g.grasp.quality;
            let c = &g.grasp.candidate;
            pb::Grasp {
                pose_in_camera: Some(pose(&(camera_from_world * g.world_from_grasp))),
                pose_in_world: Some(pose(&g.world_from_grasp)),
                pose_in_base: g.reach.as_ref().map(|r| pose(&r.base_from_tcp)),
                width: f64::from(c.width),
                depth: f64::from(c.depth),
                contact_a_in_camera: Some(vector(&(camera_from_world_f32 * c.contacts[0]))),
                contact_b_in_camera: Some(vector(&(camera_from_world_f32 * c.contacts[1]))),
                tcp_in_world: Some(pose(&g.world_from_tcp)),
                flange_in_world: Some(pose(&g.world_from_flange)),
                scores: Some(pb::GraspScores {
                    rank: f64::from(g.grasp.rank),
                    analytic: f64::from(g.grasp.analytic),
                    learned: g.grasp.learned.map_or(f64::NAN, f64::from),
                    epsilon: f64::from(q.epsilon),
                    gws_volume: f64::from(q.gws_volume),
                    min_force_closure_friction: q.min_force_closure_friction.map_or(0.0, f64::from),
                }),
                object_id: c.object_id,
                joints: g.reach.as_ref().and_then(|r| {
                    r.path.get(r.grasp_index).map(|q| pb::JointPositions {
                        positions: q.as_slice().to_vec(),
                    })
                }),
                path: g.reach.as_ref().map(|r| pb::JointPath {
                    waypoints: r
                        .path
                        .iter()
                        .map(|q| pb::JointPositions {
                            positions: q.as_slice().to_vec(),
                        })
                        .collect(),
                    grasp_index: count(r.grasp_index),
                }),
            }
        })
        .collect();
    let p = &out.perception;
    let k = &out.counts;
    let plane = out.table.map(|t| (t.normal.into_inner(), t.d));
    pb::PlanGraspsResponse {
        grasps,
        timings: out
            .timings
            .iter()
            .map(|(stage, d)| pb::StageTiming {
                stage: (*stage).to_owned(),
                duration_ms: d.as_secs_f64() * 1e3,
            })
            .collect(),
        counts: Some(pb::PlanCounts {
            input_points: count(p.input_points),
            invalid_points: count(p.invalid_points),
            workspace_points: count(p.workspace_points),
            voxel_points: count(p.voxel_points),
            outlier_points: count(p.outlier_points),
            table_points: count(p.table_points),
            objects: count(p.objects),
            sampled: k.sampled,
            collided: k.collided,
            empty: k.empty,
            out_of_range: k.out_of_range,
            approach_rejected: k.approach_rejected,
            unreachable: out.unreachable,
            suppressed: k.suppressed,
            kept: count(out.grasps.len()),
            workspace_rejected: k.workspace_rejected,
            candidates: k.candidates,
        }),
        plane_a: plane.map_or(0.0, |(n, _)| f64::from(n.x)),
        plane_b: plane.map_or(0.0, |(n, _)| f64::from(n.y)),
        plane_c: plane.map_or(0.0, |(n, _)| f64::from(n.z)),
        plane_d: plane.map_or(0.0, |(_, d)| f64::from(d)),
        ranking: match out.ranking {
            Ranking::Analytic => pb::Ranking::Analytic,
            Ranking::Learned => pb::Ranking::Learned,
            Ranking::Random => pb::Ranking::Random,
        }
        .into(),
    }
}
