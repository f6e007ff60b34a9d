//! The grasp planner: sample candidates, score them (analytic quality, a learned [`Scorer`], or
//! a seeded random order as the baseline), suppress near-duplicates in SE(3), keep the top K.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::candidate::Candidate;
use crate::gripper::Gripper;
use crate::metrics::{self, FRICTION_GRID, Quality};
use crate::nms::{self, NmsParams};
use crate::sampler::{self, Constraints, RejectedFrame, SamplerParams};
use crate::scene::GraspScene;

/// Scores candidates with a learned model: a success probability in [0, 1] each.
pub trait Scorer: Send + Sync {
    /// One score per candidate, in order.
    fn score(
        &self,
        scene: &GraspScene,
        gripper: &Gripper,
        candidates: &[Candidate],
    ) -> Result<Vec<f32>, String>;
}

/// How the result is ordered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ranking {
    /// Force closure, ε and depth combined.
    Analytic,
    /// The learned scorer.
    Learned,
    /// A seeded random order of the collision-free candidates (the baseline).
    Random,
}

/// Everything a planning call takes.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanParams {
    /// Candidate draw.
    pub sampler: SamplerParams,
    /// Approach and workspace constraints.
    pub constraints: Constraints,
    /// Duplicate suppression.
    pub nms: NmsParams,
    /// Grasps returned at most.
    pub max_grasps: usize,
    /// The order.
    pub ranking: Ranking,
}

impl Default for PlanParams {
    fn default() -> Self {
        Self {
            sampler: SamplerParams::default(),
            constraints: Constraints::default(),
            nms: NmsParams::default(),
            max_grasps: 10,
            ranking: Ranking::Analytic,
        }
    }
}

/// A returned grasp with its scores.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedGrasp {
    /// The placement.
    pub candidate: Candidate,
    /// Analytic metrics.
    pub quality: Quality,
    /// Combined analytic score in [0, 1].
    pub analytic: f32,
    /// The learned score, when a scorer ran.
    pub learned: Option<f32>,
    /// The score the result is ordered by, in [0, 1].
    pub rank: f32,
}

/// Candidate counts of one call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GraspCounts {
    /// Hand frames evaluated.
    pub sampled: u32,
    /// Refused for collisions.
    pub collided: u32,
    /// Refused as empty.
    pub empty: u32,
    /// Refused for the opening range.
    pub out_of_range: u32,
    /// Refused by the approach cone.
    pub approach_rejected: u32,
    /// Refused by the workspace.
    pub workspace_rejected: u32,
    /// Collision-free candidates.
    pub candidates: u32,
    /// Dropped as duplicates.
    pub suppressed: u32,
    /// Returned.
    pub kept: u32,
}

/// The planner's answer.
#[derive(Debug, Clone)]
pub struct Planning {
    /// Best first.
    pub grasps: Vec<PlannedGrasp>,
    /// Counts.
    pub counts: GraspCounts,
    /// Stage durations: "sample", "quality", "learned", "nms".
    pub stages: Vec<(&'static str, Duration)>,
    /// Every candidate's grasp frame with its analytic pre-score, when the sampler was asked to
    /// keep what it refused (inspection).
    pub scored: Vec<(Isometry3<f32>, f32)>,
    /// The refused hand frames with their reasons, likewise.
    pub rejected: Vec<RejectedFrame>,
}

/// Planning failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// Learned ranking asked for without a scorer.
    #[error("ranking: LEARNED needs a grasp-quality model and none is loaded")]
    NoScorer,
    /// The scorer failed.
    #[error("grasp-quality model failed: {0}")]
    Scorer(String),
    /// The gripper description is unusable.
    #[error(transparent)]
    Gripper(#[from] crate::gripper::GripperError),
}

/// Weights of the combined analytic score (they sum to 1). Calibrated in physics (PROTOCOLS §2:
/// clutter of `random_urdfs` 000–699 and the hard set, μ = 0.5, 20 N grip), where random
/// collision-free candidates were executed and each term checked against the outcome: how narrow
/// the grasp is relative to the opening predicts success best; then force closure of the
/// estimated contact normals, how deep the fingers reach past the contacts, a level closing axis
/// and an approach from above. ε adds little beyond force closure (it is 0 for most single-view
/// candidates, whose far side is unseen).
const W_FORCE_CLOSURE: f32 = 0.2;
const W_EPSILON: f32 = 0.05;
const W_DEPTH: f32 = 0.15;
const W_NARROW: f32 = 0.4;
const W_LEVEL: f32 = 0.1;
const W_FROM_ABOVE: f32 = 0.1;

/// The width term: 1 for a closed hand, 0 at the full opening. Wide grasps hold big (heavy)
/// objects across long lever arms, or boxes across a diagonal, and slip far more often.
fn narrowness(width: f32, max_width: f32) -> f32 {
    if max_width > 0.0 {
        (1.0 - width / max_width).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The pose terms of a grasp against the table: (level, from above). Level is 1 when the
/// closing axis lies parallel to the table and 0 when it stands upright (a tilted closing axis
/// pinches an object between a top edge and a low side, and it squeezes out); from above is the
/// cosine of the approach with straight down, 0 for sideways and upward approaches (whose path
/// from the pre-grasp runs through the clutter). Both are 1 without a table.
fn pose_terms(candidate: &Candidate, scene: &GraspScene) -> (f32, f32) {
    let rotation = candidate.world_from_grasp.rotation;
    scene.table.map_or((1.0, 1.0), |plane| {
        let closing = (rotation * nalgebra::Vector3::y()).dot(&plane.normal);
        let approach = (rotation * nalgebra::Vector3::x()).dot(&plane.normal);
        (1.0 - closing.abs().min(1.0), (-approach).clamp(0.0, 1.0))
    })
}

/// The terms that need no wrench hull, weighted.
fn geometric_score(candidate: &Candidate, scene: &GraspScene, gripper: &Gripper) -> f32 {
    let depth = (candidate.depth / (0.8 * gripper.finger_length)).clamp(0.0, 1.0);
    let narrow = narrowness(candidate.width, gripper.max_width);
    let (flat, above) = pose_terms(candidate, scene);
    W_DEPTH * depth + W_NARROW * narrow + W_LEVEL * flat + W_FROM_ABOVE * above
}

/// Plans grasps on `scene`.
pub fn plan(
    scene: &GraspScene,
    gripper: &Gripper,
    params: &PlanParams,
    camera_in_world: &Point3<f32>,
    scorer: Option<&dyn Scorer>,
) -> Result<Planning, PlanError> {
    gripper.validate()?;
    if params.ranking == Ranking::Learned && scorer.is_none() {
        return Err(PlanError::NoScorer);
    }
    let mut stages = Vec::new();
    let start = Instant::now();
    let sampled = sampler::sample(
        scene,
        gripper,
        &params.sampler,
        &params.constraints,
        camera_in_world,
    );
    stages.push(("sample", start.elapsed()));
    let mut counts = GraspCounts {
        sampled: sampled.evaluated,
        collided: sampled.collided,
        empty: sampled.empty,
        out_of_range: sampled.out_of_range,
        approach_rejected: sampled.approach_rejected,
        workspace_rejected: sampled.workspace_rejected,
        candidates: sampled.candidates.len() as u32,
        ..GraspCounts::default()
    };
    let rejected = sampled.rejected;
    let candidates = sampled.candidates;

    // A cheap analytic pre-score orders every candidate; the hull metrics run on the front.
    let start = Instant::now();
    let max_fc = FRICTION_GRID.iter().copied().fold(0.0_f32, f32::max);
    let prescore: Vec<f32> = candidates
        .iter()
        .map(|c| {
            let fc = (1.0 - metrics::friction_needed(&c.contacts, &c.contact_normals) / max_fc)
                .clamp(0.0, 1.0);
            (W_FORCE_CLOSURE * fc + geometric_score(c, scene, gripper)) / (1.0 - W_EPSILON)
        })
        .collect();
    let centres = object_centres(scene);
    let friction = params.sampler.friction;
    let torque_scale = gripper.max_width / 2.0;
    let reference = ideal_epsilon(friction, torque_scale);
    let quality_of = |c: &Candidate| {
        let centre = centres
            .get(&c.object_id)
            .copied()
            .unwrap_or_else(|| Point3::from(c.world_from_grasp.translation.vector));
        let q = metrics::quality(
            &c.contacts,
            &c.contact_normals,
            &centre,
            friction,
            torque_scale,
        );
        let fc = (1.0 - q.friction_needed / max_fc).clamp(0.0, 1.0);
        let eps = if reference > 0.0 {
            (q.epsilon / reference).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (
            q,
            W_FORCE_CLOSURE * fc + W_EPSILON * eps + geometric_score(c, scene, gripper),
        )
    };

    let mut order: Vec<usize> = (0..candidates.len()).collect();
    let mut learned: Vec<Option<f32>> = vec![None; candidates.len()];
    match params.ranking {
        Ranking::Random => {
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(
                params.sampler.seed ^ 0x9e37_79b9_7f4a_7c15,
            ));
        }
        Ranking::Analytic => sort_by(&mut order, &prescore),
        Ranking::Learned => {
            let start = Instant::now();
            let scores = scorer
                .ok_or(PlanError::NoScorer)?
                .score(scene, gripper, &candidates)
                .map_err(PlanError::Scorer)?;
            stages.push(("learned", start.elapsed()));
            if scores.len() != candidates.len() {
                return Err(PlanError::Scorer(format!(
                    "{} scores for {} candidates",
                    scores.len(),
                    candidates.len()
                )));
            }
            learned = scores.iter().map(|s| Some(*s)).collect();
            sort_by(&mut order, &scores);
        }
    }
    // Full metrics on the front of the order; analytic ranking re-sorts by them.
    let front = order.len().min(params.max_grasps.saturating_mul(4).max(32));
    let mut scored: Vec<(usize, Quality, f32)> = order
        .iter()
        .take(front)
        .filter_map(|&i| candidates.get(i).map(|c| (i, quality_of(c))))
        .map(|(i, (q, a))| (i, q, a))
        .collect();
    if params.ranking == Ranking::Analytic {
        scored.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)));
    }
    stages.push(("quality", start.elapsed()));

    let start = Instant::now();
    let poses: Vec<_> = scored
        .iter()
        .filter_map(|(i, _, _)| candidates.get(*i).map(|c| c.world_from_grasp))
        .collect();
    let kept = nms::suppress(&poses, &params.nms, params.max_grasps);
    stages.push(("nms", start.elapsed()));
    let n = kept.len().max(1) as f32;
    let grasps: Vec<PlannedGrasp> = kept
        .iter()
        .enumerate()
        .filter_map(|(position, &k)| {
            let (i, quality, analytic) = *scored.get(k)?;
            let learned = learned.get(i).copied().flatten();
            let rank = match params.ranking {
                Ranking::Analytic => analytic,
                Ranking::Learned => learned.unwrap_or(0.0),
                Ranking::Random => 1.0 - position as f32 / n,
            };
            Some(PlannedGrasp {
                candidate: candidates.get(i)?.clone(),
                quality,
                analytic,
                learned,
                rank,
            })
        })
        .collect();
    counts.kept = grasps.len() as u32;
    counts.suppressed = (scored.len() as u32).saturating_sub(counts.kept);
    let scored = if params.sampler.keep_rejected {
        candidates
            .iter()
            .zip(&prescore)
            .map(|(c, &score)| (c.world_from_grasp, score))
            .collect()
    } else {
        Vec::new()
    };
    Ok(Planning {
        grasps,
        counts,
        stages,
        scored,
        rejected,
    })
}

fn sort_by(order: &mut [usize], scores: &[f32]) {
    order.sort_by(|&a, &b| {
        let (sa, sb) = (
            scores.get(a).copied().unwrap_or(0.0),
            scores.get(b).copied().unwrap_or(0.0),
        );
        sb.total_cmp(&sa).then(a.cmp(&b))
    });
}

/// Centroid of each object's points.
fn object_centres(scene: &GraspScene) -> HashMap<u32, Point3<f32>> {
    let mut sums: HashMap<u32, (nalgebra::Vector3<f32>, u32)> = HashMap::new();
    for (p, l) in scene.points.iter().zip(&scene.labels) {
        let entry = sums.entry(*l).or_insert((nalgebra::Vector3::zeros(), 0));
        entry.0 += p.coords;
        entry.1 += 1;
    }
    sums.into_iter()
        .map(|(l, (s, n))| (l, Point3::from(s / n.max(1) as f32)))
        .collect()
}

/// ε of a perfectly antipodal pair across the torque scale: the normaliser of ε.
fn ideal_epsilon(friction: f32, torque_scale: f32) -> f32 {
    let contacts = [
        Point3::new(-torque_scale / 2.0, 0.0, 0.0),
        Point3::new(torque_scale / 2.0, 0.0, 0.0),
    ];
    let normals = [-nalgebra::Vector3::x(), nalgebra::Vector3::x()];
    metrics::quality(
        &contacts,
        &normals,
        &Point3::origin(),
        friction,
        torque_scale,
    )
    .epsilon
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Fixed;
    impl Scorer for Fixed {
        fn score(
            &self,
            _: &GraspScene,
            _: &Gripper,
            candidates: &[Candidate],
        ) -> Result<Vec<f32>, String> {
            // Prefers grasps held lower on the object.
            Ok(candidates
                .iter()
                .map(|c| 1.0 - c.world_from_grasp.translation.z * 10.0)
                .collect())
        }
    }

    fn camera() -> Point3<f32> {
        Point3::new(0.3, 0.0, 0.5)
    }

    #[test]
    fn analytic_plan_of_a_cube_is_ranked_and_deduplicated() {
        let scene = crate::candidate::tests::cube_scene();
        let params = PlanParams::default();
        let plan = plan(&scene, &Gripper::franka_hand(), &params, &camera(), None).unwrap();
        assert!(!plan.grasps.is_empty() && plan.grasps.len() <= 10);
        for pair in plan.grasps.windows(2) {
            assert!(pair[0].rank >= pair[1].rank);
        }
        let best = &plan.grasps[0];
        assert_eq!(best.quality.min_force_closure_friction, Some(0.2));
        assert!(best.quality.epsilon > 0.0);
        assert_eq!(plan.counts.kept as usize, plan.grasps.len());
        assert!(plan.counts.candidates >= plan.counts.kept);
        let names: Vec<_> = plan.stages.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["sample", "quality", "nms"]);
    }

    #[test]
    fn learned_ranking_uses_the_scorer_and_needs_one() {
        let scene = crate::candidate::tests::cube_scene();
        let params = PlanParams {
            ranking: Ranking::Learned,
            ..PlanParams::default()
        };
        assert_eq!(
            plan(&scene, &Gripper::franka_hand(), &params, &camera(), None).unwrap_err(),
            PlanError::NoScorer
        );
        let plan = plan(
            &scene,
            &Gripper::franka_hand(),
            &params,
            &camera(),
            Some(&Fixed),
        )
        .unwrap();
        let heights: Vec<f32> = plan
            .grasps
            .iter()
            .map(|g| g.candidate.world_from_grasp.translation.z)
            .collect();
        for pair in heights.windows(2) {
            assert!(pair[0] <= pair[1] + 1e-6, "{heights:?}");
        }
        assert!(plan.grasps.iter().all(|g| g.learned.is_some()));
    }

    #[test]
    fn narrow_level_top_down_grasps_score_higher() {
        let scene = crate::candidate::tests::cube_scene();
        let gripper = Gripper::franka_hand();
        let plan = plan(&scene, &gripper, &PlanParams::default(), &camera(), None).unwrap();
        let mut c = plan.grasps[0].candidate.clone();
        // Top down (x = −z), closing along world x: level and from above.
        let x = -nalgebra::Vector3::z();
        let y = nalgebra::Vector3::x();
        let rotation =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
                x,
                y,
                x.cross(&y),
            ]));
        c.world_from_grasp.rotation = nalgebra::UnitQuaternion::from_rotation_matrix(&rotation);
        let (flat, above) = pose_terms(&c, &scene);
        assert!((flat - 1.0).abs() < 1e-5 && (above - 1.0).abs() < 1e-5);
        let top_down = geometric_score(&c, &scene, &gripper);
        // Sideways (x = world x, closing along z): upright closing axis, not from above.
        let rotation =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
                y,
                nalgebra::Vector3::z(),
                y.cross(&nalgebra::Vector3::z()),
            ]));
        c.world_from_grasp.rotation = nalgebra::UnitQuaternion::from_rotation_matrix(&rotation);
        let (flat, above) = pose_terms(&c, &scene);
        assert!(flat.abs() < 1e-5 && above.abs() < 1e-5, "{flat} {above}");
        assert!(geometric_score(&c, &scene, &gripper) < top_down);
        assert!(narrowness(0.02, 0.08) > narrowness(0.07, 0.08));
        assert_eq!(narrowness(0.09, 0.08), 0.0);
    }

    #[test]
    fn random_ranking_is_seeded() {
        let scene = crate::candidate::tests::cube_scene();
        let params = PlanParams {
            ranking: Ranking::Random,
            ..PlanParams::default()
        };
        let a = plan(&scene, &Gripper::franka_hand(), &params, &camera(), None).unwrap();
        let b = plan(&scene, &Gripper::franka_hand(), &params, &camera(), None).unwrap();
        assert_eq!(a.grasps, b.grasps);
    }
}
