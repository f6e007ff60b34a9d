//! Grasp-quality features: what a learned scorer sees of one candidate, computed here and only
//! here, so that the values a model is trained on (exported through PlanGrasps'
//! `return_features`) and the values it is served are the same code's.
//!
//! Layout [`FEATURE_SPEC`] (`graspd-grasp-features/1`), [`FEATURE_LEN`] values a candidate:
//!
//! - **A crop of the depth view** around the hand, in the grasp frame, on a grid of
//!   [`GRID`] = 3 channels × 12 (approach, x) × 12 (closing, y) × 6 (z) cells, channel-major
//!   (index `((c·12 + ix)·12 + iy)·6 + iz`). The crop is scaled by the gripper, so another
//!   gripper needs no retraining: x spans from 1.5 finger lengths behind the fingertips to
//!   0.5 past them (the fingers, the palm's front, what is under the tips), y ± 0.75 of the largest
//!   opening (the fingers at full opening and beyond), z ± 0.25 of it. Each cell's centre is
//!   projected into the view: channel 0 is 1 where the measured surface passes through the
//!   cell (within half its largest side along the ray), channel 1 where the cell lies in front
//!   of the surface (seen empty), channel 2 where it is hidden behind the surface, on a pixel
//!   without depth, or out of view (unknown). Without a view every cell is unknown.
//! - **16 scalar terms** ([`SCALARS`]), in this order: width / largest opening; fingertip depth
//!   past the contacts / finger length; the analytic pre-score; the friction the contacts need
//!   (clamped to 2); ln(1 + points between the fingers) / 7; the approach against gravity
//!   (approach · down, down = −the table's normal, or −world z without a table); |closing axis ·
//!   up|; the grasp centre's height above the table / finger length; the lower fingertip's
//!   height above the table / finger length (heights clamped to [−1, 4], 4 without a table);
//!   |cos| between each contact normal and the closing axis (two terms); |viewing direction ·
//!   closing axis| and viewing direction · approach (the viewing direction from the camera to
//!   the grasp centre); and the candidate's [`Source`] one-hot (antipodal, normal-aligned,
//!   along-normal).

use graspd_geometry::DepthView;
use nalgebra::{Point3, Vector3};

use crate::candidate::{Candidate, Source};
use crate::gripper::Gripper;
use crate::metrics;
use crate::scene::GraspScene;

/// The layout version: a model's manifest must name this one.
pub const FEATURE_SPEC: &str = "graspd-grasp-features/1";

/// Channels × approach × closing × z cells of the crop.
pub const GRID: [usize; 4] = [3, 12, 12, 6];

/// Values of the crop.
pub const GRID_LEN: usize = GRID[0] * GRID[1] * GRID[2] * GRID[3];

/// Scalar terms after the crop.
pub const SCALARS: usize = 16;

/// Values per candidate.
pub const FEATURE_LEN: usize = GRID_LEN + SCALARS;

/// Crop extent along the approach, finger lengths: from the tips back, and past them.
const CROP_BEHIND: f32 = 1.5;
const CROP_AHEAD: f32 = 0.5;
/// Crop half extents across, in largest openings: closing axis and z.
const CROP_HALF_Y: f32 = 0.75;
const CROP_HALF_Z: f32 = 0.25;
/// Heights are clamped to this many finger lengths (and take it without a table).
const HEIGHT_CLAMP: f32 = 4.0;

/// What every candidate of a call shares: the scene, the gripper and the camera.
#[derive(Debug, Clone, Copy)]
pub struct FeatureContext<'a> {
    scene: &'a GraspScene,
    gripper: &'a Gripper,
    camera_in_world: Point3<f32>,
    /// The cell offsets of the crop in the grasp frame, before the fingertip depth shift.
    cell: Vector3<f32>,
    /// Half the largest cell side: the surface channel's tolerance along the ray.
    surface_tolerance: f32,
}

impl<'a> FeatureContext<'a> {
    /// The context of a call on `scene` for `gripper`, seen from `camera_in_world`.
    #[must_use]
    pub fn new(scene: &'a GraspScene, gripper: &'a Gripper, camera_in_world: Point3<f32>) -> Self {
        let (length, opening) = (gripper.finger_length, gripper.max_width);
        let cell = Vector3::new(
            (CROP_BEHIND + CROP_AHEAD) * length / GRID[1] as f32,
            2.0 * CROP_HALF_Y * opening / GRID[2] as f32,
            2.0 * CROP_HALF_Z * opening / GRID[3] as f32,
        );
        Self {
            scene,
            gripper,
            camera_in_world,
            cell,
            surface_tolerance: cell.max() / 2.0,
        }
    }

    /// The features of `candidate`, whose analytic pre-score is `prescore`, written into `out`
    /// ([`FEATURE_LEN`] values; a shorter `out` gets what fits).
    pub fn write(&self, candidate: &Candidate, prescore: f32, out: &mut [f32]) {
        let (grid, scalars) = out.split_at_mut(GRID_LEN.min(out.len()));
        self.crop(candidate, grid);
        for (slot, value) in scalars.iter_mut().zip(self.scalars(candidate, prescore)) {
            *slot = value;
        }
    }

    /// The features of several candidates, row-major.
    #[must_use]
    pub fn matrix<'c>(&self, rows: impl IntoIterator<Item = (&'c Candidate, f32)>) -> Vec<f32> {
        let mut out = Vec::new();
        for (candidate, prescore) in rows {
            let start = out.len();
            out.resize(start + FEATURE_LEN, 0.0);
            if let Some(row) = out.get_mut(start..) {
                self.write(candidate, prescore, row);
            }
        }
        out
    }

    /// The crop's three channels.
    fn crop(&self, candidate: &Candidate, grid: &mut [f32]) {
        grid.fill(0.0);
        let Some(view) = self.scene.view.as_ref() else {
            grid.get_mut(2 * GRID_LEN / 3..)
                .into_iter()
                .flatten()
                .for_each(|v| *v = 1.0);
            return;
        };
        let camera_from_grasp = view.camera_from_world() * candidate.world_from_grasp;
        let rotation = camera_from_grasp.rotation.to_rotation_matrix().into_inner();
        let origin = camera_from_grasp.translation.vector;
        let [_, nx, ny, nz] = GRID;
        let x0 = candidate.depth - CROP_BEHIND * self.gripper.finger_length;
        let y0 = -CROP_HALF_Y * self.gripper.max_width;
        let z0 = -CROP_HALF_Z * self.gripper.max_width;
        let plane = nx * ny * nz;
        for ix in 0..nx {
            let x = x0 + (ix as f32 + 0.5) * self.cell.x;
            for iy in 0..ny {
                let y = y0 + (iy as f32 + 0.5) * self.cell.y;
                for iz in 0..nz {
                    let z = z0 + (iz as f32 + 0.5) * self.cell.z;
                    let p = Point3::from(rotation * Vector3::new(x, y, z) + origin);
                    let channel = self.channel(view, &p);
                    if let Some(v) = grid.get_mut(channel * plane + (ix * ny + iy) * nz + iz) {
                        *v = 1.0;
                    }
                }
            }
        }
    }

    /// Which channel an optical-frame point marks: surface, free or unknown.
    fn channel(&self, view: &DepthView, p: &Point3<f32>) -> usize {
        match view.depth_at(p) {
            Some(depth) if depth > 0.0 => {
                if (p.z - depth).abs() <= self.surface_tolerance {
                    0
                } else if p.z < depth {
                    1
                } else {
                    2
                }
            }
            _ => 2,
        }
    }

    /// The scalar terms, in the order the module doc lists them.
    fn scalars(&self, c: &Candidate, prescore: f32) -> [f32; SCALARS] {
        let g = self.gripper;
        let rotation = c.world_from_grasp.rotation;
        let approach = rotation * Vector3::x();
        let closing = rotation * Vector3::y();
        let centre = Point3::from(c.world_from_grasp.translation.vector);
        let up = self
            .scene
            .table
            .map_or_else(Vector3::z, |plane| plane.normal.into_inner());
        let height = |p: &Point3<f32>| {
            self.scene.table.map_or(HEIGHT_CLAMP, |plane| {
                (plane.signed_distance(p) / g.finger_length).clamp(-1.0, HEIGHT_CLAMP)
            })
        };
        let tip_offset = g.max_width / 2.0 + g.finger_thickness / 2.0;
        let tips = [-1.0_f32, 1.0]
            .map(|side| c.world_from_grasp * Point3::new(c.depth, side * tip_offset, 0.0));
        let lowest_tip = height(&tips[0]).min(height(&tips[1]));
        let view = (centre - self.camera_in_world)
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::zeros);
        let source = match c.source {
            Source::Antipodal => 0,
            Source::NormalAligned => 1,
            Source::AlongNormal => 2,
        };
        let one_hot = |i: usize| if source == i { 1.0 } else { 0.0 };
        [
            c.width / g.max_width,
            c.depth / g.finger_length,
            prescore,
            metrics::friction_needed(&c.contacts, &c.contact_normals).clamp(0.0, 2.0),
            (c.points_in_hand as f32).ln_1p() / 7.0,
            -approach.dot(&up),
            closing.dot(&up).abs(),
            height(&centre),
            lowest_tip,
            c.contact_normals[0].dot(&closing).abs(),
            c.contact_normals[1].dot(&closing).abs(),
            view.dot(&closing).abs(),
            view.dot(&approach),
            one_hot(0),
            one_hot(1),
            one_hot(2),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspd_geometry::{Pinhole, Plane};
    use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion};

    /// A camera 0.5 m above the origin looking straight down at a flat floor (z = 0), and a
    /// candidate approaching straight down onto the floor with its tips at the floor.
    fn looking_down() -> (GraspScene, Candidate) {
        let k = Pinhole {
            width: 64,
            height: 64,
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 31.5,
        };
        // Optical z = world −z: a half turn about x.
        let world_from_camera = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.5),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI),
        );
        let view = DepthView::new(k, world_from_camera.inverse(), vec![0.5; 64 * 64]).unwrap();
        let mut scene = GraspScene::new(
            vec![Point3::origin()],
            vec![Vector3::z()],
            vec![Some(0)],
            Some(Plane::from_point_normal(
                &Point3::origin(),
                Vector3::z_axis(),
            )),
        )
        .unwrap();
        scene.view = Some(view);
        // Grasp x (approach) = world −z, y = world y.
        let rotation = UnitQuaternion::from_axis_angle(
            &Unit::new_normalize(Vector3::y()),
            std::f32::consts::FRAC_PI_2,
        );
        let candidate = Candidate {
            world_from_grasp: Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.01), rotation),
            width: 0.04,
            depth: 0.01,
            contacts: [Point3::new(0.0, -0.02, 0.01), Point3::new(0.0, 0.02, 0.01)],
            contact_normals: [-Vector3::y(), Vector3::y()],
            object_id: Some(0),
            points_in_hand: 30,
            source: Source::Antipodal,
        };
        (scene, candidate)
    }

    #[test]
    fn the_crop_sees_the_floor_under_the_tips_and_free_space_above() {
        let (scene, candidate) = looking_down();
        let gripper = Gripper::franka_hand();
        let camera = Point3::new(0.0, 0.0, 0.5);
        let context = FeatureContext::new(&scene, &gripper, camera);
        let mut f = vec![f32::NAN; FEATURE_LEN];
        context.write(&candidate, 0.7, &mut f);
        assert!(f.iter().all(|v| v.is_finite()));
        let [channels, nx, ny, nz] = GRID;
        let plane = nx * ny * nz;
        // Each cell is in exactly one channel.
        for cell in 0..plane {
            let sum: f32 = (0..channels).map(|c| f[c * plane + cell]).sum();
            assert_eq!(sum, 1.0, "cell {cell}");
        }
        // Along the approach (world down): the first rows (behind the tips, above the floor)
        // are free, the floor at z = 0 is surface, past it (under the floor) is hidden.
        let at = |c: usize, ix: usize| f[c * plane + (ix * ny + ny / 2) * nz + nz / 2];
        assert_eq!(at(1, 0), 1.0);
        let surface_rows: Vec<usize> = (0..nx).filter(|&ix| at(0, ix) == 1.0).collect();
        assert!(!surface_rows.is_empty() && surface_rows.iter().all(|&ix| ix >= 8));
        assert_eq!(at(2, nx - 1), 1.0);
        // Scalars: width, depth, pre-score, straight down, closing level, centre 1 cm up.
        let s = &f[GRID_LEN..];
        assert!((s[0] - 0.5).abs() < 1e-6);
        assert!((s[2] - 0.7).abs() < 1e-6);
        assert!((s[5] - 1.0).abs() < 1e-5, "approach · down = {}", s[5]);
        assert!(s[6] < 1e-5);
        assert!((s[7] - 0.01 / gripper.finger_length).abs() < 1e-4);
        assert!((s[12] - 1.0).abs() < 1e-4, "viewing along the approach");
        assert_eq!(&s[13..], &[1.0, 0.0, 0.0]);
    }

    #[test]
    fn without_a_view_everything_is_unknown_and_rows_are_independent() {
        let (mut scene, candidate) = looking_down();
        scene.view = None;
        let gripper = Gripper::franka_hand();
        let context = FeatureContext::new(&scene, &gripper, Point3::new(0.0, 0.0, 0.5));
        let m = context.matrix([(&candidate, 0.1), (&candidate, 0.2)]);
        assert_eq!(m.len(), 2 * FEATURE_LEN);
        assert!(m[..2 * GRID_LEN / 3].iter().all(|&v| v == 0.0));
        assert!(m[2 * GRID_LEN / 3..GRID_LEN].iter().all(|&v| v == 1.0));
        assert_eq!(m[..GRID_LEN], m[FEATURE_LEN..FEATURE_LEN + GRID_LEN]);
        assert!((m[GRID_LEN + 2] - 0.1).abs() < 1e-7);
        assert!((m[FEATURE_LEN + GRID_LEN + 2] - 0.2).abs() < 1e-7);
    }

    #[test]
    fn the_crop_scales_with_the_gripper() {
        // The same hand twice as large, the scene twice as far: the same crop.
        let (scene, candidate) = looking_down();
        let small = Gripper::franka_hand();
        let mut large = small.clone();
        large.finger_length *= 2.0;
        large.max_width *= 2.0;
        large.finger_thickness *= 2.0;
        let camera = Point3::new(0.0, 0.0, 0.5);
        let mut a = vec![0.0; FEATURE_LEN];
        FeatureContext::new(&scene, &small, camera).write(&candidate, 0.5, &mut a);
        let mut far = candidate.clone();
        far.depth *= 2.0;
        far.world_from_grasp.translation.vector.z *= 2.0;
        let mut b = vec![0.0; FEATURE_LEN];
        FeatureContext::new(&scene, &large, camera).write(&far, 0.5, &mut b);
        // The floor lies in the same rows, relative to the tips.
        let differ = a[..GRID_LEN]
            .iter()
            .zip(&b[..GRID_LEN])
            .filter(|(x, y)| x != y)
            .count();
        assert!(differ < GRID_LEN / 20, "{differ} cells differ");
    }
}
