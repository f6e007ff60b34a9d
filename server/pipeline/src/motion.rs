//! How the hand comes in to a grasp and leaves with the object: the pre-grasp stand-off back
//! along the approach, the lift along world +z, and the TCP poses they give. A plan carries
//! them with every grasp so that no client has to know them.

use nalgebra::{Isometry3, Translation3, Vector3};

/// The motion around every grasp of a call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspMotion {
    /// Stand-off of the pre-grasp back along the approach, metres.
    pub pregrasp_distance: f64,
    /// Lift along world +z after closing, metres.
    pub lift_distance: f64,
}

impl Default for GraspMotion {
    /// 10 cm in along the approach, 20 cm up (the evaluation protocol's motion).
    fn default() -> Self {
        Self {
            pregrasp_distance: 0.10,
            lift_distance: 0.20,
        }
    }
}

/// The TCP poses of one grasp's motion, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionPoses {
    /// Where the hand waits, open, before moving in along the approach.
    pub world_from_pregrasp: Isometry3<f64>,
    /// Where the hand closes.
    pub world_from_grasp: Isometry3<f64>,
    /// Where the hand holds the object after lifting it.
    pub world_from_lift: Isometry3<f64>,
}

impl GraspMotion {
    /// The motion's TCP poses for a grasp at `world_from_tcp` (tool z = the approach).
    #[must_use]
    pub fn poses(&self, world_from_tcp: &Isometry3<f64>) -> MotionPoses {
        let approach = world_from_tcp.rotation * Vector3::z();
        MotionPoses {
            world_from_pregrasp: translated(world_from_tcp, &(-approach * self.pregrasp_distance)),
            world_from_grasp: *world_from_tcp,
            world_from_lift: translated(world_from_tcp, &(Vector3::z() * self.lift_distance)),
        }
    }
}

/// `pose` moved by `by`, orientation kept.
pub(crate) fn translated(pose: &Isometry3<f64>, by: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + by),
        pose.rotation,
    )
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;

    use super::*;

    #[test]
    fn the_hand_comes_in_along_its_approach_and_lifts_straight_up() {
        // A TCP approaching along world −z (tool z down), 0.3 m above the table.
        let tcp = Isometry3::from_parts(
            Translation3::new(0.1, 0.2, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let poses = GraspMotion::default().poses(&tcp);
        let pre = poses.world_from_pregrasp.translation.vector;
        let lift = poses.world_from_lift.translation.vector;
        assert!(
            (pre - Vector3::new(0.1, 0.2, 0.4)).norm() < 1e-12,
            "{pre:?}"
        );
        assert!(
            (lift - Vector3::new(0.1, 0.2, 0.5)).norm() < 1e-12,
            "{lift:?}"
        );
        assert_eq!(poses.world_from_pregrasp.rotation, tcp.rotation);
        assert_eq!(poses.world_from_grasp, tcp);
    }
}
