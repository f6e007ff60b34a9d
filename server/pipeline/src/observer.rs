//! Inspection's way into a PlanGrasps call: an [`Observer`] is shown what each call saw and
//! decided, after the answer is made, and cannot change it. The server's rerun recorder
//! implements it; [`Unobserved`] is the observer that looks at nothing.

use graspd_grasp::RejectedFrame;
use graspd_perception::Scene;
use nalgebra::{Isometry3, Point3};

use crate::plan::PlanOut;

/// What one call saw and decided, for an observer.
#[derive(Debug, Clone, Copy)]
pub struct PlanRecord<'a> {
    /// The decoded input points, world frame.
    pub input_in_world: &'a [Point3<f32>],
    /// The perceived scene: table, objects, normals.
    pub scene: &'a Scene,
    /// Every candidate's grasp frame with its analytic pre-score.
    pub scored: &'a [(Isometry3<f32>, f32)],
    /// The refused hand frames with their reasons.
    pub rejected: &'a [RejectedFrame],
    /// The answer.
    pub out: &'a PlanOut,
}

/// Looks at PlanGrasps calls.
pub trait Observer: Send + Sync {
    /// Whether calls are looked at: the pipeline keeps what a record needs (the input in the
    /// world, every candidate and refused frame) only then.
    fn is_on(&self) -> bool;

    /// Looks at one call. Must not fail the call: an observer reports its own failures.
    fn observe(&self, record: &PlanRecord<'_>);
}

/// The observer that looks at nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unobserved;

impl Observer for Unobserved {
    fn is_on(&self) -> bool {
        false
    }

    fn observe(&self, _record: &PlanRecord<'_>) {}
}
