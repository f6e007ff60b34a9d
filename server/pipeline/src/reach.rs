//! Reachability of planned grasps: the arm's TCP moves along the grasp's motion, pre-grasp →
//! grasp → lift, in straight segments, and a grasp is kept only when IK solves every waypoint with no joint jumping more
//! than [`MAX_JOINT_STEP`] between neighbours (no branch flips on the way in or out).

use std::sync::Arc;
use std::time::Duration;

use graspd_grasp::Gripper;
use graspd_kinematics::{Chain, IkMode, IkRequest, JointVector, SolutionSet, Tolerance};
use nalgebra::Isometry3;

use crate::motion::MotionPoses;
use crate::robots::Robot;

/// Largest joint step allowed between consecutive waypoints, radians.
pub const MAX_JOINT_STEP: f64 = 0.35;

/// How close a waypoint's TCP must come to its target: 0.1 mm and 1 mrad (a path, not a
/// calibration: tighter costs iterations and buys nothing a controller can use).
pub const WAYPOINT_TOLERANCE: Tolerance = Tolerance {
    position_m: 1e-4,
    orientation_rad: 1e-3,
};

/// Time for IK of the path's first waypoint, from no seed.
pub const FIRST_WAYPOINT_BUDGET: Duration = Duration::from_millis(5);

/// Time for IK of each later waypoint, seeded by the one before.
pub const NEXT_WAYPOINT_BUDGET: Duration = Duration::from_millis(2);

/// Waypoints per straight segment of a path when the request does not say.
pub const DEFAULT_WAYPOINTS: usize = 10;

/// The reachability part of a request.
#[derive(Debug, Clone)]
pub struct Reach {
    /// The robot.
    pub robot: Arc<Robot>,
    /// Its base in the world.
    pub world_from_base: Isometry3<f64>,
    /// Waypoints per straight segment.
    pub waypoints_per_segment: usize,
}

/// The reachability answer for one grasp.
#[derive(Debug, Clone)]
pub struct ReachOut {
    /// The TCP target in the base frame.
    pub base_from_tcp: Isometry3<f64>,
    /// Pre-grasp … grasp … lift configurations.
    pub path: Vec<JointVector>,
    /// Index of the grasp configuration in `path`.
    pub grasp_index: usize,
}

impl Reach {
    /// The robot's chain with the gripper's TCP on its flange (`None`: the offset is unusable).
    #[must_use]
    pub fn tcp_chain(&self, gripper: &Gripper) -> Option<Chain> {
        self.robot
            .chain
            .clone()
            .with_tip_from_tcp(Isometry3::translation(
                0.0,
                0.0,
                f64::from(gripper.flange_to_tcp),
            ))
            .ok()
    }

    /// The joint path along a grasp's motion; `None` when a waypoint has no solution or the
    /// path would jump.
    #[must_use]
    pub fn path(&self, chain: &Chain, motion: &MotionPoses) -> Option<ReachOut> {
        let base_from_world = self.world_from_base.inverse();
        let base_from_tcp = base_from_world * motion.world_from_grasp;
        let (targets, grasp_index) = self.waypoints(
            &(base_from_world * motion.world_from_pregrasp),
            &base_from_tcp,
            &(base_from_world * motion.world_from_lift),
        );
        let mut path: Vec<JointVector> = Vec::with_capacity(targets.len());
        for target in &targets {
            let joints = solve_waypoint(chain, target, path.last())?;
            if path.last().is_some_and(|previous| jumps(previous, &joints)) {
                return None;
            }
            path.push(joints);
        }
        Some(ReachOut {
            base_from_tcp,
            path,
            grasp_index,
        })
    }

    /// The TCP targets in the base frame, pre-grasp first, and the grasp's index among them.
    fn waypoints(
        &self,
        pre: &Isometry3<f64>,
        grasp: &Isometry3<f64>,
        lift: &Isometry3<f64>,
    ) -> (Vec<Isometry3<f64>>, usize) {
        let n = self.waypoints_per_segment.max(1);
        let mut targets = Vec::with_capacity(2 * n + 1);
        targets.push(*pre);
        targets.extend((1..=n).map(|i| pre.lerp_slerp(grasp, i as f64 / n as f64)));
        let grasp_index = targets.len() - 1;
        targets.extend((1..=n).map(|i| grasp.lerp_slerp(lift, i as f64 / n as f64)));
        (targets, grasp_index)
    }
}

/// The best IK solution of one waypoint, seeded by the previous configuration.
fn solve_waypoint(
    chain: &Chain,
    target: &Isometry3<f64>,
    previous: Option<&JointVector>,
) -> Option<JointVector> {
    let request = IkRequest {
        mode: IkMode::Auto,
        solutions: SolutionSet::Best,
        tolerance: WAYPOINT_TOLERANCE,
        time_budget: if previous.is_none() {
            FIRST_WAYPOINT_BUDGET
        } else {
            NEXT_WAYPOINT_BUDGET
        },
        seed: previous.cloned(),
        rng_seed: 0,
    };
    graspd_kinematics::solve(chain, target, &request)
        .ok()?
        .solutions
        .into_iter()
        .next()
        .map(|solution| solution.joints)
}

/// Whether any joint moves more than [`MAX_JOINT_STEP`] from `a` to `b`.
fn jumps(a: &JointVector, b: &JointVector) -> bool {
    let step = a
        .as_slice()
        .iter()
        .zip(b.as_slice())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    step > MAX_JOINT_STEP
}
