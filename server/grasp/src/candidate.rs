//! One grasp candidate and the hand-placement check that makes it: given a hand frame, the
//! points near the hand (through the scene's kd-tree) are taken into the frame; for each
//! fingertip depth, deepest first, the fingers and palm must be free of scene points (parry
//! cuboids) and clear of the table (parry half-space), the closing region must hold enough
//! points, the contacts are the outermost points between the fingers along the closing axis,
//! and the caller's own checks (workspace, visibility) must admit the placement.

use graspd_geometry::Plane;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Rot3, Vec3};
use parry3d::query::PointQuery;
use parry3d::shape::{Cuboid, HalfSpace};

use crate::gripper::Gripper;
use crate::metrics::MIN_CONTACT_SPAN;
use crate::scene::GraspScene;

/// How a candidate was generated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// From an antipodal pair of surface points.
    Antipodal,
    /// From a surface point's normal as the approach (GPD-style).
    NormalAligned,
    /// Closing along a surface point's normal, approaching across it (GPD's rotations about
    /// the curvature axis): thin objects seen from one face get grasps across their thickness.
    AlongNormal,
}

/// A collision-free, non-empty hand placement.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The grasp frame in the world: x approach, y closing; origin centred between the fingers
    /// on their mid-plane, at the contacts' depth along the approach.
    pub world_from_grasp: Isometry3<f32>,
    /// Opening at the contacts.
    pub width: f32,
    /// Fingertip position along the approach, in the grasp frame (how far the tips reach past
    /// the contact line).
    pub depth: f32,
    /// The contacts on the −y and +y fingers.
    pub contacts: [Point3<f32>; 2],
    /// Outward surface normals at the contacts.
    pub contact_normals: [Vector3<f32>; 2],
    /// The object (cluster) label of the contact on the −y finger; `None` when that point is
    /// in no object. The contacts are the outermost scene points between the fingers, so they
    /// can be unclustered points even when the frame was built at a labelled point.
    pub object_id: Option<u32>,
    /// Scene points between the fingers.
    pub points_in_hand: u32,
    /// Which frame family produced the candidate.
    pub source: Source,
}

/// Why a hand placement was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rejection {
    /// Fingers or palm hit scene points or the table at every depth tried.
    Collided,
    /// Too few points between the fingers.
    Empty,
    /// The object is wider than the gripper opens (or narrower than it closes).
    OutOfRange,
    /// The approach is outside the requested cone.
    Approach,
    /// The grasp centre is outside the workspace.
    Workspace,
    /// The hand, at the grasp or on its approach from the pre-grasp, would pass through space
    /// the camera did not see empty (behind a surface, on a ray without depth, out of view).
    Unseen,
}

/// Depth of the surface patch under a finger pad whose normals make the contact normal.
const CONTACT_PATCH: f32 = 0.004;
/// A patch point faces a pad when its normal's component along the closing axis exceeds this.
const FACING: f32 = 0.2;

/// Reusable buffers of one worker.
#[derive(Debug, Default)]
pub struct Scratch {
    neighbours: Vec<u32>,
    local: Vec<(Vector3<f32>, u32)>,
}

/// Settings of a hand-placement check.
#[derive(Debug, Clone, Copy)]
pub struct PlacementParams {
    /// Fingertip depths to try, deepest first (grasp-frame x of the fingertips relative to the
    /// frame origin handed in).
    pub tips: [f32; 3],
    /// Fewest points between the fingers.
    pub min_points: u32,
    /// Margin kept between the object and the fingers' full opening.
    pub width_margin: f32,
    /// Clearance the hand keeps from the table.
    pub table_clearance: f32,
    /// The frame family the candidates are reported as.
    pub source: Source,
}

fn vec3(v: &Vector3<f32>) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

/// Takes the scene points the hand can touch into the hand frame (origin at `origin`, axes
/// `rotation`) once, for the placement checks of every fingertip depth in `tips`: only points
/// inside the box the hand sweeps over those depths and finger shifts are kept.
pub fn gather(
    scene: &GraspScene,
    gripper: &Gripper,
    origin: &Point3<f32>,
    rotation: &Rotation3<f32>,
    tips: &[f32; 3],
    scratch: &mut Scratch,
) {
    let (tip_lo, tip_hi) = tips
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &t| {
            (lo.min(t), hi.max(t))
        });
    let x_lo = tip_lo - gripper.finger_length - gripper.palm_depth;
    let x_hi = tip_hi;
    let y_half = (gripper.palm_length / 2.0)
        .max(gripper.max_width / 2.0 + gripper.finger_thickness)
        + gripper.max_width / 2.0;
    let z_half = (gripper.palm_width / 2.0).max(gripper.finger_width / 2.0);
    let centre_local = Vector3::new((x_lo + x_hi) / 2.0, 0.0, 0.0);
    let half = Vector3::new((x_hi - x_lo) / 2.0, y_half, z_half);
    let centre = origin + rotation * centre_local;
    scene.within(&centre, half.norm(), &mut scratch.neighbours);
    scratch.local.clear();
    let inverse = rotation.inverse();
    for &index in &scratch.neighbours {
        if let Some(p) = scene.points.get(index as usize) {
            let l = inverse * (p - origin);
            if l.z.abs() <= z_half && l.y.abs() <= y_half && l.x >= x_lo && l.x <= x_hi {
                scratch.local.push((l, index));
            }
        }
    }
}

/// The table as a solid whose top lies `clearance` above the fitted plane: the plane is
/// n·p + d = 0, so that top is n·p = clearance − d, through the point n·(clearance − d).
fn table_solid(plane: &Plane, clearance: f32) -> (HalfSpace, Pose) {
    (
        HalfSpace::new(vec3(&plane.normal)),
        Pose::from_translation(vec3(&(plane.normal.into_inner() * (clearance - plane.d)))),
    )
}

/// A hand's axes as parry's rotation.
fn parry_rotation(rotation: &Rotation3<f32>) -> Rot3 {
    let q = UnitQuaternion::from_rotation_matrix(rotation);
    Rot3::from_xyzw(q.i, q.j, q.k, q.w)
}

/// Whether the table blocks the hand at every depth whatever the finger shift: the part of the
/// palm that every shifted placement covers meets the table (less its clearance) at each tip.
/// A cheap test that spares gathering points for placements that cannot succeed.
pub fn table_blocks(
    scene: &GraspScene,
    gripper: &Gripper,
    origin: &Point3<f32>,
    rotation: &Rotation3<f32>,
    tips: &[f32; 3],
) -> bool {
    let Some(plane) = &scene.table else {
        return false;
    };
    let (half_space, table_pose) = table_solid(plane, 0.0);
    let hand_rotation = parry_rotation(rotation);
    let common = (gripper.palm_length - gripper.max_width) / 2.0;
    if common <= 0.0 {
        return false;
    }
    tips.iter().all(|&tip| {
        let (centre, half) = gripper.boxes(tip, gripper.max_width, 0.0).palm;
        let cuboid = Cuboid::new(Vec3::new(half.x, common, half.z));
        let centre_in_world = origin + rotation * centre;
        let pose = Pose::from_parts(vec3(&centre_in_world.coords), hand_rotation);
        parry3d::query::intersection_test(&pose, &cuboid, &table_pose, &half_space)
            .is_ok_and(|hit| hit.intersecting)
    })
}

/// Checks the hand at `origin` with axes `rotation` (columns x = approach, y = closing, z) over
/// the gathered points; returns the best placement or why there is none.
///
/// Fingertip depths are tried in order; at each, the closing region must hold
/// [`PlacementParams::min_points`], the span between the outermost points must fit the opening,
/// the hand centred on that span must be free of points and of the table, and `accept` (the
/// caller's checks, dearest last) must admit the candidate. The first depth that passes makes
/// the candidate. Otherwise the error is why the last depth with enough points failed
/// ([`Rejection::OutOfRange`], [`Rejection::Collided`] or `accept`'s reason), or
/// [`Rejection::Empty`] when none had enough. A span narrower than the gripper's `min_width`,
/// or than [`MIN_CONTACT_SPAN`] whatever the gripper, is out of range.
pub fn place(
    scene: &GraspScene,
    gripper: &Gripper,
    origin: &Point3<f32>,
    rotation: &Rotation3<f32>,
    params: &PlacementParams,
    scratch: &Scratch,
    accept: &dyn Fn(&Candidate) -> Result<(), Rejection>,
) -> Result<Candidate, Rejection> {
    let opening = gripper.max_width;
    let mut why = Rejection::Empty;
    let table = scene
        .table
        .as_ref()
        .map(|plane| table_solid(plane, params.table_clearance));
    let hand = HandPose {
        origin: *origin,
        rotation: *rotation,
        parry_rotation: parry_rotation(rotation),
    };
    for &tip in &params.tips {
        let closing = ClosingRegion::new(gripper.boxes(tip, opening, 0.0).closing);
        let span = closing.span(&scratch.local);
        if span.count < params.min_points {
            continue;
        }
        let width = span.high.0 - span.low.0;
        if width > opening - 2.0 * params.width_margin || width < narrowest(gripper) {
            why = Rejection::OutOfRange;
            continue;
        }
        // Centre the fingers on the object along the closing axis.
        let shift = (span.high.0 + span.low.0) / 2.0;
        let boxes = gripper.boxes(tip, opening, shift);
        let solids = [boxes.fingers[0], boxes.fingers[1], boxes.palm];
        if hand.hits_points(&solids, &scratch.local) || hand.hits_table(&solids, table.as_ref()) {
            why = Rejection::Collided;
            continue;
        }
        let (Some((a, _, object_id)), Some((b, _, _))) =
            (scene.point(span.low.1), scene.point(span.high.1))
        else {
            continue;
        };
        let contact_normals = contact_normals(scene, &scratch.local, &closing, &span, rotation);
        // The grasp frame is the checked hand's: centred between the fingers (y = shift) and on
        // their mid-plane (z = 0), at the contacts' depth along the approach. (The contacts'
        // own midpoint can sit off the mid-plane by up to half a finger width; a frame there
        // would move the hand away from where it was checked, into the table.)
        let midpoint = Point3::from((a.coords + b.coords) / 2.0);
        let x_of_mid = (rotation.inverse() * (midpoint - origin)).x;
        let centre = origin + rotation * Vector3::new(x_of_mid, shift, 0.0);
        let candidate = Candidate {
            world_from_grasp: Isometry3::from_parts(
                Translation3::from(centre.coords),
                UnitQuaternion::from_rotation_matrix(rotation),
            ),
            width,
            depth: tip - x_of_mid,
            contacts: [a, b],
            contact_normals,
            object_id,
            points_in_hand: span.count,
            source: params.source,
        };
        match accept(&candidate) {
            Ok(()) => return Ok(candidate),
            Err(reason) => why = reason,
        }
    }
    Err(why)
}

/// The narrowest span a placement holds: the gripper's smallest opening, and never less than
/// [`MIN_CONTACT_SPAN`] (contacts nearer together are one point of one surface, whose far side
/// the camera did not see).
fn narrowest(gripper: &Gripper) -> f32 {
    gripper.min_width.max(MIN_CONTACT_SPAN)
}

/// The closing region between the fingers at one fingertip depth, in the hand frame.
struct ClosingRegion {
    centre: Vector3<f32>,
    half: Vector3<f32>,
}

/// What the closing region holds: how many gathered points, and the outermost of them along
/// the closing axis on either side as (hand-frame y, scene index).
struct Span {
    count: u32,
    low: (f32, u32),
    high: (f32, u32),
}

impl ClosingRegion {
    /// The region from its (centre, half extents) box.
    fn new((centre, half): (Vector3<f32>, Vector3<f32>)) -> Self {
        Self { centre, half }
    }

    /// Whether the hand-frame point `l` lies inside or on the region.
    #[inline]
    fn contains(&self, l: &Vector3<f32>) -> bool {
        // parry's `Cuboid::contains_local_point` (outside when a coordinate is below −half or
        // above half), its axes tested z first: the fingers' width refuses most gathered points.
        let d = l - self.centre;
        let h = &self.half;
        !(d.z < -h.z || d.z > h.z || d.y < -h.y || d.y > h.y || d.x < -h.x || d.x > h.x)
    }

    /// The gathered points inside the region and the outermost ones (the first of equals).
    fn span(&self, local: &[(Vector3<f32>, u32)]) -> Span {
        let mut span = Span {
            count: 0,
            low: (f32::INFINITY, 0),
            high: (f32::NEG_INFINITY, 0),
        };
        for (l, index) in local {
            if self.contains(l) {
                span.count += 1;
                if l.y < span.low.0 {
                    span.low = (l.y, *index);
                }
                if l.y > span.high.0 {
                    span.high = (l.y, *index);
                }
            }
        }
        span
    }
}

/// A hand frame in the world, with its rotation as parry's for the table test.
struct HandPose {
    origin: Point3<f32>,
    rotation: Rotation3<f32>,
    parry_rotation: Rot3,
}

impl HandPose {
    /// Whether a gathered hand-frame point lies in one of the hand's `solids` (fingers and
    /// palm, as hand-frame centre and half extents).
    fn hits_points(
        &self,
        solids: &[(Vector3<f32>, Vector3<f32>); 3],
        local: &[(Vector3<f32>, u32)],
    ) -> bool {
        let cuboids = solids.map(|(_, half)| Cuboid::new(vec3(&half)));
        local.iter().any(|(l, _)| {
            solids
                .iter()
                .zip(&cuboids)
                .any(|((centre, _), cuboid)| cuboid.contains_local_point(vec3(&(l - centre))))
        })
    }

    /// Whether one of the hand's `solids` meets the table solid (a failed test counts as a
    /// hit); never without a table.
    fn hits_table(
        &self,
        solids: &[(Vector3<f32>, Vector3<f32>); 3],
        table: Option<&(HalfSpace, Pose)>,
    ) -> bool {
        let Some((half_space, table_pose)) = table else {
            return false;
        };
        solids.iter().any(|(centre, half)| {
            let cuboid = Cuboid::new(vec3(half));
            let centre_in_world = self.origin + self.rotation * centre;
            let pose = Pose::from_parts(vec3(&centre_in_world.coords), self.parry_rotation);
            parry3d::query::intersection_test(&pose, &cuboid, table_pose, half_space)
                .map_or(true, |hit| hit.intersecting)
        })
    }
}

/// The contact normals on the −y and +y pads. A contact's normal is the mean over the surface
/// patch the pad touches (points within a few millimetres of the outermost one) that faces that
/// pad, not one noisy point's. A single view often sees only one side: an unseen side takes the
/// mirror image of the seen one about the grasp's y–z plane (the symmetric-object assumption);
/// two unseen sides leave the normals tangent, which no friction closes.
fn contact_normals(
    scene: &GraspScene,
    local: &[(Vector3<f32>, u32)],
    closing: &ClosingRegion,
    span: &Span,
    rotation: &Rotation3<f32>,
) -> [Vector3<f32>; 2] {
    let closing_axis = rotation * Vector3::y();
    let (mut na, mut nb) = (Vector3::zeros(), Vector3::zeros());
    for (l, index) in local {
        if !closing.contains(l) {
            continue;
        }
        let Some(n) = scene.normals.get(*index as usize) else {
            continue;
        };
        let along = n.dot(&closing_axis);
        if l.y <= span.low.0 + CONTACT_PATCH && along < -FACING {
            na += n;
        }
        if l.y >= span.high.0 - CONTACT_PATCH && along > FACING {
            nb += n;
        }
    }
    let mirror = |n: &Vector3<f32>| n - closing_axis * (2.0 * n.dot(&closing_axis));
    match (na.try_normalize(1e-6), nb.try_normalize(1e-6)) {
        (Some(na), Some(nb)) => [na, nb],
        (Some(na), None) => [na, mirror(&na)],
        (None, Some(nb)) => [mirror(&nb), nb],
        (None, None) => [rotation * Vector3::z(), rotation * Vector3::z()],
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A 4 cm cube of points (2 mm grid) standing on the table at the origin.
    pub(crate) fn cube_scene() -> GraspScene {
        let mut points = Vec::new();
        let mut normals = Vec::new();
        let n = 20;
        let step = 0.04 / n as f32;
        for i in 0..=n {
            for j in 0..=n {
                let u = -0.02 + i as f32 * step;
                let v = -0.02 + j as f32 * step;
                // top (without its edges, which belong to the sides), ±x, ±y faces
                if i > 0 && i < n && j > 0 && j < n {
                    points.push(Point3::new(u, v, 0.04));
                    normals.push(Vector3::z());
                }
                for (sign, axis) in [(1.0, 0), (-1.0, 0), (1.0, 1), (-1.0, 1)] {
                    let h = 0.02 + v;
                    let p = if axis == 0 {
                        Point3::new(0.02 * sign, u, h)
                    } else {
                        Point3::new(u, 0.02 * sign, h)
                    };
                    points.push(p);
                    normals.push(if axis == 0 {
                        Vector3::x() * sign
                    } else {
                        Vector3::y() * sign
                    });
                }
            }
        }
        let labels = vec![Some(0); points.len()];
        let table = Plane {
            normal: Vector3::z_axis(),
            d: 0.0,
        };
        GraspScene::new(points, normals, labels, Some(table)).unwrap()
    }

    fn top_down() -> Rotation3<f32> {
        // x = -z (down), y = world x, z = x × y
        let x = -Vector3::z();
        let y = Vector3::x();
        Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, x.cross(&y)]))
    }

    fn params() -> PlacementParams {
        PlacementParams {
            tips: [0.03, 0.02, 0.01],
            min_points: 10,
            width_margin: 0.002,
            table_clearance: 0.002,
            source: Source::NormalAligned,
        }
    }

    /// Gathers the scene points for a top-down Franka Hand at `origin` and places it.
    fn place_top_down(
        scene: &GraspScene,
        origin: &Point3<f32>,
        params: &PlacementParams,
    ) -> Result<Candidate, Rejection> {
        let g = Gripper::franka_hand();
        let mut scratch = Scratch::default();
        gather(scene, &g, origin, &top_down(), &params.tips, &mut scratch);
        place(
            scene,
            &g,
            origin,
            &top_down(),
            params,
            &scratch,
            &|_| Ok(()),
        )
    }

    #[test]
    fn top_down_grasp_of_a_cube_is_found_and_centred() {
        let scene = cube_scene();
        let c = place_top_down(&scene, &Point3::new(0.005, 0.0, 0.04), &params()).unwrap();
        assert!((c.width - 0.04).abs() < 1e-5, "{}", c.width);
        // Centred on the cube along x (the closing axis), below the top face.
        let t = c.world_from_grasp.translation.vector;
        assert!(t.x.abs() < 1e-5 && t.z < 0.04, "{t:?}");
        // The palm stays above the table: the deepest tip that keeps it clear was taken.
        assert!(c.depth > 0.0);
        assert_eq!(c.contact_normals[0], -Vector3::x());
        assert_eq!(c.contact_normals[1], Vector3::x());
    }

    #[test]
    fn a_hand_beside_the_cube_is_empty_and_one_in_the_table_collides() {
        let scene = cube_scene();
        let beside = Point3::new(0.2, 0.0, 0.04);
        assert_eq!(
            place_top_down(&scene, &beside, &params()),
            Err(Rejection::Empty)
        );
        // Reaching 5 cm below the top face puts the fingertips under the table.
        let deep = PlacementParams {
            tips: [0.06, 0.055, 0.05],
            ..params()
        };
        assert_eq!(
            place_top_down(&scene, &Point3::new(0.0, 0.0, 0.04), &deep),
            Err(Rejection::Collided)
        );
    }

    #[test]
    fn one_face_between_the_fingers_is_out_of_range_whatever_the_gripper() {
        // A 4 cm square wall of points in the plane x = 0 (normals +x), 2 cm above the table;
        // a top-down hand closing along x holds the wall's points at one x: a span of 0.
        let mut points = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                points.push(Point3::new(
                    0.0,
                    -0.02 + 0.002 * i as f32,
                    0.02 + 0.002 * j as f32,
                ));
            }
        }
        let n = points.len();
        let table = Plane {
            normal: Vector3::z_axis(),
            d: 0.0,
        };
        let scene =
            GraspScene::new(points, vec![Vector3::x(); n], vec![Some(0); n], Some(table)).unwrap();
        let placed = place_top_down(&scene, &Point3::new(0.0, 0.0, 0.06), &params());
        assert_eq!(Gripper::franka_hand().min_width, 0.0);
        assert_eq!(placed, Err(Rejection::OutOfRange));
    }

    #[test]
    fn a_depth_the_caller_refuses_falls_through_to_the_next() {
        let scene = cube_scene();
        let g = Gripper::franka_hand();
        let origin = Point3::new(0.005, 0.0, 0.04);
        let mut scratch = Scratch::default();
        gather(
            &scene,
            &g,
            &origin,
            &top_down(),
            &params().tips,
            &mut scratch,
        );
        let deepest = place(
            &scene,
            &g,
            &origin,
            &top_down(),
            &params(),
            &scratch,
            &|_| Ok(()),
        )
        .unwrap();
        // Refusing the deepest depth gives the next one, shallower by the tips' 1 cm step.
        let shallow = |c: &Candidate| {
            if c.depth > deepest.depth - 0.005 {
                Err(Rejection::Unseen)
            } else {
                Ok(())
            }
        };
        let next = place(
            &scene,
            &g,
            &origin,
            &top_down(),
            &params(),
            &scratch,
            &shallow,
        )
        .unwrap();
        assert!(
            (deepest.depth - next.depth - 0.01).abs() < 1e-5,
            "{deepest:?} {next:?}"
        );
        let none = place(
            &scene,
            &g,
            &origin,
            &top_down(),
            &params(),
            &scratch,
            &|_| Err(Rejection::Unseen),
        );
        assert_eq!(none, Err(Rejection::Unseen));
    }

    #[test]
    fn the_hand_keeps_its_clearance_above_the_table() {
        // The cube's top is at 4 cm; a fingertip 3.7 cm below it stops 3 mm above the table
        // (clear of the 2 mm clearance), one 3.9 cm below it stops 1 mm above (too close).
        let scene = cube_scene();
        let origin = Point3::new(0.0, 0.0, 0.04);
        for (tip, clear) in [(0.037, true), (0.039, false)] {
            let at = PlacementParams {
                tips: [tip; 3],
                ..params()
            };
            let placed = place_top_down(&scene, &origin, &at);
            if clear {
                assert!(placed.is_ok(), "tip {tip}: {placed:?}");
            } else {
                assert_eq!(placed, Err(Rejection::Collided), "tip {tip}");
            }
        }
    }
}
