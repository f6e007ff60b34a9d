//! A kd-tree over a point cloud (kiddo's immutable tree) with the queries perception and the
//! grasp planner need: k nearest neighbours, points within a radius, points inside a box.
//! Items are indices into the slice the index was built from.

use std::num::NonZero;

use graspd_geometry::{Aabb, Cancel};
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use nalgebra::Point3;

type Tree = ImmutableKdTree<f32, u32, 3, 32>;

/// A static kd-tree over points; query results are indices into the points it was built from.
#[derive(Clone)]
pub struct PointIndex {
    tree: Option<Tree>,
    len: usize,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex")
            .field("len", &self.len)
            .finish()
    }
}

/// One neighbour found by [`PointIndex::nearest_n`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the point in the indexed slice.
    pub index: u32,
    /// Squared Euclidean distance to the query, m².
    pub distance_squared: f32,
}

impl PointIndex {
    /// Builds the index over `points` (at most `u32::MAX` of them; perception's clouds are
    /// bounded by [`crate::MAX_INPUT_POINTS`]).
    #[must_use]
    pub fn new(points: &[Point3<f32>]) -> Self {
        let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        Self::from_coords(&coords)
    }

    /// Builds the index over raw coordinates.
    #[must_use]
    pub fn from_coords(coords: &[[f32; 3]]) -> Self {
        let tree = if coords.is_empty() {
            None
        } else {
            Some(Tree::new_from_slice(coords))
        };
        Self {
            tree,
            len: coords.len(),
        }
    }

    /// Points indexed.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the index holds no point.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The `k` points nearest `query`, nearest first (the query point itself included when it
    /// is indexed).
    #[must_use]
    pub fn nearest_n(&self, query: &Point3<f32>, k: usize) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (&self.tree, NonZero::new(k)) else {
            return Vec::new();
        };
        tree.nearest_n::<SquaredEuclidean>(&[query.x, query.y, query.z], k)
            .into_iter()
            .map(|n| Neighbour {
                index: n.item,
                distance_squared: n.distance,
            })
            .collect()
    }

    /// Indices of the points within `radius` metres of `query` (inclusive), ascending.
    #[must_use]
    pub fn within_radius(&self, query: &Point3<f32>, radius: f32) -> Vec<u32> {
        let mut out = self.within_radius_unsorted(query, radius);
        out.sort_unstable();
        out
    }

    /// Indices of the points within `radius` metres of `query` (inclusive), in no set order.
    #[must_use]
    pub fn within_radius_unsorted(&self, query: &Point3<f32>, radius: f32) -> Vec<u32> {
        let Some(tree) = &self.tree else {
            return Vec::new();
        };
        tree.within_unsorted::<SquaredEuclidean>(&[query.x, query.y, query.z], radius * radius)
            .into_iter()
            .map(|n| n.item)
            .collect()
    }

    /// Indices of the points inside `aabb` (inclusive), ascending; `points` must be the slice the
    /// index was built from.
    #[must_use]
    pub fn in_box(&self, points: &[Point3<f32>], aabb: &Aabb) -> Vec<u32> {
        let centre = aabb.center();
        let radius = aabb.extents().norm() * 0.5;
        let mut out: Vec<u32> = self
            .within_radius_unsorted(&centre, radius)
            .into_iter()
            .filter(|&i| points.get(i as usize).is_some_and(|p| aabb.contains(p)))
            .collect();
        out.sort_unstable();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queries_on_a_grid() {
        let points: Vec<Point3<f32>> = (0..10)
            .flat_map(|i| (0..10).map(move |j| Point3::new(i as f32 * 0.01, j as f32 * 0.01, 0.0)))
            .collect();
        let index = PointIndex::new(&points);
        assert_eq!(index.len(), 100);
        let nn = index.nearest_n(&Point3::new(0.0, 0.0, 0.0), 3);
        assert_eq!(nn[0].index, 0);
        assert_eq!(nn.len(), 3);
        let r = index.within_radius(&Point3::new(0.05, 0.05, 0.0), 0.0101);
        assert_eq!(r.len(), 5);
        let b = Aabb::from_corners(
            Point3::new(-0.001, -0.001, -1.0),
            Point3::new(0.021, 0.011, 1.0),
        );
        assert_eq!(index.in_box(&points, &b), vec![0, 1, 10, 11, 20, 21]);
        let empty = PointIndex::new(&[]);
        assert!(empty.nearest_n(&Point3::origin(), 3).is_empty());
        assert!(empty.within_radius(&Point3::origin(), 1.0).is_empty());
    }
}

/// Every point's neighbours within a fixed radius, nearest first (the point itself first, at
/// distance 0), computed once and shared by outlier removal, normal estimation and clustering.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Neighbourhoods {
    radius: f32,
    offsets: Vec<u32>,
    neighbours: Vec<Neighbour>,
}

impl Neighbourhoods {
    /// The neighbours within `radius` metres of each of `points` (`index` built over `points`),
    /// in parallel; each list sorted by distance, then index.
    #[must_use]
    pub fn within_radius(points: &[Point3<f32>], index: &PointIndex, radius: f32) -> Self {
        Self::within_radius_or_cancelled(points, index, radius, &Cancel::default())
    }

    /// As [`within_radius`](Self::within_radius), with the points not yet searched when
    /// `cancel` is cancelled left without neighbours (the caller reads the token and drops the
    /// result).
    #[must_use]
    pub fn within_radius_or_cancelled(
        points: &[Point3<f32>],
        index: &PointIndex,
        radius: f32,
        cancel: &Cancel,
    ) -> Self {
        use rayon::prelude::*;
        let radius_squared = radius * radius;
        let lists: Vec<Vec<Neighbour>> = points
            .par_iter()
            .with_min_len(128)
            .map(|p| {
                let Some(tree) = &index.tree else {
                    return Vec::new();
                };
                if cancel.is_cancelled() {
                    return Vec::new();
                }
                let mut found: Vec<Neighbour> = tree
                    .within_unsorted::<SquaredEuclidean>(&[p.x, p.y, p.z], radius_squared)
                    .into_iter()
                    .map(|n| Neighbour {
                        index: n.item,
                        distance_squared: n.distance,
                    })
                    .collect();
                found.sort_unstable_by(|a, b| {
                    a.distance_squared
                        .total_cmp(&b.distance_squared)
                        .then(a.index.cmp(&b.index))
                });
                found
            })
            .collect();
        let mut offsets = Vec::with_capacity(lists.len() + 1);
        offsets.push(0u32);
        let mut neighbours = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        for l in lists {
            neighbours.extend(l);
            offsets.push(neighbours.len() as u32);
        }
        Self {
            radius,
            offsets,
            neighbours,
        }
    }

    /// The radius the neighbourhoods were gathered in, metres.
    #[must_use]
    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// Points covered.
    #[must_use]
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Whether no point is covered.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Neighbours of point `i`, nearest first (empty for an index out of range).
    #[must_use]
    pub fn of(&self, i: usize) -> &[Neighbour] {
        match (self.offsets.get(i), self.offsets.get(i + 1)) {
            (Some(&a), Some(&b)) => self.neighbours.get(a as usize..b as usize).unwrap_or(&[]),
            _ => &[],
        }
    }

    /// The neighbourhoods of the points with `keep[i]`, renumbered in order, without the
    /// dropped points.
    #[must_use]
    pub fn retain(&self, keep: &[bool]) -> Self {
        let mut new_index = vec![u32::MAX; self.len()];
        let mut next = 0u32;
        for (n, &k) in new_index.iter_mut().zip(keep) {
            if k {
                *n = next;
                next += 1;
            }
        }
        let mut offsets = Vec::with_capacity(next as usize + 1);
        offsets.push(0u32);
        let mut neighbours = Vec::new();
        for (i, _) in keep.iter().enumerate().filter(|(_, k)| **k) {
            neighbours.extend(self.of(i).iter().filter_map(|n| {
                let j = *new_index.get(n.index as usize)?;
                (j != u32::MAX).then_some(Neighbour { index: j, ..*n })
            }));
            offsets.push(neighbours.len() as u32);
        }
        Self {
            radius: self.radius,
            offsets,
            neighbours,
        }
    }
}
