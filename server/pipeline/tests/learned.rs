//! Learned ranking through the pipeline: the scorer re-ranks on the same features a request
//! gets back with `return_features` (one feature path), the ranking is deterministic for a
//! seed, the model is picked by name, and an unknown name is refused.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

mod common;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use graspd_grasp::{FEATURE_LEN, FEATURE_SPEC, Ranking, Scorer};
use graspd_pipeline::{
    GraspSettings, Pipeline, PlanRequest, PlanningError, RankingChoice, Scorers, Unobserved,
};

/// A fixed function of the features (the free-space share of the crop, and the width), that
/// remembers every row it scored.
#[derive(Default)]
struct Recording {
    rows: Mutex<Vec<Vec<f32>>>,
}

fn model(row: &[f32]) -> f32 {
    let grid = graspd_grasp::features::GRID_LEN;
    let free: f32 = row[grid / 3..2 * grid / 3].iter().sum();
    (free / (grid / 3) as f32 * 0.8 + 0.2 * (1.0 - row[grid])).clamp(0.0, 1.0)
}

impl Scorer for Recording {
    fn score(&self, features: &[f32], rows: usize) -> Result<Vec<f32>, String> {
        assert_eq!(features.len(), rows * FEATURE_LEN);
        let mut seen = self.rows.lock().unwrap();
        seen.extend(features.chunks(FEATURE_LEN).map(<[f32]>::to_vec));
        Ok(features.chunks(FEATURE_LEN).map(model).collect())
    }
}

fn pipeline(scorer: Arc<Recording>) -> Pipeline {
    let mut by_name: BTreeMap<String, Arc<dyn Scorer>> = BTreeMap::new();
    by_name.insert("recording".into(), scorer);
    Pipeline::new(
        common::robots(),
        Scorers::new(by_name, None),
        Arc::new(Unobserved),
    )
}

fn request(ranking: RankingChoice, features: bool) -> PlanRequest {
    let scene = vec![
        common::resting_box(0.02, 0.03, 0.025),
        common::resting_box(0.03, 0.02, 0.02),
    ];
    let mut request = common::request(common::frame_of(scene, 0.45));
    request.grasp = GraspSettings {
        ranking,
        features,
        max_grasps: Some(20),
        ..GraspSettings::default()
    };
    request.seed = 3;
    request
}

#[test]
fn served_and_exported_features_are_the_same_values() {
    let scorer = Arc::new(Recording::default());
    let out = pipeline(Arc::clone(&scorer))
        .plan(request(RankingChoice::Auto, true))
        .unwrap();
    assert_eq!(out.ranking, Ranking::Learned);
    assert_eq!(out.grasp_model.as_deref(), Some("recording"));
    assert_eq!(out.feature_spec, Some(FEATURE_SPEC));
    assert!(out.grasps.len() > 2, "{} grasps", out.grasps.len());
    let seen = scorer.rows.lock().unwrap();
    assert!(seen.len() >= out.grasps.len());
    for grasp in &out.grasps {
        let features = grasp.grasp.features.as_ref().expect("features asked for");
        assert_eq!(features.len(), FEATURE_LEN);
        // The exported row is one the scorer was given, bit for bit, and its score is the
        // model's value of it.
        assert!(seen.iter().any(|row| row == features));
        let learned = grasp.grasp.learned.expect("learned score");
        assert_eq!(learned, model(features));
        // The learned ranking orders by the model's probability times the analytic score.
        assert_eq!(grasp.grasp.rank, learned * grasp.grasp.analytic);
    }
    for pair in out.grasps.windows(2) {
        assert!(pair[0].grasp.rank >= pair[1].grasp.rank);
    }
}

#[test]
fn learned_ranking_is_deterministic_for_a_seed_and_features_change_nothing() {
    let run = |features: bool| {
        pipeline(Arc::new(Recording::default()))
            .plan(request(RankingChoice::Learned, features))
            .unwrap()
            .grasps
            .iter()
            .map(|g| (g.world_from_tcp, g.grasp.learned))
            .collect::<Vec<_>>()
    };
    let a = run(false);
    assert!(!a.is_empty());
    assert_eq!(a, run(false));
    assert_eq!(a, run(true));
}

#[test]
fn analytic_and_random_rankings_carry_features_without_a_learned_score() {
    for ranking in [RankingChoice::Analytic, RankingChoice::Random] {
        let scorer = Arc::new(Recording::default());
        let out = pipeline(Arc::clone(&scorer))
            .plan(request(ranking, true))
            .unwrap();
        assert!(out.grasp_model.is_none());
        assert!(scorer.rows.lock().unwrap().is_empty(), "the model ran");
        assert!(out.grasps.iter().all(|g| {
            g.grasp.learned.is_none()
                && g.grasp
                    .features
                    .as_ref()
                    .is_some_and(|f| f.len() == FEATURE_LEN)
        }));
    }
    let out = common::pipeline()
        .plan(request(RankingChoice::Analytic, false))
        .unwrap();
    assert!(out.feature_spec.is_none());
    assert!(out.grasps.iter().all(|g| g.grasp.features.is_none()));
}

#[test]
fn a_model_is_picked_by_name_and_an_unknown_name_refused() {
    let pipeline = pipeline(Arc::new(Recording::default()));
    let mut named = request(RankingChoice::Learned, false);
    named.grasp_model = Some("recording".into());
    assert_eq!(
        pipeline.plan(named).unwrap().grasp_model.as_deref(),
        Some("recording")
    );
    let mut unknown = request(RankingChoice::Learned, false);
    unknown.grasp_model = Some("nope".into());
    let err = pipeline.plan(unknown).unwrap_err();
    assert!(
        matches!(&err, PlanningError::UnknownModel { name, loaded }
            if name == "nope" && loaded == &["recording".to_owned()]),
        "{err}"
    );
    // Without any model, learned ranking is refused and AUTO is analytic.
    let err = common::pipeline()
        .plan(request(RankingChoice::Learned, false))
        .unwrap_err();
    assert!(matches!(err, PlanningError::NoModel), "{err}");
    let out = common::pipeline()
        .plan(request(RankingChoice::Auto, false))
        .unwrap();
    assert_eq!(out.ranking, Ranking::Analytic);
}
