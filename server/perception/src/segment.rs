//! Euclidean clustering (as PCL's `EuclideanClusterExtraction`): points closer than a tolerance
//! are connected; each connected component with at least `min_points` points is an object.

use std::collections::VecDeque;

use graspd_geometry::{Aabb, Cancel};
use nalgebra::{Point3, Vector3};

use crate::spatial::Neighbourhoods;

/// One segmented object.
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    /// The object's id: its rank by size (0 is the largest).
    pub id: u32,
    /// Indices of its points, ascending.
    pub indices: Vec<u32>,
    /// Mean of its points.
    pub centroid: Point3<f32>,
    /// Bounding box of its points.
    pub aabb: Aabb,
}

/// Clusters and per-point labels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Clustering {
    /// Objects, largest first; `clusters[i].id == i`.
    pub clusters: Vec<Cluster>,
    /// For each point, the id of its cluster; `None` for points in components smaller than
    /// `min_points`.
    pub labels: Vec<Option<u32>>,
}

/// Groups `points` into connected components under `tolerance` metres, walking the
/// neighbourhoods gathered over `points` (a tolerance beyond their radius acts as the radius).
///
/// Ids are ranks by size, ties broken by the smallest point index, so the result depends only on
/// the points.
///
/// ```
/// use graspd_perception::{euclidean_clusters, Neighbourhoods, PointIndex};
/// use nalgebra::Point3;
/// let points: Vec<Point3<f32>> = (0..20).map(|i| Point3::new(i as f32 * 0.005 + if i >= 10 { 0.1 } else { 0.0 }, 0.0, 0.0)).collect();
/// let hoods = Neighbourhoods::within_radius(&points, &PointIndex::new(&points), 0.01);
/// let c = euclidean_clusters(&points, &hoods, 0.01, 5);
/// assert_eq!(c.clusters.len(), 2);
/// ```
#[must_use]
pub fn euclidean_clusters(
    points: &[Point3<f32>],
    neighbourhoods: &Neighbourhoods,
    tolerance: f32,
    min_points: usize,
) -> Clustering {
    euclidean_clusters_or_cancelled(
        points,
        neighbourhoods,
        tolerance,
        min_points,
        &Cancel::default(),
    )
}

/// As [`euclidean_clusters`], stopping the walk when `cancel` is cancelled (the caller reads
/// the token and drops the result).
pub fn euclidean_clusters_or_cancelled(
    points: &[Point3<f32>],
    neighbourhoods: &Neighbourhoods,
    tolerance: f32,
    min_points: usize,
    cancel: &Cancel,
) -> Clustering {
    let components = connected_components(points.len(), neighbourhoods, tolerance, cancel);
    rank_components(points, components, min_points)
}

/// The connected components of `count` points under `tolerance`, each as its members in the
/// order a breadth-first walk from its smallest index reached them; components come in the
/// order of their smallest index.
fn connected_components(
    count: usize,
    neighbourhoods: &Neighbourhoods,
    tolerance: f32,
    cancel: &Cancel,
) -> Vec<Vec<u32>> {
    const UNSEEN: u32 = u32::MAX;
    let tolerance_squared = tolerance * tolerance;
    let mut component = vec![UNSEEN; count];
    let mut components: Vec<Vec<u32>> = Vec::new();
    let mut queue = VecDeque::new();
    for seed in 0..count {
        if component.get(seed).is_none_or(|&c| c != UNSEEN) {
            continue;
        }
        let id = components.len() as u32;
        let mut members = vec![seed as u32];
        if let Some(c) = component.get_mut(seed) {
            *c = id;
        }
        queue.push_back(seed as u32);
        let mut walked = 0_u32;
        while let Some(i) = queue.pop_front() {
            walked = walked.wrapping_add(1);
            if walked.is_multiple_of(4096) && cancel.is_cancelled() {
                return components;
            }
            let reach = neighbourhoods
                .of(i as usize)
                .iter()
                .take_while(|n| n.distance_squared <= tolerance_squared)
                .map(|n| n.index);
            for j in reach {
                if let Some(c) = component.get_mut(j as usize)
                    && *c == UNSEEN
                {
                    *c = id;
                    members.push(j);
                    queue.push_back(j);
                }
            }
        }
        components.push(members);
    }
    components
}

/// The components with at least `min_points` members as clusters, largest first (ties: the
/// one seeded first, i.e. with the smallest member), with ids by that rank, their centroids and
/// boxes, and the label of every point.
fn rank_components(
    points: &[Point3<f32>],
    mut components: Vec<Vec<u32>>,
    min_points: usize,
) -> Clustering {
    let mut order: Vec<usize> = (0..components.len())
        .filter(|&c| {
            components
                .get(c)
                .is_some_and(|m| m.len() >= min_points.max(1))
        })
        .collect();
    order.sort_by_key(|&c| std::cmp::Reverse(components.get(c).map_or(0, Vec::len)));

    let mut labels = vec![None; points.len()];
    let mut clusters = Vec::with_capacity(order.len());
    for (rank, c) in order.into_iter().enumerate() {
        let Some(members) = components.get_mut(c) else {
            continue;
        };
        let mut indices = std::mem::take(members);
        indices.sort_unstable();
        let id = rank as u32;
        let mut sum = Vector3::<f64>::zeros();
        for &i in &indices {
            if let Some(l) = labels.get_mut(i as usize) {
                *l = Some(id);
            }
            if let Some(p) = points.get(i as usize) {
                sum += p.coords.cast::<f64>();
            }
        }
        let centroid = Point3::from((sum / indices.len().max(1) as f64).cast::<f32>());
        let aabb = Aabb::from_points(indices.iter().filter_map(|&i| points.get(i as usize)))
            .unwrap_or(Aabb {
                min: centroid,
                max: centroid,
            });
        clusters.push(Cluster {
            id,
            indices,
            centroid,
            aabb,
        });
    }
    Clustering { clusters, labels }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Surface samples of an axis-aligned box every `step` metres.
    fn box_surface(min: Point3<f32>, max: Point3<f32>, step: f32) -> Vec<Point3<f32>> {
        let mut out = Vec::new();
        let n = |a: f32, b: f32| ((b - a) / step).round() as usize;
        let (nx, ny, nz) = (n(min.x, max.x), n(min.y, max.y), n(min.z, max.z));
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 0..=nz {
                    let on_face = i == 0 || j == 0 || k == 0 || i == nx || j == ny || k == nz;
                    if on_face {
                        out.push(Point3::new(
                            min.x + i as f32 * step,
                            min.y + j as f32 * step,
                            min.z + k as f32 * step,
                        ));
                    }
                }
            }
        }
        out
    }

    #[test]
    fn separates_two_boxes_a_few_cm_apart() {
        let a = box_surface(
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.06, 0.04, 0.08),
            0.004,
        );
        let b = box_surface(
            Point3::new(0.09, 0.0, 0.0),
            Point3::new(0.13, 0.05, 0.05),
            0.004,
        );
        let mut points = a.clone();
        points.extend(&b);
        // Two stray points, too few to be an object.
        points.push(Point3::new(0.3, 0.3, 0.3));
        points.push(Point3::new(0.305, 0.3, 0.3));
        let index = crate::spatial::PointIndex::new(&points);
        let c = euclidean_clusters(
            &points,
            &Neighbourhoods::within_radius(&points, &index, 0.01),
            0.01,
            10,
        );
        assert_eq!(c.clusters.len(), 2);
        let (big, small) = if a.len() >= b.len() {
            (&a, &b)
        } else {
            (&b, &a)
        };
        assert_eq!(c.clusters[0].indices.len(), big.len());
        assert_eq!(c.clusters[1].indices.len(), small.len());
        assert_eq!(c.clusters[0].id, 0);
        // Every point of box a shares one label, distinct from box b's.
        let la = c.labels[0];
        assert!(la.is_some());
        assert!(c.labels[..a.len()].iter().all(|&l| l == la));
        let lb = c.labels[a.len()];
        assert!(lb.is_some() && lb != la);
        assert!(
            c.labels[a.len()..a.len() + b.len()]
                .iter()
                .all(|&l| l == lb)
        );
        assert_eq!(c.labels[points.len() - 1], None);
        let ca = &c.clusters[la.unwrap() as usize];
        assert!((ca.aabb.max - Point3::new(0.06, 0.04, 0.08)).norm() < 1e-5);
        assert!((ca.centroid.x - 0.03).abs() < 1e-3);
        // Touching at a tolerance wider than the gap merges them.
        let wide = Neighbourhoods::within_radius(&points, &index, 0.035);
        assert_eq!(
            euclidean_clusters(&points, &wide, 0.035, 10).clusters.len(),
            1
        );
    }
}
