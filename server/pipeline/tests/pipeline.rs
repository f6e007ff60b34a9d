//! The pipeline around the planner: the observer sees each call and changes nothing, settings
//! are refused by field before any work, reachability keeps only grasps with a smooth path, and
//! a known support plane undoes a frame's depth-scale bias.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

mod common;

use std::sync::{Arc, Mutex};

use graspd_perception::Plane;
use graspd_pipeline::{
    Frame, GraspSettings, Observer, PlanRecord, PlanningError, ReachSettings, RobotError,
};
use nalgebra::{Isometry3, Point3, Vector3};

/// Remembers what each record held.
#[derive(Default)]
struct Recorder {
    seen: Mutex<Vec<(usize, usize, usize)>>,
}

impl Observer for Recorder {
    fn is_on(&self) -> bool {
        true
    }

    fn observe(&self, record: &PlanRecord<'_>) {
        self.seen.lock().unwrap().push((
            record.input_in_world.len(),
            record.scored.len(),
            record.out.grasps.len(),
        ));
    }
}

fn frame() -> common::Rendered {
    common::frame_of(vec![common::resting_box(0.02, 0.03, 0.025)], 0.4)
}

#[test]
fn an_observer_sees_each_call_and_changes_nothing() {
    let plain = common::pipeline().plan(common::request(frame())).unwrap();
    let recorder = Arc::new(Recorder::default());
    let observed = common::observed(Arc::clone(&recorder) as _)
        .plan(common::request(frame()))
        .unwrap();
    let poses = |out: &graspd_pipeline::PlanOut| {
        out.grasps
            .iter()
            .map(|g| (g.world_from_tcp, g.grasp.rank))
            .collect::<Vec<_>>()
    };
    assert_eq!(poses(&plain), poses(&observed));
    assert_eq!(plain.counts, observed.counts);
    let seen = recorder.seen.lock().unwrap();
    assert_eq!(seen.len(), 1);
    let (input, scored, grasps) = seen[0];
    assert_eq!(input, observed.perception.input_points);
    assert_eq!(scored, observed.counts.candidates as usize);
    assert_eq!(grasps, observed.grasps.len());
}

/// The table of the rendered frames: world z = 0, normal up.
fn table() -> Plane {
    Plane::from_point_normal(&Point3::origin(), Vector3::z_axis())
}

/// The frame with every depth `factor` times the truth (a camera with a depth-scale bias).
fn biased(factor: f64) -> common::Rendered {
    let mut rendered = frame();
    if let Frame::Depth { encoding, .. } = &mut rendered.frame {
        *encoding = Frame::uint16(Some(0.001 * factor));
    }
    rendered
}

#[test]
fn a_known_support_plane_undoes_the_depth_scale_bias() {
    let truth = common::pipeline().plan(common::request(frame())).unwrap();
    let best = |out: &graspd_pipeline::PlanOut| out.grasps[0].world_from_tcp.translation.vector;
    for factor in [0.97, 1.03] {
        let uncorrected = common::pipeline()
            .plan(common::request(biased(factor)))
            .unwrap();
        let table_height = |out: &graspd_pipeline::PlanOut| -out.table.unwrap().d;
        // Uncorrected, the table is found centimetres off.
        assert!(table_height(&uncorrected).abs() > 0.01, "{factor}");
        let mut request = common::request(biased(factor));
        request.support_plane = Some(table());
        let corrected = common::pipeline().plan(request).unwrap();
        let scale = corrected.depth_scale.expect("the table is in view");
        assert!(
            (f64::from(scale.factor) - factor).abs() < 0.002,
            "{factor}: {scale:?}"
        );
        assert!(scale.support_points > 10_000, "{scale:?}");
        assert!(table_height(&corrected).abs() < 0.002, "{factor}");
        assert!(
            corrected
                .timings
                .iter()
                .any(|(stage, _)| *stage == "depth_scale")
        );
        // The best grasp is where the unbiased frame puts it.
        assert!((best(&corrected) - best(&truth)).norm() < 0.005, "{factor}");
    }
    // Without bias the factor is 1, and the plan is the plain one's.
    let mut request = common::request(frame());
    request.support_plane = Some(table());
    let unbiased = common::pipeline().plan(request).unwrap();
    assert!((unbiased.depth_scale.unwrap().factor - 1.0).abs() < 0.001);
    assert!((best(&unbiased) - best(&truth)).norm() < 0.002);
}

#[test]
fn a_support_plane_facing_away_from_the_camera_is_refused() {
    let mut request = common::request(frame());
    request.support_plane = Some(table().flipped());
    let err = common::pipeline().plan(request).unwrap_err();
    assert!(matches!(
        err,
        PlanningError::Setting {
            field: "support_plane_in_world",
            ..
        }
    ));
    assert!(err.to_string().contains("must be above the plane"), "{err}");
}

#[test]
fn settings_out_of_bounds_are_refused_by_field() {
    let mut request = common::request(frame());
    request.grasp = GraspSettings {
        friction: Some(3.0),
        ..GraspSettings::default()
    };
    let err = common::pipeline().plan(request).unwrap_err();
    assert!(matches!(
        err,
        PlanningError::Setting {
            field: "grasp.friction",
            ..
        }
    ));
    let mut request = common::request(frame());
    request.reach = Some(ReachSettings {
        robot: "no-such-arm".into(),
        ..ReachSettings::default()
    });
    let err = common::pipeline().plan(request).unwrap_err();
    assert!(matches!(
        err,
        PlanningError::Robot(RobotError::Unknown { .. })
    ));
    assert!(
        err.to_string()
            .starts_with("reachability.robot: robot `no-such-arm`")
    );
}

#[test]
fn reachability_keeps_grasps_with_smooth_paths_only() {
    let mut request = common::request(frame());
    // A UR5e standing 0.45 m in front of the box.
    request.reach = Some(ReachSettings {
        robot: "ur5e".into(),
        world_from_base: Some(Isometry3::translation(0.0, -0.45, 0.0)),
        waypoints_per_segment: Some(4),
    });
    let out = common::pipeline().plan(request).unwrap();
    assert!(!out.grasps.is_empty(), "{:?}", out.counts);
    assert_eq!(out.counts.kept as usize, out.grasps.len());
    assert!(
        out.timings
            .iter()
            .any(|(stage, _)| *stage == "reachability")
    );
    let ur5e = common::robots().get("ur5e").unwrap();
    for g in &out.grasps {
        let reach = g
            .reach
            .as_ref()
            .expect("a reachable grasp carries its path");
        assert_eq!(reach.path.len(), 9);
        assert_eq!(reach.grasp_index, 4);
        for pair in reach.path.windows(2) {
            let step = pair[0]
                .as_slice()
                .iter()
                .zip(pair[1].as_slice())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(step <= graspd_pipeline::reach::MAX_JOINT_STEP);
        }
        // The grasp configuration puts the TCP (on the flange, the gripper's offset) at the
        // returned pose.
        let chain = ur5e
            .chain
            .clone()
            .with_tip_from_tcp(Isometry3::translation(
                0.0,
                0.0,
                f64::from(out.gripper.flange_to_tcp),
            ))
            .unwrap();
        let at = chain.fk(&reach.path[reach.grasp_index]);
        let error = (at.translation.vector - reach.base_from_tcp.translation.vector).norm();
        assert!(error < 1e-3, "TCP {error} m from its target");
        // The path starts at the pre-grasp the answer reports, 10 cm back along the approach.
        let base_from_world = Isometry3::translation(0.0, 0.45, 0.0);
        let pre = chain.fk(&reach.path[0]);
        let reported = base_from_world * g.motion.world_from_pregrasp;
        let error = (pre.translation.vector - reported.translation.vector).norm();
        assert!(error < 1e-3, "pre-grasp {error} m from the reported one");
        let back =
            g.world_from_tcp.translation.vector - g.motion.world_from_pregrasp.translation.vector;
        let approach = g.world_from_tcp.rotation * Vector3::z();
        assert!((back - approach * 0.10).norm() < 1e-9);
        // Lifting is straight up in the world.
        let lift = chain.fk(reach.path.last().unwrap());
        let up = lift.translation.vector - at.translation.vector;
        assert!((up.normalize() - Vector3::z()).norm() < 1e-2, "{up:?}");
    }
}

#[test]
fn a_cancelled_call_stops_and_says_so() {
    use graspd_perception::Cancel;
    // Cancelled before it starts: refused after decoding, nothing planned.
    let (cancel, flag) = Cancel::new();
    flag.store(true, std::sync::atomic::Ordering::Relaxed);
    let mut request = common::request(frame());
    request.cancel = cancel;
    let err = common::pipeline().plan(request).unwrap_err();
    assert!(matches!(err, PlanningError::Cancelled), "{err}");
    // Cancelled while it runs: the call ends with Cancelled, not with grasps.
    let (cancel, flag) = Cancel::new();
    let mut request = common::request(frame());
    request.cancel = cancel;
    request.grasp.num_samples = Some(20_000);
    let canceller = std::thread::Builder::new()
        .name("canceller".into())
        .spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(5));
            flag.store(true, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap();
    let outcome = common::pipeline().plan(request);
    canceller.join().unwrap();
    assert!(
        matches!(outcome, Err(PlanningError::Cancelled)),
        "{outcome:?}"
    );
    // A token never cancelled changes nothing.
    let (cancel, _flag) = Cancel::new();
    let mut request = common::request(frame());
    request.cancel = cancel;
    let with_token = common::pipeline().plan(request).unwrap();
    let plain = common::pipeline().plan(common::request(frame())).unwrap();
    assert_eq!(with_token.grasps.len(), plain.grasps.len());
    assert_eq!(with_token.counts, plain.counts);
}
