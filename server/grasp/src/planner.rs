//! The grasp planner: sample candidates, pre-score every one cheaply, order them (by the
//! pre-score, by a learned [`Scorer`] re-ranking the pre-score's front on the
//! [`features`](crate::features), or a seeded random order as the baseline), compute the full
//! analytic quality on the front of that order, suppress near-duplicates in SE(3), and return
//! the top K with their scores, their features when asked for, and the call's [`GraspCounts`].

use std::collections::HashMap;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::candidate::Candidate;
use crate::constraints::Constraints;
use crate::counts::GraspCounts;
use crate::features::{FEATURE_LEN, FeatureContext};
use crate::gripper::Gripper;
use crate::metrics::{self, FRICTION_GRID, Quality};
use crate::nms::{self, NmsParams};
use crate::sampler::{self, RejectedFrame, SamplerParams};
use crate::scene::GraspScene;

/// Scores candidates with a learned model: a success probability in [0, 1] each, from the
/// candidates' [`features`](crate::features) ([`FEATURE_LEN`] values a row, row-major).
pub trait Scorer: Send + Sync {
    /// One score per row of `features`, in order.
    ///
    /// # Errors
    /// Why the model could not score (the planner reports it as [`PlanError::Scorer`]).
    fn score(&self, features: &[f32], rows: usize) -> Result<Vec<f32>, String>;
}

/// How the result is ordered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ranking {
    /// Force closure, ε and the geometric terms combined (the full analytic score).
    Analytic,
    /// The learned scorer.
    Learned,
    /// A seeded random order of the collision-free candidates (the baseline).
    Random,
}

/// Everything a planning call takes.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanParams {
    /// How candidates are drawn (samples, rotations, friction, seed).
    pub sampler: SamplerParams,
    /// Approach and workspace constraints.
    pub constraints: Constraints,
    /// Thresholds of the duplicate suppression.
    pub nms: NmsParams,
    /// Grasps returned at most.
    pub max_grasps: usize,
    /// What the result is ordered by.
    pub ranking: Ranking,
    /// Candidates a learned scorer re-ranks: the pre-score's first this many.
    pub learned_front: usize,
    /// Whether each returned grasp carries its features.
    pub features: bool,
}

/// The pre-score's front a learned scorer re-ranks by default: enough to reach past the
/// pre-score's mistakes, few enough for one batched forward pass of a few milliseconds.
pub const LEARNED_FRONT: usize = 256;

impl Default for PlanParams {
    fn default() -> Self {
        Self {
            sampler: SamplerParams::default(),
            constraints: Constraints::default(),
            nms: NmsParams::default(),
            max_grasps: 10,
            ranking: Ranking::Analytic,
            learned_front: LEARNED_FRONT,
            features: false,
        }
    }
}

/// A returned grasp with its scores.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedGrasp {
    /// The hand placement: grasp frame, width, depth, contacts.
    pub candidate: Candidate,
    /// Analytic metrics (force closure, ε, wrench-space volume).
    pub quality: Quality,
    /// Combined analytic score in [0, 1].
    pub analytic: f32,
    /// The learned score, when a scorer ran.
    pub learned: Option<f32>,
    /// The score the result is ordered by, in [0, 1].
    pub rank: f32,
    /// Its [`features`](crate::features) ([`FEATURE_LEN`] values), when asked for.
    pub features: Option<Vec<f32>>,
}

/// The planner's answer.
#[derive(Debug, Clone)]
pub struct Planning {
    /// The grasps, best first.
    pub grasps: Vec<PlannedGrasp>,
    /// What was sampled, refused, suppressed and kept (`unreachable` is 0).
    pub counts: GraspCounts,
    /// Stage durations: "sample", "features" and "learned" (with a scorer), "quality" (which
    /// includes the learned ranking's stages), "nms".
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
    /// The call was cancelled while candidates were drawn: nothing after the draw ran.
    #[error("cancelled while sampling")]
    Cancelled,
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
        let up = plane.normal.into_inner();
        let closing = (rotation * Vector3::y()).dot(&up);
        let approach = (rotation * Vector3::x()).dot(&up);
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

/// The largest coefficient of the friction grid: the force-closure term is 0 at and past it.
fn max_grid_friction() -> f32 {
    FRICTION_GRID.iter().copied().fold(0.0_f32, f32::max)
}

/// The force-closure term in [0, 1]: 1 for a pair that needs no friction, 0 for one that
/// needs the grid's largest coefficient or more.
fn force_closure_term(friction_needed: f32, max_fc: f32) -> f32 {
    (1.0 - friction_needed / max_fc).clamp(0.0, 1.0)
}

/// Plans grasps on `scene`: samples candidates, orders them by `params.ranking`, scores the
/// front in full, suppresses duplicates and keeps at most `params.max_grasps`, best first.
/// `camera_in_world` orients the antipodal approaches; `scorer` is needed for
/// [`Ranking::Learned`] and runs only for it. The same scene and parameters give the same grasps.
///
/// # Errors
/// An unusable gripper, learned ranking without a scorer, a scorer that fails or returns the
/// wrong number of scores.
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
    // A cancelled draw returned what it had: scoring a partial set would be wasted work.
    if params.sampler.cancel.is_cancelled() {
        return Err(PlanError::Cancelled);
    }
    let mut counts = GraspCounts {
        candidates: sampled.candidates.len() as u32,
        ..sampled.counts
    };
    let rejected = sampled.rejected;
    let candidates = sampled.candidates;

    // A cheap analytic pre-score orders every candidate; the hull metrics run on the front.
    let start = Instant::now();
    let prescore = prescores(&candidates, scene, gripper);
    let context = FeatureContext::new(scene, gripper, *camera_in_world);
    let ranked = rank(
        &context,
        params,
        &candidates,
        &prescore,
        scorer,
        &mut stages,
    )?;
    let scored =
        FullScore::new(scene, gripper, params.sampler.friction).front(&candidates, &ranked, params);
    stages.push(("quality", start.elapsed()));

    let start = Instant::now();
    let poses: Vec<_> = scored
        .iter()
        .filter_map(|s| candidates.get(s.index).map(|c| c.world_from_grasp))
        .collect();
    let kept = nms::suppress(&poses, &params.nms, params.max_grasps);
    stages.push(("nms", start.elapsed()));

    let grasps = assemble(
        &kept,
        &scored,
        &candidates,
        &ranked.learned,
        params.ranking,
        params.features.then_some((&context, prescore.as_slice())),
    );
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

/// The cheap analytic score of every candidate: force closure of the contact normals and the
/// geometric terms, without ε (rescaled so the weights present sum to 1).
fn prescores(candidates: &[Candidate], scene: &GraspScene, gripper: &Gripper) -> Vec<f32> {
    let max_fc = max_grid_friction();
    candidates
        .iter()
        .map(|c| {
            let fc = force_closure_term(
                metrics::friction_needed(&c.contacts, &c.contact_normals),
                max_fc,
            );
            (W_FORCE_CLOSURE * fc + geometric_score(c, scene, gripper)) / (1.0 - W_EPSILON)
        })
        .collect()
}

/// Candidates in the order the ranking puts them, with the learned scores when a scorer ran.
struct Ranked {
    /// Candidate indices, best first.
    order: Vec<usize>,
    /// The learned score per candidate (all `None` unless the ranking is learned).
    learned: Vec<Option<f32>>,
}

/// Orders the candidates: by pre-score (analytic), by the scorer's scores on the pre-score's
/// first `params.learned_front` followed by the rest in pre-score order (learned; the time of
/// the features and of the model are pushed as the "features" and "learned" stages), or
/// shuffled by the seed (random).
/// Ties go to the lower index.
fn rank(
    context: &FeatureContext<'_>,
    params: &PlanParams,
    candidates: &[Candidate],
    prescore: &[f32],
    scorer: Option<&dyn Scorer>,
    stages: &mut Vec<(&'static str, Duration)>,
) -> Result<Ranked, PlanError> {
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    let mut learned: Vec<Option<f32>> = vec![None; candidates.len()];
    match params.ranking {
        Ranking::Random => {
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(
                params.sampler.seed ^ 0x9e37_79b9_7f4a_7c15,
            ));
        }
        Ranking::Analytic => sort_by(&mut order, prescore),
        Ranking::Learned => {
            let scorer = scorer.ok_or(PlanError::NoScorer)?;
            sort_by(&mut order, prescore);
            let front = order.len().min(params.learned_front);
            if front > 0 {
                let start = Instant::now();
                let rows = order.get(..front).unwrap_or_default();
                let features = context.matrix(rows.iter().filter_map(|&i| {
                    Some((candidates.get(i)?, prescore.get(i).copied().unwrap_or(0.0)))
                }));
                stages.push(("features", start.elapsed()));
                let start = Instant::now();
                let scores = scorer.score(&features, front).map_err(PlanError::Scorer)?;
                stages.push(("learned", start.elapsed()));
                if scores.len() != front {
                    return Err(PlanError::Scorer(format!(
                        "{} scores for {front} candidates",
                        scores.len(),
                    )));
                }
                for (&i, &score) in rows.iter().zip(&scores) {
                    if let Some(slot) = learned.get_mut(i) {
                        *slot = Some(score);
                    }
                }
                let by_learned: Vec<f32> = learned.iter().map(|s| s.unwrap_or(-1.0)).collect();
                if let Some(head) = order.get_mut(..front) {
                    sort_by(head, &by_learned);
                }
            }
        }
    }
    Ok(Ranked { order, learned })
}

/// A candidate with its full analytic quality and combined score.
#[derive(Debug, Clone, Copy)]
struct Scored {
    /// Index of the candidate.
    index: usize,
    /// Its metrics.
    quality: Quality,
    /// Its combined analytic score.
    analytic: f32,
}

/// What the full analytic score of a candidate needs besides the candidate.
struct FullScore<'a> {
    scene: &'a GraspScene,
    gripper: &'a Gripper,
    /// Centroid per object label, the torque centre of its grasps.
    centres: HashMap<Option<u32>, Point3<f32>>,
    /// Planning friction coefficient.
    friction: f32,
    /// Torque scale of the wrenches: half the opening.
    torque_scale: f32,
    /// ε of an ideal antipodal pair, the normaliser of ε.
    reference: f32,
    /// The friction grid's largest coefficient.
    max_fc: f32,
}

impl<'a> FullScore<'a> {
    fn new(scene: &'a GraspScene, gripper: &'a Gripper, friction: f32) -> Self {
        let torque_scale = gripper.max_width / 2.0;
        Self {
            scene,
            gripper,
            centres: object_centres(scene),
            friction,
            torque_scale,
            reference: ideal_epsilon(friction, torque_scale),
            max_fc: max_grid_friction(),
        }
    }

    /// The metrics of one candidate and its combined analytic score. Torques are taken about
    /// the centroid of the candidate's object (of the unlabelled points when its contact is
    /// unlabelled), or about the grasp centre when the scene has no such points.
    fn score(&self, c: &Candidate) -> (Quality, f32) {
        let centre = self
            .centres
            .get(&c.object_id)
            .copied()
            .unwrap_or_else(|| Point3::from(c.world_from_grasp.translation.vector));
        let q = metrics::quality(
            &c.contacts,
            &c.contact_normals,
            &centre,
            self.friction,
            self.torque_scale,
        );
        let fc = force_closure_term(q.friction_needed, self.max_fc);
        let eps = if self.reference > 0.0 {
            (q.epsilon / self.reference).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (
            q,
            W_FORCE_CLOSURE * fc + W_EPSILON * eps + geometric_score(c, self.scene, self.gripper),
        )
    }

    /// Full scores of the front of the ranked order: the first `max(4 × max_grasps, 32)`.
    /// Analytic ranking re-sorts them by the full score (ties to the lower index), learned
    /// ranking by [`learned_rank`] (ties keep the model's order); random keeps its order.
    fn front(&self, candidates: &[Candidate], ranked: &Ranked, params: &PlanParams) -> Vec<Scored> {
        let order = &ranked.order;
        let front = order.len().min(params.max_grasps.saturating_mul(4).max(32));
        let mut scored: Vec<Scored> = order
            .iter()
            .take(front)
            .filter_map(|&index| {
                let (quality, analytic) = self.score(candidates.get(index)?);
                Some(Scored {
                    index,
                    quality,
                    analytic,
                })
            })
            .collect();
        match params.ranking {
            Ranking::Analytic => scored.sort_by(|a, b| {
                b.analytic
                    .total_cmp(&a.analytic)
                    .then(a.index.cmp(&b.index))
            }),
            Ranking::Learned => {
                let rank = |s: &Scored| {
                    learned_rank(ranked.learned.get(s.index).copied().flatten(), s.analytic)
                };
                // Stable: equal ranks keep the model's order.
                scored.sort_by(|a, b| rank(b).total_cmp(&rank(a)));
            }
            Ranking::Random => {}
        }
        scored
    }
}

/// What the learned ranking orders by: the model's success probability times the full analytic
/// score, both in [0, 1]. The model picks the front from the pre-score's; the analytic factor
/// then lowers a grasp the model is sure of where the geometry disagrees (a wide pinch of a low,
/// flat object whose contacts have no force closure).
fn learned_rank(learned: Option<f32>, analytic: f32) -> f32 {
    learned.unwrap_or(0.0) * analytic
}

/// The returned grasps: the `kept` entries of `scored` (positions, best first) with their
/// scores, the rank they are ordered by (the random ranking's rank falls linearly from 1 by
/// position) and, given the call's feature context and the pre-scores, their features.
fn assemble(
    kept: &[usize],
    scored: &[Scored],
    candidates: &[Candidate],
    learned: &[Option<f32>],
    ranking: Ranking,
    features: Option<(&FeatureContext<'_>, &[f32])>,
) -> Vec<PlannedGrasp> {
    let n = kept.len().max(1) as f32;
    kept.iter()
        .enumerate()
        .filter_map(|(position, &k)| {
            let Scored {
                index,
                quality,
                analytic,
            } = *scored.get(k)?;
            let learned = learned.get(index).copied().flatten();
            let rank = match ranking {
                Ranking::Analytic => analytic,
                Ranking::Learned => learned_rank(learned, analytic),
                Ranking::Random => 1.0 - position as f32 / n,
            };
            let candidate = candidates.get(index)?;
            let features = features.map(|(context, prescore)| {
                let mut row = vec![0.0; FEATURE_LEN];
                context.write(
                    candidate,
                    prescore.get(index).copied().unwrap_or(0.0),
                    &mut row,
                );
                row
            });
            Some(PlannedGrasp {
                candidate: candidate.clone(),
                quality,
                analytic,
                learned,
                rank,
                features,
            })
        })
        .collect()
}

/// Sorts candidate indices by descending score, ties to the lower index.
fn sort_by(order: &mut [usize], scores: &[f32]) {
    order.sort_by(|&a, &b| {
        let (sa, sb) = (
            scores.get(a).copied().unwrap_or(0.0),
            scores.get(b).copied().unwrap_or(0.0),
        );
        sb.total_cmp(&sa).then(a.cmp(&b))
    });
}

/// Centroid of each object's points, keyed by label (`None`: the unlabelled points together).
fn object_centres(scene: &GraspScene) -> HashMap<Option<u32>, Point3<f32>> {
    let mut sums: HashMap<Option<u32>, (Vector3<f32>, u32)> = HashMap::new();
    for (p, l) in scene.points.iter().zip(&scene.labels) {
        let entry = sums.entry(*l).or_insert((Vector3::zeros(), 0));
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
    let normals = [-Vector3::x(), Vector3::x()];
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
        fn score(&self, features: &[f32], rows: usize) -> Result<Vec<f32>, String> {
            // Prefers grasps held lower above the table (the centre-height term).
            assert_eq!(features.len(), rows * FEATURE_LEN);
            Ok(features
                .chunks(FEATURE_LEN)
                .map(|row| 1.0 - row[crate::features::GRID_LEN + 7] / 10.0)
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

    /// Fails the test if the planner asks it for scores.
    struct Unreachable;
    impl Scorer for Unreachable {
        fn score(&self, _: &[f32], rows: usize) -> Result<Vec<f32>, String> {
            Err(format!("scored {rows} candidates of a cancelled call"))
        }
    }

    #[test]
    fn a_cancelled_call_is_not_scored() {
        let scene = crate::candidate::tests::cube_scene();
        let (cancel, flag) = graspd_geometry::Cancel::new();
        flag.store(true, std::sync::atomic::Ordering::Relaxed);
        let params = PlanParams {
            ranking: Ranking::Learned,
            sampler: SamplerParams {
                cancel,
                ..SamplerParams::default()
            },
            ..PlanParams::default()
        };
        let got = plan(
            &scene,
            &Gripper::franka_hand(),
            &params,
            &camera(),
            Some(&Unreachable),
        );
        assert!(matches!(got, Err(PlanError::Cancelled)), "{got:?}");
    }

    #[test]
    fn learned_ranking_uses_the_scorer_and_needs_one() {
        let scene = crate::candidate::tests::cube_scene();
        let params = PlanParams {
            ranking: Ranking::Learned,
            ..PlanParams::default()
        };
        let gripper = Gripper::franka_hand();
        assert_eq!(
            plan(&scene, &gripper, &params, &camera(), None).unwrap_err(),
            PlanError::NoScorer
        );
        let learned = plan(&scene, &gripper, &params, &camera(), Some(&Fixed)).unwrap();
        assert!(!learned.grasps.is_empty());
        for g in &learned.grasps {
            let score = g
                .learned
                .expect("every returned grasp was scored by the model");
            assert!((g.rank - score * g.analytic).abs() < 1e-6, "{g:?}");
        }
        for pair in learned.grasps.windows(2) {
            assert!(pair[0].rank >= pair[1].rank);
        }
        // The model's scores change what the analytic order alone would return.
        let analytic = plan(&scene, &gripper, &PlanParams::default(), &camera(), None).unwrap();
        let poses = |p: &Planning| -> Vec<_> {
            p.grasps
                .iter()
                .map(|g| g.candidate.world_from_grasp)
                .collect()
        };
        assert_ne!(poses(&learned), poses(&analytic));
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
    fn unlabelled_points_plan_like_one_object() {
        // The cube's points all unlabelled: the same grasps, scored about the same centroid,
        // with no object id.
        let labelled = crate::candidate::tests::cube_scene();
        let mut unlabelled = GraspScene::new(
            labelled.points.clone(),
            labelled.normals.clone(),
            vec![None; labelled.len()],
            labelled.table,
        )
        .unwrap();
        unlabelled.sample_from = labelled.sample_from.clone();
        let params = PlanParams::default();
        let gripper = Gripper::franka_hand();
        let a = plan(&labelled, &gripper, &params, &camera(), None).unwrap();
        let b = plan(&unlabelled, &gripper, &params, &camera(), None).unwrap();
        assert_eq!(a.counts, b.counts);
        assert_eq!(a.grasps.len(), b.grasps.len());
        for (a, b) in a.grasps.iter().zip(&b.grasps) {
            assert_eq!(a.candidate.object_id, Some(0));
            assert_eq!(b.candidate.object_id, None);
            let relabelled = Candidate {
                object_id: None,
                ..a.candidate.clone()
            };
            assert_eq!(relabelled, b.candidate);
            assert_eq!(
                (a.quality, a.analytic, a.rank),
                (b.quality, b.analytic, b.rank)
            );
        }
        assert_eq!(a.counts.unreachable, 0);
        assert_eq!(
            a.counts.candidates,
            a.counts.sampled
                - a.counts.collided
                - a.counts.empty
                - a.counts.out_of_range
                - a.counts.workspace_rejected
                - a.counts.unseen
        );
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
