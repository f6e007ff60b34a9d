//! The `sampler` target: arbitrary small scenes (object points on a 2 mm grid with normals and
//! labels, a table, the points to sample from, a depth view) planned on with a gripper (built
//! in, or a geometry that validates), request grasp settings resolved as the pipeline does, a
//! few samples, every ranking (learned through a scorer whose answers the input picks, wrong
//! counts and failures included); and the analytic metrics on arbitrary contact pairs.
//!
//! Input ([`crate::input::Reader`] format): a selector byte (even: the planner, odd: the
//! metrics), then the scene, gripper, settings and scorer, or the contacts.

use graspd_geometry::{DepthView, Pinhole, Plane};
use graspd_grasp::{GraspScene, Ranking, Scorer, metrics};
use graspd_pipeline::{
    ApproachSetting, CustomGripper, GraspSettings, GripperChoice, RankingChoice,
};
use nalgebra::{Point3, Vector3};

use crate::Reached;
use crate::input::Reader;
use crate::perception::{aabb, option_count};

/// Most object points of a scene.
pub const MAX_POINTS: usize = 512;
/// Most candidates drawn.
pub const MAX_SAMPLES: u32 = 48;
/// Widest and tallest depth view, pixels.
pub const MAX_VIEW_SIDE: usize = 24;

/// A scorer that answers what the input says: scores in [0, 1] from a byte pattern, or (by
/// its mode) NaN, the wrong number of scores, or an error.
struct FuzzScorer {
    mode: u8,
    pattern: u8,
}

impl Scorer for FuzzScorer {
    fn score(&self, features: &[f32], rows: usize) -> Result<Vec<f32>, String> {
        let score = |i: usize| f32::from(self.pattern.wrapping_mul(i as u8 | 1)) / 255.0;
        match self.mode % 8 {
            0 => Err("the model failed".to_owned()),
            1 => Ok((0..rows + 1).map(score).collect()),
            2 => Ok((0..rows / 2).map(score).collect()),
            3 => Ok(vec![f32::NAN; rows]),
            _ => {
                assert_eq!(
                    features.len(),
                    rows * graspd_grasp::FEATURE_LEN,
                    "a row of features a candidate"
                );
                Ok((0..rows).map(score).collect())
            }
        }
    }
}

fn scene(r: &mut Reader<'_>) -> Option<GraspScene> {
    let n = r.below(MAX_POINTS + 1);
    let offset = Vector3::new(0.0, 0.0, 0.05);
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    let mut labels = Vec::with_capacity(n);
    for _ in 0..n {
        points.push(r.grid_point(0.002, &offset));
        normals.push(r.direction().into_inner());
        labels.push(match r.u8() {
            255 => None,
            l => Some(u32::from(l % 4)),
        });
    }
    let table = r.bool().then(|| {
        Plane::from_point_normal(&Point3::new(0.0, 0.0, r.number(1e-4) as f32), r.direction())
    });
    let mut scene = GraspScene::new(points, normals, labels, table).ok()?;
    if r.bool() && n > 0 {
        let k = r.below(n + 1);
        scene.sample_from = Some((0..k).map(|_| r.below(n) as u32).collect());
    }
    if r.bool() {
        let width = r.below(MAX_VIEW_SIDE + 1) as u32;
        let height = r.below(MAX_VIEW_SIDE + 1) as u32;
        let pinhole = Pinhole {
            width,
            height,
            fx: r.number(1e-1) as f32,
            fy: r.number(1e-1) as f32,
            cx: r.number(1e-2) as f32,
            cy: r.number(1e-2) as f32,
        };
        let camera_from_world = r.pose().cast::<f32>();
        let depth = (0..pinhole.pixel_count())
            .map(|_| match r.u8() {
                0 => f32::NAN,
                b => 0.2 + f32::from(b) * 0.004,
            })
            .collect();
        scene.view = DepthView::new(pinhole, camera_from_world, depth);
    }
    Some(scene)
}

fn gripper(r: &mut Reader<'_>) -> GripperChoice {
    match r.u8() % 4 {
        0 => GripperChoice::Default,
        1 => GripperChoice::Named("robotiq_2f85".to_owned()),
        2 => GripperChoice::Named(String::from_utf8_lossy(r.bytes(4)).into_owned()),
        _ => GripperChoice::Custom(CustomGripper {
            max_width: r.number(1e-4),
            min_width: r.number(1e-4),
            finger_length: r.number(1e-4),
            finger_width: r.number(1e-4),
            finger_thickness: r.number(1e-4),
            palm_depth: r.number(1e-4),
            palm_width: r.number(1e-4),
            palm_length: r.option_number(1e-4),
            flange_to_tcp: r.number(1e-4),
            tcp_to_fingertip: r.number(1e-4),
        }),
    }
}

fn settings(r: &mut Reader<'_>) -> GraspSettings {
    GraspSettings {
        num_samples: Some(1 + u32::from(r.u8()) % MAX_SAMPLES),
        friction: r.option_number(1e-3),
        approach: r.bool().then(|| ApproachSetting {
            direction: r.vector(1e-2),
            max_angle: r.option_number(1e-3),
        }),
        min_points_in_hand: option_count(r),
        nms_distance: r.option_number(1e-4),
        nms_angle: r.option_number(1e-3),
        max_grasps: option_count(r),
        ranking: match r.u8() % 4 {
            0 => RankingChoice::Auto,
            1 => RankingChoice::Analytic,
            2 => RankingChoice::Learned,
            _ => RankingChoice::Random,
        },
        features: r.bool(),
    }
}

/// One `sampler` input.
pub fn run(data: &[u8]) -> Reached {
    let mut r = Reader::new(data);
    if r.u8() % 2 == 1 {
        quality(&mut r)
    } else {
        plan(&mut r)
    }
}

fn plan(r: &mut Reader<'_>) -> Reached {
    let Some(scene) = scene(r) else {
        return Reached::at("refused: scene", 0);
    };
    let Ok(gripper) = gripper(r).resolve() else {
        return Reached::at("refused: gripper", 0);
    };
    let settings = settings(r);
    let workspace = r.bool().then(|| aabb(r));
    let seed = r.u64();
    let scorer = FuzzScorer {
        mode: r.u8(),
        pattern: r.u8(),
    };
    let with_scorer = r.bool();
    let Ok(mut params) = settings.resolve(workspace, seed, with_scorer) else {
        return Reached::at("refused: settings", 0);
    };
    params.sampler.rotations = 1 + r.below(6);
    params.sampler.pregrasp_distance = r.below(300) as f32 * 1e-3;
    params.sampler.keep_rejected = r.bool();
    params.learned_front = r.below(64);
    let camera_in_world = Point3::from(r.vector(1e-3).cast::<f32>());
    // Mode 3 answers NaN, outside the scorer's contract: the ranks are then not checked.
    let sane_scores = !(with_scorer && params.ranking == Ranking::Learned && scorer.mode % 8 == 3);
    let scorer: Option<&dyn Scorer> = with_scorer.then_some(&scorer as &dyn Scorer);
    let Ok(planning) = graspd_grasp::plan(&scene, &gripper, &params, &camera_in_world, scorer)
    else {
        return Reached::at("refused: plan", 0);
    };
    assert!(
        planning.grasps.len() <= params.max_grasps,
        "{} grasps, {} asked for",
        planning.grasps.len(),
        params.max_grasps
    );
    assert_eq!(planning.counts.kept as usize, planning.grasps.len());
    for grasp in &planning.grasps {
        assert!(
            (0.0..=1.0).contains(&grasp.analytic),
            "the analytic score {} is in [0, 1]",
            grasp.analytic
        );
        if sane_scores {
            assert!(
                (0.0..=1.0).contains(&grasp.rank),
                "the rank {} is in [0, 1]",
                grasp.rank
            );
        }
        if let Some(features) = &grasp.features {
            assert_eq!(features.len(), graspd_grasp::FEATURE_LEN);
        }
        assert!(grasp.candidate.width.is_finite(), "a finite opening");
    }
    Reached::at("planned", planning.grasps.len())
}

fn quality(r: &mut Reader<'_>) -> Reached {
    let point = |r: &mut Reader<'_>| Point3::from(r.vector(1e-4).cast::<f32>());
    let contacts = [point(r), point(r)];
    let normals = [r.direction().into_inner(), r.direction().into_inner()];
    let centre = point(r);
    let friction = r.number(1e-3) as f32;
    let torque_scale = r.number(1e-4) as f32;
    let needed = metrics::friction_needed(&contacts, &normals);
    let _ = metrics::min_force_closure(needed);
    let q = metrics::quality(&contacts, &normals, &centre, friction, torque_scale);
    let finite = contacts
        .iter()
        .chain([&centre])
        .all(|p| p.iter().all(|v| v.is_finite()))
        && friction.is_finite()
        && torque_scale.is_finite();
    if finite {
        assert!(q.epsilon >= 0.0, "ε {} is not negative", q.epsilon);
        assert!(
            q.gws_volume >= 0.0,
            "the volume {} is not negative",
            q.gws_volume
        );
    }
    Reached::at(
        "quality",
        usize::from(q.min_force_closure_friction.is_some()),
    )
}
