//! SE(3) non-maximum suppression of grasps: a grasp is a duplicate of a better one when its
//! centre is closer than a distance and its rotation closer than an angle (a parallel-jaw grasp
//! equals itself turned half a turn about the approach axis).

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// Suppression thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NmsParams {
    /// Centres closer than this are neighbours (metres; default 0.03).
    pub distance: f32,
    /// Rotations closer than this are neighbours (radians; default 30°).
    pub angle: f32,
}

impl Default for NmsParams {
    fn default() -> Self {
        Self {
            distance: 0.03,
            angle: 30_f32.to_radians(),
        }
    }
}

/// The rotation angle between two grasps, taking the jaw symmetry into account.
pub fn grasp_angle(a: &UnitQuaternion<f32>, b: &UnitQuaternion<f32>) -> f32 {
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI);
    a.angle_to(b).min(a.angle_to(&(b * flip)))
}

/// Indices of the grasps kept, best first, at most `limit`. `poses` must be sorted best first.
pub fn suppress(poses: &[Isometry3<f32>], params: &NmsParams, limit: usize) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for (i, pose) in poses.iter().enumerate() {
        if kept.len() >= limit {
            break;
        }
        let duplicate = kept.iter().filter_map(|&k| poses.get(k)).any(|other| {
            (pose.translation.vector - other.translation.vector).norm() < params.distance
                && grasp_angle(&pose.rotation, &other.rotation) < params.angle
        });
        if !duplicate {
            kept.push(i);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    fn at(x: f32, yaw: f32) -> Isometry3<f32> {
        Isometry3::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        )
    }

    #[test]
    fn near_duplicates_are_suppressed() {
        let poses = [
            at(0.0, 0.0),
            at(0.01, 0.1),
            at(0.05, 0.0),
            at(0.0, 1.2),
            at(0.2, 0.0),
        ];
        assert_eq!(
            suppress(&poses, &NmsParams::default(), 10),
            vec![0, 2, 3, 4]
        );
        assert_eq!(suppress(&poses, &NmsParams::default(), 2), vec![0, 2]);
    }

    #[test]
    fn a_half_turn_about_the_approach_is_the_same_grasp() {
        let a = UnitQuaternion::identity();
        let b = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI - 0.05);
        assert!(grasp_angle(&a, &b) < 0.06);
    }
}
