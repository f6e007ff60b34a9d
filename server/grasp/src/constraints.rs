//! What a caller may ask of the grasps returned: an approach within a cone about a direction,
//! and a grasp centre inside a workspace box. The sampler applies both to every hand frame; a
//! frame outside them is counted as refused, never planned on.

use graspd_geometry::Aabb;
use nalgebra::{Point3, Unit, Vector3};

/// A cone of allowed approach directions: a grasp's approach (its x axis, palm → object, world
/// frame) must lie within `max_angle` of `direction`.
///
/// ```
/// use graspd_grasp::ApproachCone;
/// use nalgebra::Vector3;
/// let from_above = ApproachCone { direction: -Vector3::z_axis(), max_angle: 0.5 };
/// assert!(from_above.admits(&-Vector3::z()));
/// assert!(!from_above.admits(&Vector3::x()));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachCone {
    /// The cone's axis, world frame.
    pub direction: Unit<Vector3<f32>>,
    /// Half-angle of the cone, radians; an approach exactly at this angle is allowed.
    pub max_angle: f32,
}

impl ApproachCone {
    /// Whether the unit `approach` lies inside or on the cone.
    #[must_use]
    pub fn admits(&self, approach: &Vector3<f32>) -> bool {
        approach.dot(self.direction.as_ref()) >= self.max_angle.cos()
    }
}

/// Constraints on the grasps returned; the default constrains nothing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Constraints {
    /// Approaches allowed (world frame); `None`: any.
    pub approach: Option<ApproachCone>,
    /// The box grasp centres must lie inside or on (world frame); `None`: anywhere.
    pub workspace: Option<Aabb>,
}

impl Constraints {
    /// Whether the unit approach `x` satisfies the approach constraint.
    pub(crate) fn approach_ok(&self, x: &Vector3<f32>) -> bool {
        self.approach.is_none_or(|cone| cone.admits(x))
    }

    /// Whether a grasp centred at `p` satisfies the workspace constraint.
    pub(crate) fn workspace_ok(&self, p: &Point3<f32>) -> bool {
        self.workspace.is_none_or(|workspace| workspace.contains(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_constraints_are_inclusive_and_refuse_nan() {
        let constraints = Constraints {
            approach: Some(ApproachCone {
                direction: Vector3::x_axis(),
                max_angle: std::f32::consts::FRAC_PI_2,
            }),
            workspace: Some(Aabb {
                min: Point3::new(0.0, 0.0, 0.0),
                max: Point3::new(1.0, 1.0, 1.0),
            }),
        };
        // cos(π/2) in f32 is just below 0: a perpendicular approach is inside.
        assert!(constraints.approach_ok(&Vector3::y()));
        assert!(!constraints.approach_ok(&-Vector3::x()));
        assert!(!constraints.approach_ok(&Vector3::new(f32::NAN, 0.0, 0.0)));
        assert!(constraints.workspace_ok(&Point3::new(0.0, 1.0, 0.5)));
        assert!(!constraints.workspace_ok(&Point3::new(0.0, 1.0 + 1e-6, 0.5)));
        assert!(!constraints.workspace_ok(&Point3::new(f32::NAN, 0.5, 0.5)));
        let none = Constraints::default();
        assert!(none.approach_ok(&-Vector3::x()));
        assert!(none.workspace_ok(&Point3::new(f32::NAN, 0.0, 0.0)));
    }
}
