//! Candidate generation: surface points drawn by seed; from each, normal-aligned hand frames
//! (approach against the normal, several rotations about it, as GPD searches), frames closing
//! along an upright face's normal from above (thin walls and plates whose far face is unseen)
//! and antipodal frames (closing along the line to an opposite surface point inside the
//! friction cone, several approaches about that line). Every frame goes through the
//! hand-placement check; work is split over threads and the result does not depend on how.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::candidate::{self, Candidate, PlacementParams, Rejection, Scratch, Source};
use crate::gripper::Gripper;
use crate::scene::GraspScene;

/// How candidates are drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplerParams {
    /// Surface points drawn.
    pub num_samples: usize,
    /// Hand rotations about the approach (normal-aligned) or approaches about the closing line
    /// (antipodal) per drawn point.
    pub rotations: usize,
    /// Friction coefficient of the antipodal partner search.
    pub friction: f32,
    /// Fewest points between the fingers.
    pub min_points_in_hand: u32,
    /// Seed of the draw.
    pub seed: u64,
    /// Keep every refused frame with its reason, and the planner every candidate's score (for
    /// inspection; costs memory and time, never changes results).
    pub keep_rejected: bool,
}

impl Default for SamplerParams {
    fn default() -> Self {
        Self {
            num_samples: 300,
            rotations: 4,
            friction: 0.5,
            min_points_in_hand: 10,
            seed: 0,
            keep_rejected: false,
        }
    }
}

/// Constraints on the grasps returned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Constraints {
    /// Approach within `.1` radians of the unit direction `.0` (world frame).
    pub approach: Option<(Vector3<f32>, f32)>,
    /// Grasp centres inside this box (world frame): min and max corners.
    pub workspace: Option<(Point3<f32>, Point3<f32>)>,
}

impl Constraints {
    fn approach_ok(&self, x: &Vector3<f32>) -> bool {
        self.approach
            .is_none_or(|(direction, angle)| x.dot(&direction) >= angle.cos())
    }

    fn workspace_ok(&self, p: &Point3<f32>) -> bool {
        self.workspace.is_none_or(|(lo, hi)| {
            (0..3)
                .all(|i| p.coords.get(i) >= lo.coords.get(i) && p.coords.get(i) <= hi.coords.get(i))
        })
    }
}

/// What a draw produced.
#[derive(Debug, Default)]
pub struct Sampled {
    /// Accepted candidates, in draw order.
    pub candidates: Vec<Candidate>,
    /// Hand frames evaluated.
    pub evaluated: u32,
    /// Refusals by reason.
    pub collided: u32,
    /// Too few points between the fingers.
    pub empty: u32,
    /// Object wider or narrower than the gripper.
    pub out_of_range: u32,
    /// Outside the approach cone.
    pub approach_rejected: u32,
    /// Outside the workspace.
    pub workspace_rejected: u32,
    /// Refused frames with their reasons, when [`SamplerParams::keep_rejected`] asks for them.
    pub rejected: Vec<RejectedFrame>,
}

/// A hand frame the placement checks refused, kept for inspection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RejectedFrame {
    /// The hand frame tried (x approach, y closing) in the world.
    pub world_from_hand: Isometry3<f32>,
    /// Why it was refused.
    pub why: Rejection,
}

impl Sampled {
    /// Counts one frame's outcome (a frame outside the approach cone is counted as such, not
    /// as evaluated); with `keep`, a refused frame is kept with its reason.
    fn record(
        &mut self,
        outcome: Result<Candidate, Rejection>,
        origin: &Point3<f32>,
        rotation: &Rotation3<f32>,
        keep: bool,
    ) {
        if !matches!(outcome, Err(Rejection::Approach)) {
            self.evaluated += 1;
        }
        if keep && let Err(why) = outcome {
            self.rejected.push(RejectedFrame {
                world_from_hand: Isometry3::from_parts(
                    Translation3::from(origin.coords),
                    UnitQuaternion::from_rotation_matrix(rotation),
                ),
                why,
            });
        }
        match outcome {
            Ok(candidate) => self.candidates.push(candidate),
            Err(Rejection::Collided) => self.collided += 1,
            Err(Rejection::Empty) => self.empty += 1,
            Err(Rejection::OutOfRange) => self.out_of_range += 1,
            Err(Rejection::Approach) => self.approach_rejected += 1,
            Err(Rejection::Workspace) => self.workspace_rejected += 1,
        }
    }

    fn merge(mut self, other: Sampled) -> Sampled {
        self.candidates.extend(other.candidates);
        self.evaluated += other.evaluated;
        self.collided += other.collided;
        self.empty += other.empty;
        self.out_of_range += other.out_of_range;
        self.approach_rejected += other.approach_rejected;
        self.workspace_rejected += other.workspace_rejected;
        self.rejected.extend(other.rejected);
        self
    }
}

/// A rotation with columns x (approach), y (closing), z = x × y.
fn frame(x: &Vector3<f32>, y: &Vector3<f32>) -> Rotation3<f32> {
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[*x, *y, x.cross(y)]))
}

/// Two unit vectors perpendicular to `axis` and to each other.
fn basis(axis: &Vector3<f32>) -> (Vector3<f32>, Vector3<f32>) {
    let helper = if axis.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let u = axis.cross(&helper).normalize();
    (u, axis.cross(&u))
}

/// Draws candidates from `scene` for `gripper`.
pub fn sample(
    scene: &GraspScene,
    gripper: &Gripper,
    params: &SamplerParams,
    constraints: &Constraints,
    camera_in_world: &Point3<f32>,
) -> Sampled {
    if scene.is_empty() || params.num_samples == 0 {
        return Sampled::default();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let picks: Vec<u32> = match &scene.sample_from {
        Some(pool) if pool.is_empty() => return Sampled::default(),
        Some(pool) => (0..params.num_samples)
            .filter_map(|_| pool.get(rng.random_range(0..pool.len())).copied())
            .collect(),
        None => (0..params.num_samples)
            .map(|_| rng.random_range(0..scene.len() as u32))
            .collect(),
    };
    let rotations = params.rotations.max(1);
    let placement = PlacementParams {
        tips: [0.03, 0.02, 0.01],
        min_points: params.min_points_in_hand,
        width_margin: 0.002,
        table_clearance: 0.002,
    };
    let antipodal = PlacementParams {
        tips: [0.02, 0.01, 0.0].map(|t| t + gripper.tcp_to_fingertip),
        ..placement
    };
    let cone_cos = 1.0 / (1.0 + params.friction * params.friction).sqrt();
    let up = scene.table.map_or(Vector3::z(), |table| table.normal);
    let keep = params.keep_rejected;
    picks
        .par_iter()
        .map_init(Scratch::default, |scratch, &index| {
            let mut out = Sampled::default();
            let Some((p, n, label)) = scene.point(index) else {
                return out;
            };
            // Normal-aligned: approach into the surface, rotations about it.
            let x = -n;
            let (u, v) = basis(&x);
            for k in 0..rotations {
                let theta = std::f32::consts::PI * k as f32 / rotations as f32;
                let y = u * theta.cos() + v * theta.sin();
                let rotation = frame(&x, &y);
                let outcome = try_frame(
                    scene,
                    gripper,
                    &p,
                    &rotation,
                    &placement,
                    Source::NormalAligned,
                    constraints,
                    scratch,
                );
                out.record(outcome, &p, &rotation, keep);
            }
            // Closing along the normal of an upright face, approaching from above, turned up to
            // 45° either way about the closing axis: a thin wall or plate seen from one face.
            // Only thin spans are kept: on a thick object the far finger would sit in volume
            // the camera never saw.
            if n.dot(&up).abs() < UPRIGHT_FACE {
                let along = rotations.div_ceil(2);
                for k in 0..along {
                    let theta =
                        std::f32::consts::FRAC_PI_2 * ((k as f32 + 0.5) / along as f32 - 0.5);
                    let Some(x) = approach_about(&p, &n, &(p + up), theta) else {
                        continue;
                    };
                    let rotation = frame(&x, &n);
                    let outcome = try_frame(
                        scene,
                        gripper,
                        &p,
                        &rotation,
                        &antipodal,
                        Source::AlongNormal,
                        constraints,
                        scratch,
                    )
                    .and_then(|c| {
                        if c.width <= THIN_SPAN {
                            Ok(c)
                        } else {
                            Err(Rejection::OutOfRange)
                        }
                    });
                    out.record(outcome, &p, &rotation, keep);
                }
            }
            // Antipodal: the farthest opposite point of the same object along −n in the cone.
            if let Some(partner) = antipodal_partner(scene, gripper, &p, &n, label, cone_cos) {
                let centre = Point3::from((p.coords + partner.coords) / 2.0);
                let y = (partner - p).normalize();
                for k in 0..rotations {
                    let theta = std::f32::consts::PI * (k as f32 / rotations as f32 - 0.5);
                    let Some(x) = approach_about(&centre, &y, camera_in_world, theta) else {
                        continue;
                    };
                    let rotation = frame(&x, &y);
                    let outcome = try_frame(
                        scene,
                        gripper,
                        &centre,
                        &rotation,
                        &antipodal,
                        Source::Antipodal,
                        constraints,
                        scratch,
                    );
                    out.record(outcome, &centre, &rotation, keep);
                }
            }
            out
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold(Sampled::default(), Sampled::merge)
}

/// A face is upright (a wall) when its normal's component along the table's normal is below
/// this.
const UPRIGHT_FACE: f32 = 0.5;
/// Widest span a frame closing along a face's normal may measure (a thin wall or plate); such
/// frames over wider spans are counted out of range.
const THIN_SPAN: f32 = 0.015;

/// An approach perpendicular to the closing axis `y` at `centre`, seen from `eye`: the line of
/// sight made perpendicular to `y`, turned by `theta` about `y`.
fn approach_about(
    centre: &Point3<f32>,
    y: &Vector3<f32>,
    eye: &Point3<f32>,
    theta: f32,
) -> Option<Vector3<f32>> {
    let y = y.try_normalize(1e-6)?;
    let toward = (centre - eye).try_normalize(1e-6).unwrap_or(-Vector3::z());
    let reference = (toward - y * toward.dot(&y))
        .try_normalize(1e-6)
        .unwrap_or(basis(&y).0);
    let side = y.cross(&reference);
    Some(reference * theta.cos() + side * theta.sin())
}

/// One hand frame through the approach constraint, the table pre-check and the placement.
#[allow(clippy::too_many_arguments)]
fn try_frame(
    scene: &GraspScene,
    gripper: &Gripper,
    centre: &Point3<f32>,
    rotation: &Rotation3<f32>,
    placement: &PlacementParams,
    source: Source,
    constraints: &Constraints,
    scratch: &mut Scratch,
) -> Result<Candidate, Rejection> {
    if !constraints.approach_ok(&(rotation * Vector3::x())) {
        return Err(Rejection::Approach);
    }
    if candidate::table_blocks(scene, gripper, centre, rotation, &placement.tips) {
        return Err(Rejection::Collided);
    }
    candidate::gather(scene, gripper, centre, rotation, &placement.tips, scratch);
    candidate::place(scene, gripper, centre, rotation, placement, source, scratch)
        .and_then(|c| workspace(c, constraints))
}

fn workspace(candidate: Candidate, constraints: &Constraints) -> Result<Candidate, Rejection> {
    let centre = Point3::from(candidate.world_from_grasp.translation.vector);
    if constraints.workspace_ok(&centre) {
        Ok(candidate)
    } else {
        Err(Rejection::Workspace)
    }
}

/// The farthest point of the same object on the line through `p` along −`n` (within 3 mm of
/// it), inside the gripper's opening, whose normal opposes `n` within the friction cone.
fn antipodal_partner(
    scene: &GraspScene,
    gripper: &Gripper,
    p: &Point3<f32>,
    n: &Vector3<f32>,
    label: u32,
    cone_cos: f32,
) -> Option<Point3<f32>> {
    let direction = -n;
    let reach = gripper.max_width - 0.004;
    let mut found = Vec::new();
    scene.within(
        &(p + direction * (reach / 2.0)),
        reach / 2.0 + 0.003,
        &mut found,
    );
    let mut best: Option<(f32, Point3<f32>)> = None;
    for index in found {
        let Some((q, m, l)) = scene.point(index) else {
            continue;
        };
        if l != label {
            continue;
        }
        let along = (q - p).dot(&direction);
        if along < gripper.min_width.max(0.005) || along > reach {
            continue;
        }
        let off_line = ((q - p) - direction * along).norm();
        if off_line > 0.003 || m.dot(&direction) < cone_cos {
            continue;
        }
        if best.is_none_or(|(d, _)| along > d) {
            best = Some((along, q));
        }
    }
    best.map(|(_, q)| q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cube_yields_candidates_deterministically() {
        let scene = crate::candidate::tests::cube_scene();
        let gripper = Gripper::franka_hand();
        let params = SamplerParams {
            num_samples: 60,
            seed: 7,
            ..SamplerParams::default()
        };
        let camera = Point3::new(0.3, 0.0, 0.5);
        let a = sample(&scene, &gripper, &params, &Constraints::default(), &camera);
        let b = sample(&scene, &gripper, &params, &Constraints::default(), &camera);
        assert!(!a.candidates.is_empty());
        assert_eq!(a.candidates, b.candidates);
        assert_eq!(
            a.evaluated,
            a.candidates.len() as u32
                + a.collided
                + a.empty
                + a.out_of_range
                + a.workspace_rejected
        );
        // Every candidate holds the 4 cm cube across it: straight (4 cm), askew (up to 4√2) or
        // across a corner (a shorter chord).
        for c in &a.candidates {
            assert!(c.width > 0.01 && c.width < 0.058, "{}", c.width);
        }
        assert!(a.candidates.iter().any(|c| (c.width - 0.04).abs() < 0.002));
    }

    #[test]
    fn kept_rejections_match_the_counts_and_change_nothing() {
        let scene = crate::candidate::tests::cube_scene();
        let gripper = Gripper::franka_hand();
        let camera = Point3::new(0.3, 0.0, 0.5);
        let constraints = Constraints {
            approach: Some((-Vector3::z(), 0.6)),
            workspace: None,
        };
        let params = SamplerParams {
            num_samples: 60,
            seed: 3,
            ..SamplerParams::default()
        };
        let plain = sample(&scene, &gripper, &params, &constraints, &camera);
        let kept = sample(
            &scene,
            &gripper,
            &SamplerParams {
                keep_rejected: true,
                ..params
            },
            &constraints,
            &camera,
        );
        assert_eq!(plain.candidates, kept.candidates);
        assert!(plain.rejected.is_empty());
        let count = |why: Rejection| kept.rejected.iter().filter(|r| r.why == why).count() as u32;
        assert_eq!(count(Rejection::Collided), kept.collided);
        assert_eq!(count(Rejection::Empty), kept.empty);
        assert_eq!(count(Rejection::OutOfRange), kept.out_of_range);
        assert_eq!(count(Rejection::Approach), kept.approach_rejected);
        assert!(kept.approach_rejected > 0);
    }

    #[test]
    fn a_top_down_cone_keeps_only_top_down_approaches() {
        let scene = crate::candidate::tests::cube_scene();
        let gripper = Gripper::franka_hand();
        let constraints = Constraints {
            approach: Some((-Vector3::z(), 0.3)),
            workspace: None,
        };
        let params = SamplerParams {
            num_samples: 60,
            seed: 7,
            ..SamplerParams::default()
        };
        let s = sample(
            &scene,
            &gripper,
            &params,
            &constraints,
            &Point3::new(0.3, 0.0, 0.5),
        );
        assert!(s.approach_rejected > 0);
        assert!(!s.candidates.is_empty());
        for c in &s.candidates {
            let x = c.world_from_grasp.rotation * Vector3::x();
            assert!(x.dot(&-Vector3::z()) >= 0.3_f32.cos() - 1e-5);
        }
    }
}
