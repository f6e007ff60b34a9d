//! The settings of a PlanGrasps call as the request gives them (`None`: not given), their
//! domain defaults and their bounds. Resolving a setting either gives the domain parameters or
//! a [`PlanningError::Setting`] naming the request field and the problem.

use std::f64::consts::PI;
use std::sync::Arc;

use graspd_grasp::{
    ApproachCone, Constraints, Gripper, NmsParams, PlanParams, Ranking, SamplerParams,
};
use graspd_perception::{Aabb, PerceptionParams};
use nalgebra::{Isometry3, Unit, Vector3};

use crate::error::PlanningError;
use crate::motion::GraspMotion;
use crate::reach::{DEFAULT_WAYPOINTS, Reach};
use crate::robots::RobotRegistry;

/// Most grasps a call may ask for.
pub const MAX_GRASPS: u32 = 100;
/// Grasps returned when the request does not say.
pub const DEFAULT_GRASPS: u32 = 10;
/// Most candidates a call may sample.
pub const MAX_SAMPLES: u32 = 20_000;
/// Highest friction coefficient a request may assume.
pub const MAX_FRICTION: f64 = 2.0;
/// Half-angle of the approach cone when the request gives a direction but no angle, radians.
pub const DEFAULT_APPROACH_ANGLE: f64 = 30.0 * PI / 180.0;
/// Most waypoints per straight segment of a reach path (more are clamped to this).
pub const MAX_WAYPOINTS: u32 = 100;

/// A given value, checked: finite and positive.
fn positive(field: &'static str, value: Option<f64>) -> Result<Option<f64>, PlanningError> {
    match value {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(PlanningError::setting(
            field,
            format!("{v} is not a positive number"),
        )),
        other => Ok(other),
    }
}

/// A given count as a `usize`, or the default.
fn count_or(value: Option<u32>, default: usize) -> usize {
    value.map_or(default, |v| v as usize)
}

/// Which order the request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RankingChoice {
    /// Learned when a grasp-quality model is loaded, else analytic.
    #[default]
    Auto,
    /// Force closure, ε and the pose terms.
    Analytic,
    /// The grasp-quality model.
    Learned,
    /// A seeded random order of the collision-free candidates (the baseline).
    Random,
}

impl RankingChoice {
    /// The ranking that serves this choice.
    ///
    /// # Errors
    /// [`PlanningError::NoModel`] when learned is asked for and no model is loaded.
    pub fn resolve(self, has_model: bool) -> Result<Ranking, PlanningError> {
        match self {
            Self::Auto if has_model => Ok(Ranking::Learned),
            Self::Auto | Self::Analytic => Ok(Ranking::Analytic),
            Self::Learned if has_model => Ok(Ranking::Learned),
            Self::Learned => Err(PlanningError::NoModel),
            Self::Random => Ok(Ranking::Random),
        }
    }
}

/// The gripper a request asks for.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum GripperChoice {
    /// The Franka Hand.
    #[default]
    Default,
    /// A built-in by name.
    Named(String),
    /// A geometry of the caller's.
    Custom(CustomGripper),
}

/// A gripper geometry as a request gives it, metres; `palm_length` `None`: the opening plus
/// both fingers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[allow(missing_docs)] // The fields are `Gripper`'s, documented there.
pub struct CustomGripper {
    pub max_width: f64,
    pub min_width: f64,
    pub finger_length: f64,
    pub finger_width: f64,
    pub finger_thickness: f64,
    pub palm_depth: f64,
    pub palm_width: f64,
    pub palm_length: Option<f64>,
    pub flange_to_tcp: f64,
    pub tcp_to_fingertip: f64,
}

impl GripperChoice {
    /// The gripper, checked.
    ///
    /// # Errors
    /// `gripper_name` for an unknown built-in; the gripper's own error for a custom geometry
    /// it cannot use.
    pub fn resolve(&self) -> Result<Gripper, PlanningError> {
        let gripper = match self {
            Self::Default => Gripper::franka_hand(),
            Self::Named(name) => Gripper::builtin(name).ok_or_else(|| {
                PlanningError::setting(
                    "gripper_name",
                    format!(
                        "unknown gripper `{name}`; built-in: {}",
                        Gripper::BUILTIN_NAMES.join(", ")
                    ),
                )
            })?,
            Self::Custom(g) => Gripper {
                name: "custom".to_owned(),
                max_width: g.max_width as f32,
                min_width: g.min_width as f32,
                finger_length: g.finger_length as f32,
                finger_width: g.finger_width as f32,
                finger_thickness: g.finger_thickness as f32,
                palm_depth: g.palm_depth as f32,
                palm_width: g.palm_width as f32,
                palm_length: g
                    .palm_length
                    .unwrap_or(g.max_width + 2.0 * g.finger_thickness)
                    as f32,
                flange_to_tcp: g.flange_to_tcp as f32,
                tcp_to_fingertip: g.tcp_to_fingertip as f32,
            },
        };
        gripper
            .validate()
            .map_err(|err| PlanningError::Plan(err.into()))?;
        Ok(gripper)
    }
}

/// Perception tuning as given; `None`: the default of [`PerceptionParams`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[allow(missing_docs)] // The fields are `PerceptionParams`'s, documented there.
pub struct PerceptionSettings {
    pub voxel_size: Option<f64>,
    pub outlier_neighbours: Option<u32>,
    pub outlier_std_ratio: Option<f64>,
    pub plane_distance: Option<f64>,
    pub cluster_tolerance: Option<f64>,
    pub min_cluster_points: Option<u32>,
    pub normal_neighbours: Option<u32>,
}

impl PerceptionSettings {
    /// The perception parameters, seeded.
    ///
    /// # Errors
    /// The first field out of bounds, named `perception.…`.
    pub fn resolve(&self, seed: u64) -> Result<PerceptionParams, PlanningError> {
        let defaults = PerceptionParams::default();
        let length = |field, value, default: f32| {
            positive(field, value).map(|v| v.map_or(default, |v| v as f32))
        };
        let params = PerceptionParams {
            voxel_size: length(
                "perception.voxel_size",
                self.voxel_size,
                defaults.voxel_size,
            )?,
            outlier_neighbours: count_or(self.outlier_neighbours, defaults.outlier_neighbours),
            outlier_std_ratio: length(
                "perception.outlier_std_ratio",
                self.outlier_std_ratio,
                defaults.outlier_std_ratio,
            )?,
            plane_distance: length(
                "perception.plane_distance",
                self.plane_distance,
                defaults.plane_distance,
            )?,
            cluster_tolerance: length(
                "perception.cluster_tolerance",
                self.cluster_tolerance,
                defaults.cluster_tolerance,
            )?,
            min_cluster_points: count_or(self.min_cluster_points, defaults.min_cluster_points),
            normal_neighbours: count_or(self.normal_neighbours, defaults.normal_neighbours),
            seed,
            ..defaults
        };
        params.validate()?;
        Ok(params)
    }
}

/// An approach direction with an optional cone half-angle, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachSetting {
    /// The direction (any length but zero).
    pub direction: Vector3<f64>,
    /// The half-angle, radians (`None`: [`DEFAULT_APPROACH_ANGLE`]).
    pub max_angle: Option<f64>,
}

impl ApproachSetting {
    /// The cone, checked.
    ///
    /// # Errors
    /// `grasp.approach_in_world` for a zero or non-finite direction, `grasp.max_approach_angle`
    /// for an angle that is not in (0, π].
    pub fn resolve(&self) -> Result<ApproachCone, PlanningError> {
        let direction = self.direction.try_normalize(1e-9).ok_or_else(|| {
            PlanningError::setting(
                "grasp.approach_in_world",
                "must be a non-zero, finite direction",
            )
        })?;
        let angle =
            positive("grasp.max_approach_angle", self.max_angle)?.unwrap_or(DEFAULT_APPROACH_ANGLE);
        if angle > PI {
            return Err(PlanningError::setting(
                "grasp.max_approach_angle",
                format!("{angle} rad is more than π"),
            ));
        }
        Ok(ApproachCone {
            direction: Unit::new_unchecked(direction.cast::<f32>()),
            max_angle: angle as f32,
        })
    }
}

/// Sampling, constraints, suppression, count and order as given.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[allow(missing_docs)] // Each field is the request's of the same name.
pub struct GraspSettings {
    pub num_samples: Option<u32>,
    pub friction: Option<f64>,
    pub approach: Option<ApproachSetting>,
    pub min_points_in_hand: Option<u32>,
    pub nms_distance: Option<f64>,
    pub nms_angle: Option<f64>,
    pub max_grasps: Option<u32>,
    pub ranking: RankingChoice,
    /// Whether each grasp carries its grasp-quality features (`return_features`).
    pub features: bool,
}

impl GraspSettings {
    /// The planner's parameters for grasps inside `workspace`, sampling from `seed`.
    ///
    /// # Errors
    /// The first field out of bounds (`grasp.…`, `max_grasps`), or [`PlanningError::NoModel`].
    pub fn resolve(
        &self,
        workspace: Option<Aabb>,
        seed: u64,
        has_model: bool,
    ) -> Result<PlanParams, PlanningError> {
        let defaults = SamplerParams::default();
        if let Some(n) = self.num_samples.filter(|&n| n > MAX_SAMPLES) {
            return Err(PlanningError::setting(
                "grasp.num_samples",
                format!("{n} is more than the {MAX_SAMPLES} allowed"),
            ));
        }
        let friction =
            positive("grasp.friction", self.friction)?.unwrap_or(f64::from(defaults.friction));
        if friction > MAX_FRICTION {
            return Err(PlanningError::setting(
                "grasp.friction",
                format!("{friction} is above {MAX_FRICTION}"),
            ));
        }
        let approach = self.approach.map(|a| a.resolve()).transpose()?;
        let ranking = self.ranking.resolve(has_model)?;
        if let Some(n) = self.max_grasps.filter(|&n| n > MAX_GRASPS) {
            return Err(PlanningError::setting(
                "max_grasps",
                format!("{n} is more than the {MAX_GRASPS} allowed"),
            ));
        }
        let nms = NmsParams::default();
        let angle = |field, value, default: f32| {
            positive(field, value).map(|v| v.map_or(default, |v| v as f32))
        };
        Ok(PlanParams {
            sampler: SamplerParams {
                num_samples: count_or(self.num_samples, defaults.num_samples),
                friction: friction as f32,
                min_points_in_hand: self
                    .min_points_in_hand
                    .unwrap_or(defaults.min_points_in_hand),
                seed,
                ..defaults
            },
            constraints: Constraints {
                approach,
                workspace,
            },
            nms: NmsParams {
                distance: angle("grasp.nms_distance", self.nms_distance, nms.distance)?,
                angle: angle("grasp.nms_angle", self.nms_angle, nms.angle)?,
            },
            max_grasps: self.max_grasps.unwrap_or(DEFAULT_GRASPS) as usize,
            ranking,
            features: self.features,
            ..PlanParams::default()
        })
    }
}

/// The motion around each grasp as given; `None`: the default of [`GraspMotion`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionSettings {
    /// Stand-off of the pre-grasp back along the approach, metres.
    pub pregrasp_distance: Option<f64>,
    /// Lift along world +z, metres.
    pub lift_distance: Option<f64>,
}

impl MotionSettings {
    /// The motion, checked.
    ///
    /// # Errors
    /// `motion.…` for a distance that is not positive.
    pub fn resolve(&self) -> Result<GraspMotion, PlanningError> {
        let defaults = GraspMotion::default();
        Ok(GraspMotion {
            pregrasp_distance: positive("motion.pregrasp_distance", self.pregrasp_distance)?
                .unwrap_or(defaults.pregrasp_distance),
            lift_distance: positive("motion.lift_distance", self.lift_distance)?
                .unwrap_or(defaults.lift_distance),
        })
    }
}

/// Reachability as given: the robot by name, its base in the world, and the path's resolution.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReachSettings {
    /// The robot's name (see ListRobots).
    pub robot: String,
    /// The base in the world (`None`: the world frame).
    pub world_from_base: Option<Isometry3<f64>>,
    /// Waypoints per straight segment (clamped to [`MAX_WAYPOINTS`]).
    pub waypoints_per_segment: Option<u32>,
}

impl ReachSettings {
    /// The reachability check, with the robot looked up.
    ///
    /// # Errors
    /// [`PlanningError::Robot`] for a robot not known.
    pub fn resolve(&self, robots: &RobotRegistry) -> Result<Reach, PlanningError> {
        let robot: Arc<_> = robots.lookup(&self.robot)?;
        Ok(Reach {
            robot,
            world_from_base: self.world_from_base.unwrap_or_else(Isometry3::identity),
            waypoints_per_segment: self
                .waypoints_per_segment
                .map_or(DEFAULT_WAYPOINTS, |n| n.min(MAX_WAYPOINTS) as usize),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_fill_what_is_not_given() {
        let params = GraspSettings::default().resolve(None, 0, false).unwrap();
        assert_eq!(params.max_grasps, DEFAULT_GRASPS as usize);
        assert_eq!(params.sampler, SamplerParams::default());
        assert_eq!(params.nms, NmsParams::default());
        assert_eq!(params.ranking, Ranking::Analytic);
        assert_eq!(
            PerceptionSettings::default().resolve(4).unwrap(),
            PerceptionParams {
                seed: 4,
                ..PerceptionParams::default()
            }
        );
        let cone = ApproachSetting {
            direction: Vector3::new(0.0, 0.0, -2.0),
            max_angle: None,
        }
        .resolve()
        .unwrap();
        assert_eq!(cone.direction.into_inner(), Vector3::new(0.0, 0.0, -1.0));
        assert!((f64::from(cone.max_angle) - 30f64.to_radians()).abs() < 1e-7);
    }

    #[test]
    fn out_of_bounds_settings_name_their_field() {
        let refused =
            |settings: GraspSettings| settings.resolve(None, 0, false).unwrap_err().to_string();
        assert_eq!(
            refused(GraspSettings {
                num_samples: Some(MAX_SAMPLES + 1),
                ..GraspSettings::default()
            }),
            "grasp.num_samples: 20001 is more than the 20000 allowed"
        );
        assert_eq!(
            refused(GraspSettings {
                friction: Some(-0.5),
                ..GraspSettings::default()
            }),
            "grasp.friction: -0.5 is not a positive number"
        );
        assert_eq!(
            refused(GraspSettings {
                friction: Some(2.5),
                ..GraspSettings::default()
            }),
            "grasp.friction: 2.5 is above 2"
        );
        assert_eq!(
            refused(GraspSettings {
                max_grasps: Some(101),
                ..GraspSettings::default()
            }),
            "max_grasps: 101 is more than the 100 allowed"
        );
        assert!(
            refused(GraspSettings {
                approach: Some(ApproachSetting {
                    direction: Vector3::zeros(),
                    max_angle: None,
                }),
                ..GraspSettings::default()
            })
            .starts_with("grasp.approach_in_world: ")
        );
        assert!(
            refused(GraspSettings {
                approach: Some(ApproachSetting {
                    direction: Vector3::z(),
                    max_angle: Some(4.0),
                }),
                ..GraspSettings::default()
            })
            .starts_with("grasp.max_approach_angle: 4 rad is more than π")
        );
        assert!(
            refused(GraspSettings {
                nms_angle: Some(f64::NAN),
                ..GraspSettings::default()
            })
            .starts_with("grasp.nms_angle: NaN")
        );
        let err = PerceptionSettings {
            voxel_size: Some(-1.0),
            ..PerceptionSettings::default()
        }
        .resolve(0)
        .unwrap_err();
        assert!(
            err.to_string().starts_with("perception.voxel_size: "),
            "{err}"
        );
    }

    #[test]
    fn motion_defaults_and_bounds() {
        assert_eq!(
            MotionSettings::default().resolve().unwrap(),
            GraspMotion::default()
        );
        let motion = MotionSettings {
            pregrasp_distance: Some(0.05),
            lift_distance: None,
        }
        .resolve()
        .unwrap();
        assert_eq!(motion.pregrasp_distance, 0.05);
        assert_eq!(motion.lift_distance, GraspMotion::default().lift_distance);
        let err = MotionSettings {
            lift_distance: Some(-0.1),
            ..MotionSettings::default()
        }
        .resolve()
        .unwrap_err();
        assert!(
            err.to_string().starts_with("motion.lift_distance: "),
            "{err}"
        );
    }

    #[test]
    fn ranking_resolves_against_the_loaded_model() {
        assert_eq!(
            RankingChoice::Auto.resolve(false).unwrap(),
            Ranking::Analytic
        );
        assert_eq!(RankingChoice::Auto.resolve(true).unwrap(), Ranking::Learned);
        assert!(matches!(
            RankingChoice::Learned.resolve(false),
            Err(PlanningError::NoModel)
        ));
        assert_eq!(
            RankingChoice::Random.resolve(false).unwrap(),
            Ranking::Random
        );
    }

    #[test]
    fn grippers_by_name_or_geometry() {
        assert_eq!(
            GripperChoice::Default.resolve().unwrap(),
            Gripper::franka_hand()
        );
        let err = GripperChoice::Named("claw".into()).resolve().unwrap_err();
        assert!(
            err.to_string()
                .starts_with("gripper_name: unknown gripper `claw`")
        );
        let hand = Gripper::franka_hand();
        let custom = CustomGripper {
            max_width: f64::from(hand.max_width),
            min_width: f64::from(hand.min_width),
            finger_length: f64::from(hand.finger_length),
            finger_width: f64::from(hand.finger_width),
            finger_thickness: f64::from(hand.finger_thickness),
            palm_depth: f64::from(hand.palm_depth),
            palm_width: f64::from(hand.palm_width),
            palm_length: None,
            flange_to_tcp: f64::from(hand.flange_to_tcp),
            tcp_to_fingertip: f64::from(hand.tcp_to_fingertip),
        };
        let gripper = GripperChoice::Custom(custom).resolve().unwrap();
        assert_eq!(gripper.name, "custom");
        assert!(
            (gripper.palm_length - (hand.max_width + 2.0 * hand.finger_thickness)).abs() < 1e-6
        );
        let broken = CustomGripper {
            max_width: -1.0,
            ..custom
        };
        assert!(matches!(
            GripperChoice::Custom(broken).resolve(),
            Err(PlanningError::Plan(_))
        ));
    }
}
