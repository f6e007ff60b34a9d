//! The candidate counts of one planning call, from the sampler to the wire: the sampler counts
//! each hand frame's outcome, the planner adds what survived ranking and suppression, and the
//! caller adds the grasps its reachability check dropped. One type all the way, so no stage
//! copies counters field by field.

use std::ops::AddAssign;

use crate::candidate::Rejection;

/// Candidate counts of one call.
///
/// The sampler fills `sampled` through `workspace_rejected` and `unseen`; [`crate::plan`] fills
/// `candidates`, `suppressed` and `kept`; `unreachable` is the caller's. For the sampler's part,
/// `sampled == candidates + collided + empty + out_of_range + workspace_rejected + unseen` (a
/// frame outside the approach cone is never evaluated, so it is counted in `approach_rejected`
/// only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GraspCounts {
    /// Hand frames evaluated by the placement checks (frames outside the approach cone are not).
    pub sampled: u32,
    /// Frames refused because the fingers or palm hit scene points or the table at every depth.
    pub collided: u32,
    /// Frames refused with too few points between the fingers.
    pub empty: u32,
    /// Frames refused because the object is wider than the opening (or narrower than the
    /// gripper closes).
    pub out_of_range: u32,
    /// Frames refused because the approach lies outside the requested cone.
    pub approach_rejected: u32,
    /// Placements refused because the grasp centre lies outside the workspace box.
    pub workspace_rejected: u32,
    /// Collision-free candidates the sampler produced.
    pub candidates: u32,
    /// Fully scored candidates dropped by non-maximum suppression (or past the grasps asked
    /// for).
    pub suppressed: u32,
    /// Grasps the planner returned.
    pub kept: u32,
    /// Grasps dropped by the caller's reachability check (no IK path); the planner leaves it 0.
    pub unreachable: u32,
    /// Placements refused because the hand or its approach from the pre-grasp would pass
    /// through space the camera did not see empty (checked last, on placements that passed
    /// every other check).
    pub unseen: u32,
}

impl GraspCounts {
    /// Counts one hand frame's outcome: `None` for an accepted candidate (which the planner
    /// counts in `candidates`), else the reason it was refused.
    pub(crate) fn record(&mut self, refused: Option<Rejection>) {
        if refused != Some(Rejection::Approach) {
            self.sampled += 1;
        }
        match refused {
            None => {}
            Some(Rejection::Collided) => self.collided += 1,
            Some(Rejection::Empty) => self.empty += 1,
            Some(Rejection::OutOfRange) => self.out_of_range += 1,
            Some(Rejection::Approach) => self.approach_rejected += 1,
            Some(Rejection::Workspace) => self.workspace_rejected += 1,
            Some(Rejection::Unseen) => self.unseen += 1,
        }
    }
}

impl AddAssign for GraspCounts {
    /// Adds every counter of `other` (the sampler's workers merge their counts this way).
    fn add_assign(&mut self, other: Self) {
        let Self {
            sampled,
            collided,
            empty,
            out_of_range,
            approach_rejected,
            workspace_rejected,
            candidates,
            suppressed,
            kept,
            unreachable,
            unseen,
        } = other;
        self.sampled += sampled;
        self.collided += collided;
        self.empty += empty;
        self.out_of_range += out_of_range;
        self.approach_rejected += approach_rejected;
        self.workspace_rejected += workspace_rejected;
        self.candidates += candidates;
        self.suppressed += suppressed;
        self.kept += kept;
        self.unreachable += unreachable;
        self.unseen += unseen;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcomes_count_where_they_belong() {
        let mut counts = GraspCounts::default();
        for refused in [
            None,
            Some(Rejection::Collided),
            Some(Rejection::Empty),
            Some(Rejection::OutOfRange),
            Some(Rejection::Approach),
            Some(Rejection::Workspace),
            Some(Rejection::Unseen),
        ] {
            counts.record(refused);
        }
        let expected = GraspCounts {
            sampled: 6,
            collided: 1,
            empty: 1,
            out_of_range: 1,
            approach_rejected: 1,
            workspace_rejected: 1,
            unseen: 1,
            ..GraspCounts::default()
        };
        assert_eq!(counts, expected);
        counts += expected;
        assert_eq!(counts.sampled, 12);
        assert_eq!(counts.unseen, 2);
        assert_eq!(counts.approach_rejected, 2);
    }
}
