//! Geometric value types shared by graspd's perception and grasp planning: [`Aabb`], an
//! axis-aligned box (workspaces, crop boxes, cluster bounds), [`Plane`], a plane with a unit
//! normal (the table), and [`DepthView`], what a depth frame observed (which space it saw free,
//! which its surfaces hide), and [`Cancel`], the token long stages stop on. Single precision, like the point clouds they describe; the frame is
//! whatever the value's name says (`workspace_in_world`).

mod cancel;
mod depth_view;

pub use cancel::Cancel;
pub use depth_view::{DepthView, Pinhole, Seen};

use nalgebra::{Point3, Unit, Vector3};

/// An axis-aligned box, as its two corners, in the frame its name says (`workspace_in_world`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// The corner with the smallest coordinates.
    pub min: Point3<f32>,
    /// The corner with the largest coordinates.
    pub max: Point3<f32>,
}

impl Aabb {
    /// The box spanned by two opposite corners, in either order.
    ///
    /// ```
    /// use graspd_geometry::Aabb;
    /// use nalgebra::Point3;
    /// let b = Aabb::from_corners(Point3::new(1.0, 0.0, 2.0), Point3::new(0.0, 1.0, 0.0));
    /// assert_eq!(b.min, Point3::new(0.0, 0.0, 0.0));
    /// assert!(b.contains(&Point3::new(0.5, 0.5, 1.0)));
    /// ```
    #[must_use]
    pub fn from_corners(a: Point3<f32>, b: Point3<f32>) -> Self {
        Self {
            min: a.inf(&b),
            max: a.sup(&b),
        }
    }

    /// The smallest box holding all `points`; `None` when there are none.
    #[must_use]
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a Point3<f32>>) -> Option<Self> {
        let mut it = points.into_iter();
        let first = *it.next()?;
        let mut b = Self {
            min: first,
            max: first,
        };
        for p in it {
            b.min = b.min.inf(p);
            b.max = b.max.sup(p);
        }
        Some(b)
    }

    /// Whether `p` lies inside or on the box (every comparison inclusive; a NaN coordinate is
    /// outside).
    #[must_use]
    #[inline]
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        p.x >= self.min.x
            && p.x <= self.max.x
            && p.y >= self.min.y
            && p.y <= self.max.y
            && p.z >= self.min.z
            && p.z <= self.max.z
    }

    /// The centre of the box.
    #[must_use]
    pub fn center(&self) -> Point3<f32> {
        nalgebra::center(&self.min, &self.max)
    }

    /// Edge lengths along x, y, z.
    #[must_use]
    pub fn extents(&self) -> Vector3<f32> {
        self.max - self.min
    }
}

/// A plane `normal · p + d = 0` with a unit normal.
///
/// ```
/// use graspd_geometry::Plane;
/// use nalgebra::{Point3, Vector3};
/// let table = Plane::from_point_normal(&Point3::new(0.0, 0.0, 0.1), Vector3::z_axis());
/// assert!((table.signed_distance(&Point3::new(0.3, -0.2, 0.25)) - 0.15).abs() < 1e-6);
/// assert!(table.flipped().signed_distance(&Point3::origin()) > 0.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal; for the table it points to the side the camera is on (up).
    pub normal: Unit<Vector3<f32>>,
    /// Offset: `normal · p + d = 0` for points `p` on the plane.
    pub d: f32,
}

impl Plane {
    /// The plane through `point` with unit `normal`.
    #[must_use]
    pub fn from_point_normal(point: &Point3<f32>, normal: Unit<Vector3<f32>>) -> Self {
        Self {
            normal,
            d: -normal.dot(&point.coords),
        }
    }

    /// Signed distance of `p` from the plane: positive on the side the normal points to.
    #[must_use]
    #[inline]
    pub fn signed_distance(&self, p: &Point3<f32>) -> f32 {
        self.normal.dot(&p.coords) + self.d
    }

    /// The same plane with the normal reversed.
    #[must_use]
    pub fn flipped(&self) -> Self {
        Self {
            normal: -self.normal,
            d: -self.d,
        }
    }
}
