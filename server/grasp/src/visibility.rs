//! Whether a hand lies in space the camera saw empty. Unknown space is not free space: a depth
//! frame shows the space in front of each measured surface, and nothing behind it. A grasp
//! whose finger sits behind the visible surface (the far side of an object whose back the
//! camera never saw, the inside of a mug seen from the side) or whose approach from the
//! pre-grasp passes through hidden space (behind an obstacle in the way) is refused.
//!
//! The hand is checked as it moves: its fingers and palm, opened as the placement check opened
//! them, each swept from the pre-grasp to the grasp along the approach. The approach is the
//! boxes' own x axis, so each swept box is the box lengthened backwards by the approach
//! distance, still a box. A box holds a hidden point only if it holds one on a face turned away
//! from the camera: the ray from the camera through a hidden point leaves the box through such
//! a face, farther along the ray and on the same pixel, so hidden too. The check therefore
//! samples those faces only, on a grid [`VisibilityParams::spacing`] apart, and asks the
//! [`DepthView`] about each sample. An obstacle the camera saw in the way is caught as well:
//! what lies behind it along the rays through it is hidden, and some of it is inside the box.
//!
//! Every sample must be [`Seen::Free`]: one behind the measured surface by more than the margin,
//! on a pixel without depth or out of the image makes the hand unseen (the view has already
//! closed the short gaps of a stereo shadow; see `graspd_perception::depth_view`). The space
//! between a finger and its contact need not have been seen: a plate lying flat or a wall seen
//! from one face always hides the far side of its edge, and fingers in seen free space close on
//! whatever lies between them (checking that space too left no grasp of a 14 mm plate lying
//! flat, and none across a 6 mm one standing).

use graspd_geometry::{DepthView, Seen};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use crate::candidate::Candidate;
use crate::gripper::Gripper;

/// How the visibility of a hand is checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisibilityParams {
    /// How far a sample may lie behind the surface measured at its pixel (metres along the
    /// optical axis) and still count as seen: depth noise and quantisation (under 2 mm at the
    /// D435's 0.5–0.7 m), and the millimetre or so a hand box may overlap the true surface when
    /// the collision check met voxel centroids a little inside it.
    pub margin: f32,
    /// Distance between samples on the swept boxes' faces, metres: half the thinnest part of a
    /// hand (a Franka finger is 10 mm across), so every face gets at least three rows, and about
    /// the scene's voxel (4 mm), the smallest obstacle the collision check resolves. At the
    /// protocol's 0.5–0.7 m that is 3 to 4 pixels between samples.
    pub spacing: f32,
}

impl Default for VisibilityParams {
    fn default() -> Self {
        Self {
            margin: 0.003,
            spacing: 0.005,
        }
    }
}

/// What `view` says of the first sample of the hand of `candidate` that it does not see free,
/// the hand opened to the gripper's full opening (as the placement checked it) and swept from
/// `approach_distance` metres back along the approach (the pre-grasp) to the grasp; `None` when
/// the whole sweep lies in space the camera saw empty.
#[must_use]
pub fn unseen(
    view: &DepthView,
    gripper: &Gripper,
    candidate: &Candidate,
    approach_distance: f32,
    params: &VisibilityParams,
) -> Option<Seen> {
    let camera_from_grasp: Isometry3<f32> = view.camera_from_world() * candidate.world_from_grasp;
    let pose = BoxPose {
        rotation: camera_from_grasp.rotation.to_rotation_matrix().into_inner(),
        translation: camera_from_grasp.translation.vector,
    };
    let boxes = gripper.boxes(candidate.depth, gripper.max_width, 0.0);
    // Fingers first: they go deepest, beside and behind the object, where the hidden space is.
    [boxes.fingers[0], boxes.fingers[1], boxes.palm]
        .into_iter()
        .find_map(|(centre, half)| {
            let back = approach_distance.max(0.0) / 2.0;
            let swept_centre = centre - Vector3::x() * back;
            let swept_half = half + Vector3::x() * back;
            pose.unseen(view, &swept_centre, &swept_half, params)
        })
}

/// The grasp frame in the camera's optical frame.
struct BoxPose {
    rotation: Matrix3<f32>,
    translation: Vector3<f32>,
}

impl BoxPose {
    /// The first sample on the faces turned away from the camera of the grasp-frame box
    /// (`centre`, half extents `half`) that the view does not see free.
    fn unseen(
        &self,
        view: &DepthView,
        centre: &Vector3<f32>,
        half: &Vector3<f32>,
        params: &VisibilityParams,
    ) -> Option<Seen> {
        let centre = Point3::from(self.rotation * centre + self.translation);
        let axes = [
            self.rotation.column(0) * half.x,
            self.rotation.column(1) * half.y,
            self.rotation.column(2) * half.z,
        ];
        let [ax, ay, az] = axes;
        // Each face: its outward half axis and the two half axes that span it.
        let faces = [(ax, ay, az), (ay, az, ax), (az, ax, ay)];
        for (normal, u, v) in faces {
            for outward in [normal, -normal] {
                let face = centre + outward;
                // The camera (the origin) on the inner side of the face's plane: it looks at
                // the face from behind. A face seen edge-on adds nothing its neighbours miss.
                if face.coords.dot(&outward) <= 0.0 {
                    continue;
                }
                if let Some(seen) = face_unseen(view, &face, &u, &v, params) {
                    return Some(seen);
                }
            }
        }
        None
    }
}

/// The first sample of the face centred at `face` spanning ±`u`, ±`v` (camera frame) that the
/// view does not see free.
fn face_unseen(
    view: &DepthView,
    face: &Point3<f32>,
    u: &Vector3<f32>,
    v: &Vector3<f32>,
    params: &VisibilityParams,
) -> Option<Seen> {
    let steps = |half: &Vector3<f32>| {
        let n = (2.0 * half.norm() / params.spacing.max(1e-4)).ceil();
        (n.min(10_000.0) as usize).max(1)
    };
    let (nu, nv) = (steps(u), steps(v));
    let (du, dv) = (u * (2.0 / nu as f32), v * (2.0 / nv as f32));
    let corner = face - u - v;
    for i in 0..=nu {
        let row = corner + du * i as f32;
        for j in 0..=nv {
            match view.seen_in_camera(&(row + dv * j as f32), params.margin) {
                Seen::Free => {}
                other => return Some(other),
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candidate::Source;
    use graspd_geometry::Pinhole;
    use nalgebra::{Rotation3, Translation3, UnitQuaternion};

    /// A horizontal slab's top face: x from, x to, y from, y to, height of the top (metres).
    type Slab = (f32, f32, f32, f32, f32);

    /// The 4 cm cube at the origin, as its top face.
    const CUBE: Slab = (-0.02, 0.02, -0.02, 0.02, 0.04);

    /// A camera 0.6 m straight above the origin looking down (1 mm pixels at the table), and
    /// the depth it measures of the table (z = 0) and of the top faces of `slabs` (seen from
    /// straight above, the tops are what hides the space below).
    fn view(slabs: &[Slab]) -> DepthView {
        let k = Pinhole {
            width: 600,
            height: 600,
            fx: 600.0,
            fy: 600.0,
            cx: 299.5,
            cy: 299.5,
        };
        let height = 0.6;
        let world_from_camera = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, height),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI),
        );
        let mut depth = Vec::with_capacity(k.pixel_count());
        for row in 0..k.height {
            for column in 0..k.width {
                // The ray's slopes; the camera's x is world x, its y is world −y.
                let sx = (column as f32 - k.cx) / k.fx;
                let sy = (row as f32 - k.cy) / k.fy;
                let mut z = height;
                for &(x0, x1, y0, y1, top) in slabs {
                    let (x, y) = (sx * (height - top), -sy * (height - top));
                    if x >= x0 && x <= x1 && y >= y0 && y <= y1 {
                        z = z.min(height - top);
                    }
                }
                depth.push(z);
            }
        }
        DepthView::new(k, world_from_camera.inverse(), depth).unwrap()
    }

    /// A 4 cm grasp at `centre` approaching along `approach`, closing along `closing`, the
    /// fingertips 1 cm past the contacts.
    fn grasp(approach: Vector3<f32>, closing: Vector3<f32>, centre: Point3<f32>) -> Candidate {
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
            approach,
            closing,
            approach.cross(&closing),
        ]));
        Candidate {
            world_from_grasp: Isometry3::from_parts(
                Translation3::from(centre.coords),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
            width: 0.04,
            depth: 0.01,
            contacts: [centre - closing * 0.02, centre + closing * 0.02],
            contact_normals: [-closing, closing],
            object_id: Some(0),
            points_in_hand: 100,
            source: Source::Antipodal,
        }
    }

    fn top_down(centre: Point3<f32>) -> Candidate {
        grasp(-Vector3::z(), Vector3::x(), centre)
    }

    fn check(view: &DepthView, candidate: &Candidate, approach_distance: f32) -> Option<Seen> {
        let params = VisibilityParams::default();
        unseen(
            view,
            &Gripper::franka_hand(),
            candidate,
            approach_distance,
            &params,
        )
    }

    #[test]
    fn a_hand_beside_a_cube_seen_from_above_is_seen() {
        let view = view(&[CUBE]);
        assert_eq!(
            check(&view, &top_down(Point3::new(0.0, 0.0, 0.03)), 0.1),
            None
        );
        // Lower, the fingertips reach under the table: hidden behind it.
        let low = top_down(Point3::new(0.0, 0.0, 0.005));
        assert_eq!(check(&view, &low, 0.1), Some(Seen::Hidden));
    }

    #[test]
    fn a_finger_inside_the_cube_is_hidden() {
        // Centred on the cube's edge: the −x finger spans x ∈ [−0.02, −0.01], inside the cube
        // below its top face.
        let view = view(&[CUBE]);
        let on_edge = top_down(Point3::new(0.03, 0.0, 0.03));
        assert_eq!(check(&view, &on_edge, 0.1), Some(Seen::Hidden));
    }

    #[test]
    fn an_obstacle_on_the_approach_path_is_caught_by_the_sweep() {
        // A side grasp approaching along +x: at the grasp the palm spans x ∈ [−0.095, −0.035]
        // and z ∈ [0.003, 0.071]; the bar (x ∈ [−0.16, −0.13], 5 cm up) is clear of it and in
        // the palm's path from the pre-grasp 10 cm back.
        let side = grasp(Vector3::x(), Vector3::y(), Point3::new(0.0, 0.0, 0.037));
        let bar = (-0.16, -0.13, -0.1, 0.1, 0.05);
        let barred = view(&[CUBE, bar]);
        assert_eq!(check(&view(&[CUBE]), &side, 0.1), None);
        assert_eq!(check(&barred, &side, 0.0), None);
        assert_eq!(check(&barred, &side, 0.1), Some(Seen::Hidden));
        // The approach is a parameter: 5 cm stops short of the bar.
        assert_eq!(check(&barred, &side, 0.03), None);
    }

    #[test]
    fn a_hand_out_of_the_image_is_out_of_view() {
        let view = view(&[CUBE]);
        let far = top_down(Point3::new(0.4, 0.0, 0.03));
        assert_eq!(check(&view, &far, 0.1), Some(Seen::OutOfView));
    }
}
