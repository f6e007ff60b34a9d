//! The PlanGrasps handler: the wire request parsed into a [`PlanRequest`], the pipeline on the
//! blocking pool, the answer back on the wire. Zeros of the proto3 request mean "not given";
//! defaults and bounds are the pipeline's.

use graspd_grasp::{GraspCounts, Gripper, Ranking};
use graspd_perception::{Aabb, CameraIntrinsics, Cancel, DepthEncoding, PerceptionCounts, Plane};
use graspd_pipeline::{
    ApproachSetting, CustomGripper, Frame, GraspMotion, GraspOut, GraspSettings, GripperChoice,
    MotionSettings, PerceptionSettings, Pipeline, PlanOut, PlanRequest, RankingChoice,
    ReachSettings, TargetSpec,
};
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use tonic::Status;

use super::call::CallPermit;
use super::convert::{count, optional_isometry, pose};
use super::heavy::HeavyPool;
use super::pb;
use super::pb::plan_grasps_request as wire;
use super::status::{ApiError, invalid};
use crate::limits::Limits;

/// A proto3 number: zero is "not given".
fn given<T: PartialEq + Default>(value: T) -> Option<T> {
    (value != T::default()).then_some(value)
}

/// PlanGrasps: the request parsed here, planned on the heavy pool (tens of milliseconds on a
/// full frame, below the light calls' priority), the answer converted back.
pub async fn plan_grasps(
    pipeline: &Pipeline,
    heavy: &HeavyPool,
    limits: &Limits,
    request: pb::PlanGraspsRequest,
    permit: Option<CallPermit>,
) -> Result<pb::PlanGraspsResponse, ApiError> {
    check_size(&request, limits)?;
    let mut request = parse(request)?;
    let pipeline = pipeline.clone();
    let out = heavy
        .run(permit, move |cancel| {
            request.cancel = cancel;
            pipeline.plan(request)
        })
        .await??;
    Ok(response(&out))
}

/// Refuses a cloud or a depth image past the limits before anything is decoded.
fn check_size(request: &pb::PlanGraspsRequest, limits: &Limits) -> Result<(), Status> {
    match &request.input {
        Some(wire::Input::PointCloud(cloud)) => {
            limits
                .cloud_points()
                .check("point_cloud.xyz", cloud.xyz.len() / 12, "points")
        }
        Some(wire::Input::DepthImage(image)) => {
            let pixels = image
                .intrinsics
                .as_ref()
                .map_or(0, |k| k.width as usize * k.height as usize);
            limits
                .image_pixels()
                .check("depth_image.intrinsics", pixels, "pixels")
        }
        None => Ok(()),
    }
}

/// The wire request in domain terms.
fn parse(request: pb::PlanGraspsRequest) -> Result<PlanRequest, Status> {
    let grasp = request.grasp.unwrap_or_default();
    Ok(PlanRequest {
        world_from_camera: optional_isometry(
            "world_from_camera",
            request.world_from_camera.as_ref(),
        )?,
        workspace: request
            .workspace_in_world
            .as_ref()
            .map(|b| aabb("workspace_in_world", b))
            .transpose()?,
        support_plane: request
            .support_plane_in_world
            .as_ref()
            .map(|plane| support_plane("support_plane_in_world", plane))
            .transpose()?,
        target: request.target.map(target).transpose()?,
        gripper: gripper(request.gripper),
        perception: request
            .perception
            .as_ref()
            .map(perception)
            .unwrap_or_default(),
        grasp: GraspSettings {
            num_samples: given(grasp.num_samples),
            friction: given(grasp.friction),
            approach: grasp.approach_in_world.map(|v| ApproachSetting {
                direction: Vector3::new(v.x, v.y, v.z),
                max_angle: given(grasp.max_approach_angle),
            }),
            min_points_in_hand: given(grasp.min_points_in_hand),
            nms_distance: given(grasp.nms_distance),
            nms_angle: given(grasp.nms_angle),
            max_grasps: given(request.max_grasps),
            ranking: ranking(request.ranking)?,
            features: request.return_features,
        },
        motion: motion(request.motion, request.reachability.as_ref()),
        reach: request
            .reachability
            .filter(|r| !r.robot.is_empty())
            .map(reach)
            .transpose()?,
        seed: request.seed,
        grasp_model: given(request.grasp_model),
        cancel: Cancel::default(),
        frame: frame(request.input)?,
    })
}

fn frame(input: Option<wire::Input>) -> Result<Frame, Status> {
    match input {
        None => Err(invalid("input", "missing: set point_cloud or depth_image")),
        Some(wire::Input::PointCloud(cloud)) => Ok(Frame::Cloud {
            xyz: cloud.xyz,
            rgb: cloud.rgb,
        }),
        Some(wire::Input::DepthImage(image)) => {
            let k = image
                .intrinsics
                .ok_or_else(|| invalid("depth_image.intrinsics", "missing"))?;
            let encoding = match pb::DepthEncoding::try_from(image.encoding) {
                Ok(pb::DepthEncoding::Uint16) => Frame::uint16(given(image.depth_scale)),
                Ok(pb::DepthEncoding::Float32) => DepthEncoding::Float32,
                _ => return Err(invalid("depth_image.encoding", "set UINT16 or FLOAT32")),
            };
            Ok(Frame::Depth {
                intrinsics: CameraIntrinsics {
                    width: k.width,
                    height: k.height,
                    fx: k.fx,
                    fy: k.fy,
                    cx: k.cx,
                    cy: k.cy,
                },
                encoding,
                data: image.data,
                rgb: image.rgb,
            })
        }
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

/// A plane with a finite, non-zero normal, normalised.
fn support_plane(field: &str, plane: &pb::Plane) -> Result<Plane, Status> {
    let (normal, d) = (Vector3::new(plane.a, plane.b, plane.c), plane.d);
    if !normal.iter().chain([&d]).all(|c| c.is_finite()) {
        return Err(invalid(field, "not finite"));
    }
    let length = normal.norm();
    if length < 1e-9 {
        return Err(invalid(field, "the normal (a, b, c) is zero"));
    }
    Ok(Plane {
        normal: Unit::new_unchecked((normal / length).cast()),
        d: (d / length) as f32,
    })
}

fn target(target: wire::Target) -> Result<TargetSpec, Status> {
    Ok(match target {
        wire::Target::ObjectId(id) => TargetSpec::Object(id),
        wire::Target::Mask(mask) => TargetSpec::Mask {
            width: mask.width,
            height: mask.height,
            data: mask.data,
        },
        wire::Target::BoxInWorld(b) => TargetSpec::BoxInWorld(aabb("box_in_world", &b)?),
    })
}

fn gripper(gripper: Option<wire::Gripper>) -> GripperChoice {
    match gripper {
        None => GripperChoice::Default,
        Some(wire::Gripper::GripperName(name)) => GripperChoice::Named(name),
        Some(wire::Gripper::GripperGeometry(g)) => GripperChoice::Custom(CustomGripper {
            max_width: g.max_width,
            min_width: g.min_width,
            finger_length: g.finger_length,
            finger_width: g.finger_width,
            finger_thickness: g.finger_thickness,
            palm_depth: g.palm_depth,
            palm_width: g.palm_width,
            palm_length: given(g.palm_length),
            flange_to_tcp: g.flange_to_tcp,
            tcp_to_fingertip: g.tcp_to_fingertip,
        }),
    }
}

fn perception(p: &pb::PerceptionParams) -> PerceptionSettings {
    PerceptionSettings {
        voxel_size: given(p.voxel_size),
        outlier_neighbours: given(p.outlier_neighbours),
        outlier_std_ratio: given(p.outlier_std_ratio),
        plane_distance: given(p.plane_distance),
        cluster_tolerance: given(p.cluster_tolerance),
        min_cluster_points: given(p.min_cluster_points),
        normal_neighbours: given(p.normal_neighbours),
    }
}

fn ranking(value: i32) -> Result<RankingChoice, Status> {
    match pb::Ranking::try_from(value) {
        Ok(pb::Ranking::Auto) => Ok(RankingChoice::Auto),
        Ok(pb::Ranking::Analytic) => Ok(RankingChoice::Analytic),
        Ok(pb::Ranking::Learned) => Ok(RankingChoice::Learned),
        Ok(pb::Ranking::Random) => Ok(RankingChoice::Random),
        Err(_) => Err(invalid("ranking", format!("{value} is not a Ranking"))),
    }
}

/// The motion: `motion` when given, else the distances the reachability message used to carry.
fn motion(motion: Option<pb::GraspMotion>, reach: Option<&pb::Reachability>) -> MotionSettings {
    let (pregrasp, lift) = match (motion, reach) {
        (Some(m), _) => (m.pregrasp_distance, m.lift_distance),
        (None, Some(r)) => (r.pregrasp_distance, r.lift_distance),
        (None, None) => (0.0, 0.0),
    };
    MotionSettings {
        pregrasp_distance: given(pregrasp),
        lift_distance: given(lift),
    }
}

fn reach(r: pb::Reachability) -> Result<ReachSettings, Status> {
    Ok(ReachSettings {
        world_from_base: optional_isometry(
            "reachability.world_from_base",
            r.world_from_base.as_ref(),
        )?,
        waypoints_per_segment: given(r.waypoints_per_segment),
        robot: r.robot,
    })
}

fn vector(p: &Point3<f32>) -> pb::Vector3 {
    pb::Vector3 {
        x: f64::from(p.x),
        y: f64::from(p.y),
        z: f64::from(p.z),
    }
}

/// The answer on the wire.
fn response(out: &PlanOut) -> pb::PlanGraspsResponse {
    let camera_from_world = out.world_from_camera.inverse();
    let table = out.table.map(|t| (t.normal.into_inner(), t.d));
    pb::PlanGraspsResponse {
        grasps: out
            .grasps
            .iter()
            .map(|g| {
                grasp(
                    g,
                    &out.motion,
                    &camera_from_world,
                    &camera_from_world.cast(),
                )
            })
            .collect(),
        timings: out
            .timings
            .iter()
            .map(|(stage, d)| pb::StageTiming {
                stage: (*stage).to_owned(),
                duration_ms: d.as_secs_f64() * 1e3,
            })
            .collect(),
        counts: Some(counts(&out.perception, &out.counts)),
        plane_a: table.map_or(0.0, |(n, _)| f64::from(n.x)),
        plane_b: table.map_or(0.0, |(n, _)| f64::from(n.y)),
        plane_c: table.map_or(0.0, |(n, _)| f64::from(n.z)),
        plane_d: table.map_or(0.0, |(_, d)| f64::from(d)),
        ranking: match out.ranking {
            Ranking::Analytic => pb::Ranking::Analytic,
            Ranking::Learned => pb::Ranking::Learned,
            Ranking::Random => pb::Ranking::Random,
        }
        .into(),
        gripper_name: out.gripper.name.clone(),
        gripper: Some(gripper_geometry(&out.gripper)),
        feature_spec: out.feature_spec.unwrap_or_default().to_owned(),
        grasp_model: out.grasp_model.clone().unwrap_or_default(),
        depth_scale: out.depth_scale.map_or(1.0, |s| f64::from(s.factor)),
        depth_scale_points: out.depth_scale.map_or(0, |s| count(s.support_points)),
    }
}

fn grasp(
    g: &GraspOut,
    motion: &GraspMotion,
    camera_from_world: &Isometry3<f64>,
    camera_from_world_f32: &Isometry3<f32>,
) -> pb::Grasp {
    let q = &g.grasp.quality;
    let c = &g.grasp.candidate;
    let joints = |q: &graspd_kinematics::JointVector| pb::JointPositions {
        positions: q.as_slice().to_vec(),
    };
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
        // Unlabelled contacts keep the wire's "no object" value (u32::MAX).
        object_id: c.object_id.unwrap_or(u32::MAX),
        joints: g
            .reach
            .as_ref()
            .and_then(|r| r.path.get(r.grasp_index).map(joints)),
        path: g.reach.as_ref().map(|r| pb::JointPath {
            waypoints: r.path.iter().map(joints).collect(),
            grasp_index: count(r.grasp_index),
        }),
        pregrasp_tcp_in_world: Some(pose(&g.motion.world_from_pregrasp)),
        approach_distance: motion.pregrasp_distance,
        opening: f64::from(g.opening),
        lift_tcp_in_world: Some(pose(&g.motion.world_from_lift)),
        features: g.grasp.features.clone().unwrap_or_default(),
        lift_distance: motion.lift_distance,
    }
}

fn counts(p: &PerceptionCounts, k: &GraspCounts) -> pb::PlanCounts {
    pb::PlanCounts {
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
        unreachable: k.unreachable,
        suppressed: k.suppressed,
        kept: k.kept,
        workspace_rejected: k.workspace_rejected,
        candidates: k.candidates,
        unseen: k.unseen,
    }
}

fn gripper_geometry(g: &Gripper) -> pb::GripperGeometry {
    pb::GripperGeometry {
        max_width: f64::from(g.max_width),
        min_width: f64::from(g.min_width),
        finger_length: f64::from(g.finger_length),
        finger_width: f64::from(g.finger_width),
        finger_thickness: f64::from(g.finger_thickness),
        palm_depth: f64::from(g.palm_depth),
        palm_width: f64::from(g.palm_width),
        flange_to_tcp: f64::from(g.flange_to_tcp),
        palm_length: f64::from(g.palm_length),
        tcp_to_fingertip: f64::from(g.tcp_to_fingertip),
    }
}

#[cfg(test)]
mod tests {
    use tonic::Code;

    use super::*;

    fn cloud() -> Option<wire::Input> {
        Some(wire::Input::PointCloud(pb::PointCloud {
            xyz: vec![0_u8; 12].into(),
            ..Default::default()
        }))
    }

    #[test]
    fn zeros_of_the_wire_are_not_given() {
        let request = parse(pb::PlanGraspsRequest {
            input: cloud(),
            grasp: Some(pb::GraspParams {
                friction: 0.7,
                ..Default::default()
            }),
            perception: Some(pb::PerceptionParams::default()),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(request.grasp.friction, Some(0.7));
        assert_eq!(request.grasp.num_samples, None);
        assert_eq!(request.grasp.max_grasps, None);
        assert_eq!(request.perception, PerceptionSettings::default());
        assert_eq!(request.motion, MotionSettings::default());
        assert_eq!(request.gripper, GripperChoice::Default);
        assert!(request.world_from_camera.is_none() && request.reach.is_none());
    }

    #[test]
    fn the_motion_comes_from_motion_or_else_from_reachability() {
        let reachability = Some(pb::Reachability {
            robot: "ur5e".into(),
            pregrasp_distance: 0.05,
            ..Default::default()
        });
        let old = parse(pb::PlanGraspsRequest {
            input: cloud(),
            reachability: reachability.clone(),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(old.motion.pregrasp_distance, Some(0.05));
        assert_eq!(old.reach.unwrap().robot, "ur5e");
        let new = parse(pb::PlanGraspsRequest {
            input: cloud(),
            reachability,
            motion: Some(pb::GraspMotion {
                pregrasp_distance: 0.08,
                lift_distance: 0.3,
            }),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(new.motion.pregrasp_distance, Some(0.08));
        assert_eq!(new.motion.lift_distance, Some(0.3));
    }

    #[test]
    fn unparseable_requests_name_the_field() {
        let refused = |request: pb::PlanGraspsRequest| parse(request).unwrap_err();
        let s = refused(pb::PlanGraspsRequest::default());
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().starts_with("input: missing"), "{}", s.message());
        let s = refused(pb::PlanGraspsRequest {
            input: cloud(),
            ranking: 42,
            ..Default::default()
        });
        assert_eq!(s.message(), "ranking: 42 is not a Ranking");
        let s = refused(pb::PlanGraspsRequest {
            input: Some(wire::Input::DepthImage(pb::DepthImage::default())),
            ..Default::default()
        });
        assert_eq!(s.message(), "depth_image.intrinsics: missing");
        let s = refused(pb::PlanGraspsRequest {
            input: cloud(),
            workspace_in_world: Some(pb::Box3 {
                min: Some(pb::Vector3 {
                    x: 1.0,
                    y: 0.0,
                    z: 0.0,
                }),
                max: Some(pb::Vector3::default()),
            }),
            ..Default::default()
        });
        assert_eq!(
            s.message(),
            "workspace_in_world: min must not exceed max on any axis"
        );
    }

    #[test]
    fn the_gripper_goes_back_on_the_wire_as_checked() {
        let hand = Gripper::franka_hand();
        let g = gripper_geometry(&hand);
        assert_eq!(g.max_width, f64::from(hand.max_width));
        assert_eq!(g.flange_to_tcp, f64::from(hand.flange_to_tcp));
        assert_eq!(g.palm_length, f64::from(hand.palm_length));
        let counts = counts(
            &PerceptionCounts::default(),
            &GraspCounts {
                sampled: 5,
                unreachable: 2,
                kept: 1,
                ..GraspCounts::default()
            },
        );
        assert_eq!((counts.sampled, counts.unreachable, counts.kept), (5, 2, 1));
    }
}
