//! The scene a planner works on: object points with normals and object labels, the table plane,
//! the depth view that says which space the camera saw empty, and a kd-tree over the points for
//! neighbourhood queries. All in the world frame.

use graspd_geometry::{DepthView, Plane};
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use nalgebra::{Point3, Vector3};

/// A segmented scene ready for grasp sampling.
pub struct GraspScene {
    /// Object points (table removed), world frame.
    pub points: Vec<Point3<f32>>,
    /// Unit outward normals, one per point.
    pub normals: Vec<Vector3<f32>>,
    /// Object (cluster) id per point; `None` for a point in no object.
    pub labels: Vec<Option<u32>>,
    /// The table, kept as an obstacle; its normal points up, away from the table's underside.
    pub table: Option<Plane>,
    /// Indices of the points candidates are drawn from (a target object); `None`: all.
    pub sample_from: Option<Vec<u32>>,
    /// What the camera observed: with a view, a hand (and its approach) must lie in the space
    /// it saw empty ([`crate::visibility`]); `None`: unchecked.
    pub view: Option<DepthView>,
    tree: Option<ImmutableKdTree<f32, u32, 3, 32>>,
}

impl std::fmt::Debug for GraspScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraspScene")
            .field("points", &self.points.len())
            .field("table", &self.table)
            .field("view", &self.view.as_ref().map(DepthView::pinhole))
            .finish_non_exhaustive()
    }
}

/// A scene that cannot be planned on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SceneError {
    /// Points, normals and labels differ in length.
    #[error("scene: {points} points but {normals} normals and {labels} labels")]
    Lengths {
        /// Length of `points`.
        points: usize,
        /// Length of `normals`.
        normals: usize,
        /// Length of `labels`.
        labels: usize,
    },
}

impl GraspScene {
    /// A scene from object points, their unit outward normals and object labels (`None`: in no
    /// object, as perception's `Scene::labels` has them), and the table if any; no depth view
    /// (set [`GraspScene::view`] to check what the camera saw).
    ///
    /// # Errors
    /// [`SceneError::Lengths`] when points, normals and labels differ in length.
    pub fn new(
        points: Vec<Point3<f32>>,
        normals: Vec<Vector3<f32>>,
        labels: Vec<Option<u32>>,
        table: Option<Plane>,
    ) -> Result<Self, SceneError> {
        if points.len() != normals.len() || points.len() != labels.len() {
            return Err(SceneError::Lengths {
                points: points.len(),
                normals: normals.len(),
                labels: labels.len(),
            });
        }
        let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = (!coords.is_empty()).then(|| ImmutableKdTree::new_from_slice(&coords));
        Ok(Self {
            points,
            normals,
            labels,
            table,
            sample_from: None,
            view: None,
            tree,
        })
    }

    /// Indices of the points within `radius` of `centre`, unsorted.
    pub fn within(&self, centre: &Point3<f32>, radius: f32, out: &mut Vec<u32>) {
        out.clear();
        let Some(tree) = &self.tree else { return };
        let found = tree
            .within_unsorted::<SquaredEuclidean>(&[centre.x, centre.y, centre.z], radius * radius);
        out.extend(found.iter().map(|n| n.item));
    }

    /// The point, its normal and its object label at an index; `None` past the end.
    pub fn point(&self, index: u32) -> Option<(Point3<f32>, Vector3<f32>, Option<u32>)> {
        let i = index as usize;
        Some((
            *self.points.get(i)?,
            *self.normals.get(i)?,
            *self.labels.get(i)?,
        ))
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no object points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}
