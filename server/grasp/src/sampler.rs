//! Candidate generation: surface points drawn by seed; from each, normal-aligned hand frames
//! (approach against the normal, several rotations about it, as GPD searches), frames closing
//! along an upright face's normal from above (thin walls and plates whose far face is unseen)
//! and antipodal frames (closing along the line to an opposite surface point inside the
//! friction cone, several approaches about that line). Every frame goes through the approach
//! constraint, the hand-placement check and the workspace constraint, and last, when the scene
//! has a depth view, the visibility of the hand on its way in from the pre-grasp
//! ([`crate::visibility`]); its outcome is counted in a [`GraspCounts`]. Work is split over
//! threads and the result does not depend on how.

use graspd_geometry::Cancel;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::candidate::{self, Candidate, PlacementParams, Rejection, Scratch, Source};
use crate::constraints::Constraints;
use crate::counts::GraspCounts;
use crate::gripper::Gripper;
use crate::scene::GraspScene;
use crate::visibility::{self, VisibilityParams};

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
    /// How far back along the approach the hand starts (the pre-grasp), metres: the approach
    /// from there to the grasp must lie in space the camera saw empty.
    pub pregrasp_distance: f32,
    /// How the hand's visibility is checked (when the scene has a depth view).
    pub visibility: VisibilityParams,
    /// Keep every refused frame with its reason, and the planner every candidate's score (for
    /// inspection; costs memory and time, never changes results).
    pub keep_rejected: bool,
    /// Stops the draw early once cancelled (what was drawn so far is returned; the caller
    /// reads the token too and refuses the call).
    pub cancel: Cancel,
}

impl Default for SamplerParams {
    fn default() -> Self {
        Self {
            num_samples: 300,
            rotations: 4,
            friction: 0.5,
            min_points_in_hand: 10,
            seed: 0,
            pregrasp_distance: 0.10,
            visibility: VisibilityParams::default(),
            keep_rejected: false,
            cancel: Cancel::default(),
        }
    }
}

/// What a draw produced.
#[derive(Debug, Default)]
pub struct Sampled {
    /// Accepted candidates, in draw order.
    pub candidates: Vec<Candidate>,
    /// Frames evaluated and refused, by reason (`candidates`, `suppressed`, `kept` and
    /// `unreachable` are left 0 for the planner and its caller).
    pub counts: GraspCounts,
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
        let refused = outcome.as_ref().err().copied();
        self.counts.record(refused);
        match outcome {
            Ok(candidate) => self.candidates.push(candidate),
            Err(why) if keep => self.rejected.push(RejectedFrame {
                world_from_hand: Isometry3::from_parts(
                    Translation3::from(origin.coords),
                    UnitQuaternion::from_rotation_matrix(rotation),
                ),
                why,
            }),
            Err(_) => {}
        }
    }

    /// Appends `other`'s candidates and refused frames after these, and adds its counts.
    fn merge(mut self, other: Sampled) -> Sampled {
        self.candidates.extend(other.candidates);
        self.counts += other.counts;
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

/// Draws candidates from `scene` for `gripper`: the surface points drawn by
/// [`SamplerParams::seed`], and from each the normal-aligned, along-normal and antipodal hand
/// frames, every one through the approach constraint, the placement check, the workspace and
/// (with [`GraspScene::view`]) the visibility of the hand from [`SamplerParams::pregrasp_distance`]
/// back to the grasp. Candidates come in draw order (point by point, frames in that order),
/// whatever the threads.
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
    let picks = draw_points(scene, params);
    let frames = FrameSearch::new(scene, gripper, params, constraints, camera_in_world);
    picks
        .par_iter()
        .map_init(Scratch::default, |scratch, &index| {
            if params.cancel.is_cancelled() {
                return Sampled::default();
            }
            frames.at_point(index, scratch)
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold(Sampled::default(), Sampled::merge)
}

/// The indices of the surface points frames are built at: `num_samples` draws (with
/// replacement) from [`GraspScene::sample_from`] when set (none from an empty pool), else from
/// every point. `scene` must not be empty.
fn draw_points(scene: &GraspScene, params: &SamplerParams) -> Vec<u32> {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    match &scene.sample_from {
        Some(pool) if pool.is_empty() => Vec::new(),
        Some(pool) => (0..params.num_samples)
            .filter_map(|_| pool.get(rng.random_range(0..pool.len())).copied())
            .collect(),
        None => (0..params.num_samples)
            .map(|_| rng.random_range(0..scene.len() as u32))
            .collect(),
    }
}

/// The hand frames tried at each drawn point, and what they are checked against.
struct FrameSearch<'a> {
    scene: &'a GraspScene,
    gripper: &'a Gripper,
    constraints: &'a Constraints,
    camera_in_world: &'a Point3<f32>,
    /// Rotations (or approaches) per frame family, at least 1.
    rotations: usize,
    /// Placement of normal-aligned frames: the origin is the surface point, the tips reach
    /// 1–3 cm past it.
    normal_aligned: PlacementParams,
    /// Placement of along-normal frames: the origin lies on the contacts' line, where the TCP
    /// goes, so the tips reach `tcp_to_fingertip` past it and 0–2 cm more.
    along_normal: PlacementParams,
    /// Placement of antipodal frames, as along-normal ones.
    antipodal: PlacementParams,
    /// Cosine of the friction cone's half-angle (the antipodal partner's normal must lie
    /// inside it).
    cone_cos: f32,
    /// The table's normal, or world +z without a table.
    up: Vector3<f32>,
    /// Stand-off of the pre-grasp along −approach.
    pregrasp_distance: f32,
    /// How visibility is checked.
    visibility: VisibilityParams,
    /// Whether refused frames are kept.
    keep: bool,
}

impl<'a> FrameSearch<'a> {
    fn new(
        scene: &'a GraspScene,
        gripper: &'a Gripper,
        params: &SamplerParams,
        constraints: &'a Constraints,
        camera_in_world: &'a Point3<f32>,
    ) -> Self {
        let normal_aligned = PlacementParams {
            tips: [0.03, 0.02, 0.01],
            min_points: params.min_points_in_hand,
            width_margin: 0.002,
            table_clearance: 0.002,
            source: Source::NormalAligned,
        };
        let along_normal = PlacementParams {
            tips: [0.02, 0.01, 0.0].map(|t| t + gripper.tcp_to_fingertip),
            source: Source::AlongNormal,
            ..normal_aligned
        };
        Self {
            scene,
            gripper,
            constraints,
            camera_in_world,
            rotations: params.rotations.max(1),
            normal_aligned,
            along_normal,
            antipodal: PlacementParams {
                source: Source::Antipodal,
                ..along_normal
            },
            cone_cos: 1.0 / (1.0 + params.friction * params.friction).sqrt(),
            up: scene
                .table
                .map_or(Vector3::z(), |table| table.normal.into_inner()),
            pregrasp_distance: params.pregrasp_distance,
            visibility: params.visibility,
            keep: params.keep_rejected,
        }
    }

    /// Every frame at the point with this index, in order: normal-aligned, along the normal of
    /// an upright face, antipodal.
    fn at_point(&self, index: u32, scratch: &mut Scratch) -> Sampled {
        let mut out = Sampled::default();
        let Some((p, n, label)) = self.scene.point(index) else {
            return out;
        };
        self.normal_aligned(&p, &n, scratch, &mut out);
        if n.dot(&self.up).abs() < UPRIGHT_FACE {
            self.along_normal(&p, &n, scratch, &mut out);
        }
        if let Some(partner) =
            antipodal_partner(self.scene, self.gripper, &p, &n, label, self.cone_cos)
        {
            self.antipodal(&p, &partner, scratch, &mut out);
        }
        out
    }

    /// Normal-aligned frames: approach into the surface at `p` (against its normal `n`),
    /// rotations about it.
    fn normal_aligned(
        &self,
        p: &Point3<f32>,
        n: &Vector3<f32>,
        scratch: &mut Scratch,
        out: &mut Sampled,
    ) {
        let x = -n;
        let (u, v) = basis(&x);
        for k in 0..self.rotations {
            let theta = std::f32::consts::PI * k as f32 / self.rotations as f32;
            let y = u * theta.cos() + v * theta.sin();
            let rotation = frame(&x, &y);
            let outcome = self.try_frame(p, &rotation, &self.normal_aligned, scratch, &|c| {
                self.admits(c)
            });
            out.record(outcome, p, &rotation, self.keep);
        }
    }

    /// Frames closing along the normal `n` of an upright face at `p`, approaching from above,
    /// turned up to 45° either way about the closing axis: a thin wall or plate seen from one
    /// face. Only thin spans are kept: on a thick object the far finger would sit in volume the
    /// camera never saw.
    fn along_normal(
        &self,
        p: &Point3<f32>,
        n: &Vector3<f32>,
        scratch: &mut Scratch,
        out: &mut Sampled,
    ) {
        let along = self.rotations.div_ceil(2);
        for k in 0..along {
            let theta = std::f32::consts::FRAC_PI_2 * ((k as f32 + 0.5) / along as f32 - 0.5);
            let Some(x) = approach_about(p, n, &(p + self.up), theta) else {
                continue;
            };
            let rotation = frame(&x, n);
            let outcome = self.try_frame(p, &rotation, &self.along_normal, scratch, &|c| {
                if c.width > THIN_SPAN {
                    return Err(Rejection::OutOfRange);
                }
                self.admits(c)
            });
            out.record(outcome, p, &rotation, self.keep);
        }
    }

    /// Antipodal frames: closing along the line from `p` to its `partner`, centred between
    /// them, approaches about that line starting from the camera's line of sight.
    fn antipodal(
        &self,
        p: &Point3<f32>,
        partner: &Point3<f32>,
        scratch: &mut Scratch,
        out: &mut Sampled,
    ) {
        let centre = Point3::from((p.coords + partner.coords) / 2.0);
        let y = (partner - p).normalize();
        for k in 0..self.rotations {
            let theta = std::f32::consts::PI * (k as f32 / self.rotations as f32 - 0.5);
            let Some(x) = approach_about(&centre, &y, self.camera_in_world, theta) else {
                continue;
            };
            let rotation = frame(&x, &y);
            let outcome = self.try_frame(&centre, &rotation, &self.antipodal, scratch, &|c| {
                self.admits(c)
            });
            out.record(outcome, &centre, &rotation, self.keep);
        }
    }

    /// The checks of a collision-free placement: its grasp centre inside the workspace
    /// ([`Rejection::Workspace`]), then, when the scene has a depth view, the hand swept in from
    /// the pre-grasp inside the space that view saw empty ([`Rejection::Unseen`]): last,
    /// because it is the dearest check.
    fn admits(&self, c: &Candidate) -> Result<(), Rejection> {
        let centre = Point3::from(c.world_from_grasp.translation.vector);
        if !self.constraints.workspace_ok(&centre) {
            return Err(Rejection::Workspace);
        }
        let Some(view) = &self.scene.view else {
            return Ok(());
        };
        match visibility::unseen(
            view,
            self.gripper,
            c,
            self.pregrasp_distance,
            &self.visibility,
        ) {
            None => Ok(()),
            Some(_) => Err(Rejection::Unseen),
        }
    }

    /// One hand frame through the approach constraint, the table pre-check and the placement,
    /// whose every collision-free depth goes to `accept` (see [`candidate::place`]).
    fn try_frame(
        &self,
        centre: &Point3<f32>,
        rotation: &Rotation3<f32>,
        placement: &PlacementParams,
        scratch: &mut Scratch,
        accept: &dyn Fn(&Candidate) -> Result<(), Rejection>,
    ) -> Result<Candidate, Rejection> {
        let (scene, gripper) = (self.scene, self.gripper);
        if !self.constraints.approach_ok(&(rotation * Vector3::x())) {
            return Err(Rejection::Approach);
        }
        if candidate::table_blocks(scene, gripper, centre, rotation, &placement.tips) {
            return Err(Rejection::Collided);
        }
        candidate::gather(scene, gripper, centre, rotation, &placement.tips, scratch);
        candidate::place(scene, gripper, centre, rotation, placement, scratch, accept)
    }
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

/// The farthest point of the same object on the line through `p` along −`n` (within 3 mm of
/// it), inside the gripper's opening, whose normal opposes `n` within the friction cone. "The
/// same object" is the same `label`: an unlabelled point pairs only with unlabelled points.
fn antipodal_partner(
    scene: &GraspScene,
    gripper: &Gripper,
    p: &Point3<f32>,
    n: &Vector3<f32>,
    label: Option<u32>,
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
    use crate::constraints::ApproachCone;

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
        let k = &a.counts;
        assert_eq!(
            k.sampled,
            a.candidates.len() as u32
                + k.collided
                + k.empty
                + k.out_of_range
                + k.workspace_rejected
                + k.unseen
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
            approach: Some(ApproachCone {
                direction: -Vector3::z_axis(),
                max_angle: 0.6,
            }),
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
        assert_eq!(plain.counts, kept.counts);
        assert_eq!(count(Rejection::Collided), kept.counts.collided);
        assert_eq!(count(Rejection::Empty), kept.counts.empty);
        assert_eq!(count(Rejection::OutOfRange), kept.counts.out_of_range);
        assert_eq!(count(Rejection::Approach), kept.counts.approach_rejected);
        assert!(kept.counts.approach_rejected > 0);
    }

    #[test]
    fn a_top_down_cone_keeps_only_top_down_approaches() {
        let scene = crate::candidate::tests::cube_scene();
        let gripper = Gripper::franka_hand();
        let constraints = Constraints {
            approach: Some(ApproachCone {
                direction: -Vector3::z_axis(),
                max_angle: 0.3,
            }),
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
        assert!(s.counts.approach_rejected > 0);
        assert!(!s.candidates.is_empty());
        for c in &s.candidates {
            let x = c.world_from_grasp.rotation * Vector3::x();
            assert!(x.dot(&-Vector3::z()) >= 0.3_f32.cos() - 1e-5);
        }
    }
}
