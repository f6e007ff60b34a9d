//! Conversions between `graspd.v1` messages and domain types. Incoming values are checked here,
//! once, and every refusal names the request field it comes from.

use graspd_kinematics::{Chain, JointKind, JointVector};
use graspd_perception::CameraIntrinsics;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use tonic::Status;

use super::pb;
use super::status::invalid;
use graspd_pipeline::Robot;

/// How far from 1 a quaternion's norm may be.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-6;

/// A pose from the wire: translation and a unit quaternion, both present and finite.
pub fn isometry(field: &str, pose: Option<&pb::Pose>) -> Result<Isometry3<f64>, Status> {
    let pose = pose.ok_or_else(|| invalid(field, "missing"))?;
    let t = pose
        .translation
        .as_ref()
        .ok_or_else(|| invalid(format!("{field}.translation"), "missing"))?;
    let q = pose.rotation.as_ref().ok_or_else(|| {
        invalid(
            format!("{field}.rotation"),
            "missing (a unit quaternion x, y, z, w)",
        )
    })?;
    if ![t.x, t.y, t.z].iter().all(|v| v.is_finite()) {
        return Err(invalid(
            format!("{field}.translation"),
            format!("not finite: ({}, {}, {})", t.x, t.y, t.z),
        ));
    }
    let quaternion = Quaternion::new(q.w, q.x, q.y, q.z);
    let norm = quaternion.norm();
    if !norm.is_finite() {
        return Err(invalid(
            format!("{field}.rotation"),
            format!("not finite: ({}, {}, {}, {})", q.x, q.y, q.z, q.w),
        ));
    }
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(invalid(
            format!("{field}.rotation"),
            format!("quaternion norm is {norm}, not 1 (x, y, z, w must be a unit quaternion)"),
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_unchecked(quaternion / norm),
    ))
}

/// An optional pose: absent means "not given".
pub fn optional_isometry(
    field: &str,
    pose: Option<&pb::Pose>,
) -> Result<Option<Isometry3<f64>>, Status> {
    pose.map(|p| isometry(field, Some(p))).transpose()
}

/// Camera intrinsics on the wire (what a client sends with a depth image).
pub fn camera_intrinsics(k: &CameraIntrinsics) -> pb::CameraIntrinsics {
    pb::CameraIntrinsics {
        width: k.width,
        height: k.height,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
    }
}

/// A domain pose on the wire.
pub fn pose(isometry: &Isometry3<f64>) -> pb::Pose {
    let t = isometry.translation.vector;
    let q = isometry.rotation.coords; // (i, j, k, w)
    pb::Pose {
        translation: Some(pb::Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        }),
        rotation: Some(pb::Quaternion {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        }),
    }
}

/// A joint vector for `chain`: the right length, finite, within the joint limits.
pub fn joints_within_limits(
    field: &str,
    chain: &Chain,
    positions: &[f64],
) -> Result<JointVector, Status> {
    let q = chain
        .joint_vector(positions.to_vec())
        .map_err(|err| invalid(field, err))?;
    chain.check_limits(&q).map_err(|err| invalid(field, err))?;
    Ok(q)
}

/// A tolerance: 0 means the default; otherwise positive and finite.
pub fn tolerance(field: &str, value: f64, default: f64) -> Result<f64, Status> {
    if value == 0.0 {
        Ok(default)
    } else if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(invalid(
            field,
            format!("{value} is not a positive tolerance"),
        ))
    }
}

/// A count on the wire (saturating: a `u32` field).
pub fn count(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// A duration on the wire in whole microseconds (saturating: a `u32` field).
pub fn micros(duration: std::time::Duration) -> u32 {
    u32::try_from(duration.as_micros()).unwrap_or(u32::MAX)
}

/// A robot's description on the wire.
pub fn robot_info(robot: &Robot) -> pb::RobotInfo {
    let chain = &robot.chain;
    pb::RobotInfo {
        name: robot.name.clone(),
        base_link: chain.base_link().to_owned(),
        tip_link: chain.tip_link().to_owned(),
        joints: chain
            .joints()
            .iter()
            .map(|joint| pb::Joint {
                name: joint.name.clone(),
                kind: match joint.kind {
                    JointKind::Revolute => pb::JointKind::Revolute,
                    JointKind::Continuous => pb::JointKind::Continuous,
                    JointKind::Prismatic => pb::JointKind::Prismatic,
                    _ => pb::JointKind::Unspecified,
                }
                .into(),
                lower: joint.limits.lower,
                upper: joint.limits.upper,
                max_velocity: 0.0,
            })
            .collect(),
        analytic_ik: chain.is_ur_like(),
        tip_from_tcp: Some(pose(chain.tip_from_tcp())),
        builtin: robot.builtin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wire(t: [f64; 3], q: [f64; 4]) -> pb::Pose {
        pb::Pose {
            translation: Some(pb::Vector3 {
                x: t[0],
                y: t[1],
                z: t[2],
            }),
            rotation: Some(pb::Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            }),
        }
    }

    #[test]
    fn pose_round_trip() {
        let s = 0.5_f64.sqrt();
        let p = wire([0.1, -0.2, 0.3], [0.0, s, 0.0, s]);
        let iso = isometry("target", Some(&p)).unwrap();
        let back = pose(&iso);
        assert_eq!(back.translation, p.translation);
        let q = back.rotation.unwrap();
        assert!((q.y - s).abs() < 1e-15 && (q.w - s).abs() < 1e-15);
    }

    #[test]
    fn bad_poses_name_the_field() {
        let err = isometry(
            "targets_in_base[2]",
            Some(&wire([0.0; 3], [0.0, 0.0, 0.0, 2.0])),
        )
        .unwrap_err();
        assert_eq!(err.code(), tonic::Code::InvalidArgument);
        assert!(
            err.message()
                .starts_with("targets_in_base[2].rotation: quaternion norm is 2"),
            "{}",
            err.message()
        );
        let err =
            isometry("t", Some(&wire([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]))).unwrap_err();
        assert!(
            err.message().starts_with("t.translation: not finite"),
            "{}",
            err.message()
        );
        let err = isometry("t", Some(&wire([0.0; 3], [f64::NAN, 0.0, 0.0, 1.0]))).unwrap_err();
        assert!(
            err.message().starts_with("t.rotation: not finite"),
            "{}",
            err.message()
        );
        let err = isometry("t", None).unwrap_err();
        assert_eq!(err.message(), "t: missing");
        let missing_rotation = pb::Pose {
            translation: Some(pb::Vector3::default()),
            rotation: None,
        };
        assert!(
            isometry("t", Some(&missing_rotation))
                .unwrap_err()
                .message()
                .starts_with("t.rotation: missing")
        );
    }

    #[test]
    fn tolerances() {
        assert_eq!(tolerance("x", 0.0, 1e-6).unwrap(), 1e-6);
        assert_eq!(tolerance("x", 1e-3, 1e-6).unwrap(), 1e-3);
        assert!(tolerance("x", -1.0, 1e-6).is_err());
        assert!(tolerance("x", f64::NAN, 1e-6).is_err());
    }
}
