//! What one depth frame observed: a pinhole camera, where it stood, and the depth it measured
//! per pixel. Along a pixel's ray the space in front of the measured surface was seen empty;
//! the surface hides everything behind it, and a pixel without depth (out of range, a stereo
//! shadow) says nothing about any point of its ray. [`DepthView::seen`] answers which of these a
//! point is, so that a planner can keep a hand in space the camera saw free.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// Pinhole intrinsics, pixels. The optical frame has x right, y down, z forward; the
/// camera-frame point (x, y, z) projects to column `fx·x/z + cx`, row `fy·y/z + cy`, and a
/// pixel's centre sits at whole coordinates (as a depth image is deprojected).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point, column.
    pub cx: f32,
    /// Principal point, row.
    pub cy: f32,
}

impl Pinhole {
    /// Whether the intrinsics can project: a non-empty image, finite positive focal lengths, a
    /// finite principal point.
    #[must_use]
    pub fn is_valid(&self) -> bool {
        self.width > 0
            && self.height > 0
            && self.fx.is_finite()
            && self.fx > 0.0
            && self.fy.is_finite()
            && self.fy > 0.0
            && self.cx.is_finite()
            && self.cy.is_finite()
    }

    /// Pixels in the image.
    #[must_use]
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The pixel (`row × width + column`) whose centre is nearest to where the camera-frame
    /// point `p` projects; `None` for a point not in front of the camera or outside the image.
    ///
    /// ```
    /// use graspd_geometry::Pinhole;
    /// use nalgebra::Point3;
    /// let k = Pinhole { width: 4, height: 3, fx: 100.0, fy: 100.0, cx: 1.5, cy: 1.0 };
    /// // Column 100·0.01/0.5 + 1.5 = 3.5 rounds up past the last column; 3.4 is column 3.
    /// assert_eq!(k.pixel(&Point3::new(0.0095, 0.0, 0.5)), Some(4 + 3));
    /// assert_eq!(k.pixel(&Point3::new(0.01, 0.0, 0.5)), None);
    /// assert_eq!(k.pixel(&Point3::new(0.0, 0.0, -0.5)), None);
    /// ```
    #[must_use]
    #[inline]
    pub fn pixel(&self, p: &Point3<f32>) -> Option<usize> {
        if p.z.is_nan() || p.z <= 0.0 {
            return None;
        }
        let inverse = 1.0 / p.z;
        // Nearest centre: floor of the coordinate plus a half, refused below 0 before the
        // (truncating) cast.
        let u = self.fx * p.x * inverse + self.cx + 0.5;
        let v = self.fy * p.y * inverse + self.cy + 0.5;
        if !(u >= 0.0 && v >= 0.0 && u < self.width as f32 && v < self.height as f32) {
            return None;
        }
        let (column, row) = (
            (u as u32).min(self.width - 1),
            (v as u32).min(self.height - 1),
        );
        Some(row as usize * self.width as usize + column as usize)
    }
}

/// What a [`DepthView`] says of a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Seen {
    /// In front of the surface measured at its pixel (or behind it by no more than the margin):
    /// space the camera saw empty.
    Free,
    /// Behind the measured surface by more than the margin: the surface hides it.
    Hidden,
    /// On the ray of a pixel without depth: nothing is known of it.
    NoDepth,
    /// Outside the image, or not in front of the camera: the camera did not look there.
    OutOfView,
}

/// A depth frame as evidence of free space: intrinsics, the camera's pose and the depth per
/// pixel (metres along the optical axis; 0 for none).
///
/// ```
/// use graspd_geometry::{DepthView, Pinhole, Seen};
/// use nalgebra::{Isometry3, Point3};
/// // One pixel looking down +z at a surface 1 m away.
/// let k = Pinhole { width: 1, height: 1, fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0 };
/// let view = DepthView::new(k, Isometry3::identity(), vec![1.0]).unwrap();
/// assert_eq!(view.seen(&Point3::new(0.0, 0.0, 0.9), 0.01), Seen::Free);
/// assert_eq!(view.seen(&Point3::new(0.0, 0.0, 1.005), 0.01), Seen::Free);
/// assert_eq!(view.seen(&Point3::new(0.0, 0.0, 1.1), 0.01), Seen::Hidden);
/// assert_eq!(view.seen(&Point3::new(3.0, 0.0, 1.0), 0.01), Seen::OutOfView);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DepthView {
    pinhole: Pinhole,
    camera_from_world: Isometry3<f32>,
    /// `camera_from_world`'s rotation as a matrix (a point costs 9 multiplies, not a
    /// quaternion's 15).
    rotation: Matrix3<f32>,
    depth: Vec<f32>,
}

impl DepthView {
    /// A view from intrinsics, the camera's pose and one depth per pixel, row-major, metres
    /// along the optical axis; a depth that is not finite and positive means none. `None` when
    /// the intrinsics cannot project or `depth` is not one value a pixel.
    #[must_use]
    pub fn new(
        pinhole: Pinhole,
        camera_from_world: Isometry3<f32>,
        mut depth: Vec<f32>,
    ) -> Option<Self> {
        if !pinhole.is_valid() || depth.len() != pinhole.pixel_count() {
            return None;
        }
        for z in &mut depth {
            if !(z.is_finite() && *z > 0.0) {
                *z = 0.0;
            }
        }
        Some(Self {
            pinhole,
            rotation: camera_from_world.rotation.to_rotation_matrix().into_inner(),
            camera_from_world,
            depth,
        })
    }

    /// The intrinsics.
    #[must_use]
    pub fn pinhole(&self) -> &Pinhole {
        &self.pinhole
    }

    /// The camera's pose: world coordinates into the optical frame.
    #[must_use]
    pub fn camera_from_world(&self) -> &Isometry3<f32> {
        &self.camera_from_world
    }

    /// Depth per pixel, row-major, metres (0: none).
    #[must_use]
    pub fn depth(&self) -> &[f32] {
        &self.depth
    }

    /// A world point in the optical frame.
    #[must_use]
    #[inline]
    pub fn to_camera(&self, point_in_world: &Point3<f32>) -> Point3<f32> {
        Point3::from(
            self.rotation * point_in_world.coords + self.camera_from_world.translation.vector,
        )
    }

    /// A world direction in the optical frame.
    #[must_use]
    #[inline]
    pub fn direction_to_camera(&self, direction_in_world: &Vector3<f32>) -> Vector3<f32> {
        self.rotation * direction_in_world
    }

    /// The depth measured on the pixel an optical-frame point projects to: `None` out of view,
    /// `Some(0.0)` on a pixel without depth.
    #[must_use]
    #[inline]
    pub fn depth_at(&self, point_in_camera: &Point3<f32>) -> Option<f32> {
        self.pinhole
            .pixel(point_in_camera)
            .and_then(|pixel| self.depth.get(pixel))
            .copied()
    }

    /// What the view says of a world point, allowing it `margin` metres (along the optical
    /// axis) behind the measured surface.
    #[must_use]
    #[inline]
    pub fn seen(&self, point_in_world: &Point3<f32>, margin: f32) -> Seen {
        self.seen_in_camera(&self.to_camera(point_in_world), margin)
    }

    /// What the view says of an optical-frame point, allowing it `margin` metres behind the
    /// surface measured at the pixel it projects to.
    #[must_use]
    #[inline]
    pub fn seen_in_camera(&self, point_in_camera: &Point3<f32>, margin: f32) -> Seen {
        let Some(depth) = self.depth_at(point_in_camera) else {
            return Seen::OutOfView;
        };
        if depth == 0.0 {
            Seen::NoDepth
        } else if point_in_camera.z > depth + margin {
            Seen::Hidden
        } else {
            Seen::Free
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn pinhole() -> Pinhole {
        Pinhole {
            width: 64,
            height: 48,
            fx: 50.0,
            fy: 40.0,
            cx: 31.5,
            cy: 24.0,
        }
    }

    #[test]
    fn pixels_are_the_nearest_centres_of_the_projection() {
        let k = pinhole();
        for (column, row, z) in [(0_u32, 0_u32, 0.5_f32), (63, 47, 2.0), (10, 30, 1.0)] {
            // The deprojection of a pixel centre, nudged by less than half a pixel.
            let x = (column as f32 + 0.3 - k.cx) / k.fx * z;
            let y = (row as f32 - 0.4 - k.cy) / k.fy * z;
            assert_eq!(
                k.pixel(&Point3::new(x, y, z)),
                Some((row * k.width + column) as usize)
            );
        }
        // Half a pixel past the first and last columns is out of the image.
        let z = 1.0;
        let before = (-0.51 - k.cx) / k.fx * z;
        let after = (63.51 - k.cx) / k.fx * z;
        assert_eq!(k.pixel(&Point3::new(before, 0.0, z)), None);
        assert_eq!(k.pixel(&Point3::new(after, 0.0, z)), None);
        assert_eq!(k.pixel(&Point3::new(0.0, 0.0, 0.0)), None);
        assert_eq!(k.pixel(&Point3::new(0.0, 0.0, f32::NAN)), None);
        assert_eq!(k.pixel(&Point3::new(f32::NAN, 0.0, 1.0)), None);
    }

    #[test]
    fn free_hidden_no_depth_and_out_of_view_in_a_posed_camera() {
        // A camera 1 m above the world origin looking straight down at a floor (depth 1 m),
        // but for one pixel that measured nothing.
        let k = pinhole();
        let world_from_camera = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI),
        );
        let mut depth = vec![1.0; k.pixel_count()];
        let hole = k
            .pixel(&Point3::new(0.0, 0.0, 1.0))
            .expect("the optical axis is in the image");
        depth[hole] = 0.0;
        depth[0] = f32::NAN;
        let view = DepthView::new(k, world_from_camera.inverse(), depth).unwrap();
        assert_eq!(view.depth()[0], 0.0);
        let margin = 0.005;
        let at = |x: f32, y: f32, z: f32| view.seen(&Point3::new(x, y, z), margin);
        assert_eq!(at(0.1, 0.05, 0.2), Seen::Free);
        assert_eq!(at(0.1, 0.05, -0.004), Seen::Free);
        assert_eq!(at(0.1, 0.05, -0.006), Seen::Hidden);
        assert_eq!(at(0.0, 0.0, 0.5), Seen::NoDepth);
        assert_eq!(at(0.0, 0.0, -0.5), Seen::NoDepth);
        assert_eq!(at(2.0, 0.0, 0.0), Seen::OutOfView);
        // Above the camera is behind it.
        assert_eq!(at(0.0, 0.0, 1.5), Seen::OutOfView);
        assert_eq!(view.to_camera(&Point3::new(0.0, 0.0, 0.0)).z, 1.0);
        assert!((view.direction_to_camera(&-Vector3::z()) - Vector3::z()).norm() < 1e-6);
    }

    #[test]
    fn a_view_needs_one_depth_a_pixel_and_usable_intrinsics() {
        let k = pinhole();
        assert!(DepthView::new(k, Isometry3::identity(), vec![1.0; 3]).is_none());
        let flat = Pinhole { fx: 0.0, ..k };
        assert!(DepthView::new(flat, Isometry3::identity(), vec![1.0; k.pixel_count()]).is_none());
        assert!(DepthView::new(k, Isometry3::identity(), vec![1.0; k.pixel_count()]).is_some());
    }
}
