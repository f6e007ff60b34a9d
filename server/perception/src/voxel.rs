//! Voxel-grid downsampling: one point per occupied voxel, at the centroid of the points in it.
//!
//! The grid is anchored at the world origin (voxel `i` spans `[i·s, (i+1)·s)` on each axis);
//! points are radix-sorted by their cell, so voxels are numbered in cell order (z, then y, then
//! x) and the result depends only on the input.

use graspd_geometry::Aabb;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::error::PerceptionError;

/// Voxels along one axis the 21-bit key can address.
const AXIS_VOXELS: f64 = (1u64 << 21) as f64;

/// A downsampled cloud.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VoxelCloud {
    /// One point per occupied voxel: the centroid of its points.
    pub points: Vec<Point3<f32>>,
    /// For each input point, the index of its voxel in `points` (every point has one).
    pub voxel_of_point: Vec<u32>,
    /// Input points per voxel.
    pub points_per_voxel: Vec<u32>,
}

/// Downsamples `points` on a grid of `voxel_size` metres; `field` names the input in errors.
///
/// ```
/// use graspd_perception::voxel_downsample;
/// use nalgebra::Point3;
/// let points = [Point3::new(0.001, 0.001, 0.0), Point3::new(0.003, 0.001, 0.0), Point3::new(0.011, 0.0, 0.0)];
/// let v = voxel_downsample(&points, 0.004, "points").unwrap();
/// assert_eq!(v.points.len(), 2);
/// assert!((v.points[0].x - 0.002).abs() < 1e-6);
/// assert_eq!(v.voxel_of_point, vec![0, 0, 1]);
/// assert_eq!(v.points_per_voxel, vec![2, 1]);
/// ```
///
/// # Errors
/// `voxel_size` not finite and positive ([`PerceptionError::InvalidValue`] on
/// `perception.voxel_size`); a cloud spanning more than 2²¹ voxels along an axis
/// ([`PerceptionError::CloudTooLarge`]).
pub fn voxel_downsample(
    points: &[Point3<f32>],
    voxel_size: f32,
    field: &'static str,
) -> Result<VoxelCloud, PerceptionError> {
    if !(voxel_size.is_finite() && voxel_size > 0.0) {
        return Err(PerceptionError::InvalidValue {
            field: "perception.voxel_size",
            value: f64::from(voxel_size),
            expected: "a finite value > 0 metres",
        });
    }
    let Some(bounds) = Aabb::from_points(points) else {
        return Ok(VoxelCloud::default());
    };
    let grid = Grid::new(&bounds, voxel_size, field)?;
    let order = grid.sorted_keys(points);
    Ok(centroids(points, &order))
}

/// The occupied part of the voxel grid: cells from the one holding the bounds' minimum corner
/// to the one holding their maximum, keyed linearly (x fastest, then y, then z).
struct Grid {
    /// Voxels per metre.
    inv32: f32,
    /// The minimum corner of the first cell.
    base: Point3<f32>,
    /// Cells along x.
    nx: u64,
    /// Cells along y.
    ny: u64,
    /// Largest cell index along an axis.
    max_cell: u64,
    /// An upper bound of every key.
    max_key: u64,
}

impl Grid {
    /// The grid over `bounds` with cells of `voxel_size` metres.
    ///
    /// # Errors
    /// [`PerceptionError::CloudTooLarge`] on `field` when the bounds span 2²¹ − 1 cells or more
    /// along an axis.
    fn new(bounds: &Aabb, voxel_size: f32, field: &'static str) -> Result<Self, PerceptionError> {
        let inv = 1.0 / f64::from(voxel_size);
        let cell = |v: f32| (f64::from(v) * inv).floor();
        let origin = [cell(bounds.min.x), cell(bounds.min.y), cell(bounds.min.z)];
        let top = [cell(bounds.max.x), cell(bounds.max.y), cell(bounds.max.z)];
        for (axis, ((lo, hi), name)) in origin.iter().zip(&top).zip(['x', 'y', 'z']).enumerate() {
            // Bounds at infinity (points a pose moved past f32's range) are refused too: their
            // span is inf, or inf − inf = NaN.
            let span = hi - lo;
            if span.is_nan() || span >= AXIS_VOXELS - 1.0 {
                let extent = bounds.extents().get(axis).copied().unwrap_or(f32::NAN);
                return Err(PerceptionError::CloudTooLarge {
                    field,
                    axis: name,
                    extent_m: if extent.is_nan() {
                        f64::INFINITY
                    } else {
                        f64::from(extent)
                    },
                    voxel_size: f64::from(voxel_size),
                });
            }
        }
        // Linear cell keys from the grid origin (each axis < 2^21, checked above).
        let base = Point3::new(
            (origin[0] / inv) as f32,
            (origin[1] / inv) as f32,
            (origin[2] / inv) as f32,
        );
        let dims = [top[0] - origin[0] + 1.0, top[1] - origin[1] + 1.0];
        let (nx, ny) = (dims[0] as u64, dims[1] as u64);
        Ok(Self {
            inv32: inv as f32,
            base,
            nx,
            ny,
            max_cell: (AXIS_VOXELS - 1.0) as u64,
            max_key: nx * ny * ((top[2] - origin[2]) as u64 + 2),
        })
    }

    /// The linear key of the cell holding `p`.
    #[inline]
    fn key_of(&self, p: &Point3<f32>) -> u64 {
        // Offsets are >= 0 up to rounding, and `as` saturates negatives to 0: truncation is
        // the floor here, without a libm call per coordinate.
        let c = |v: f32, b: f32| (((v - b) * self.inv32) as u64).min(self.max_cell);
        // Clamp x, y to the grid: rounding at the top edge must not spill into the next row.
        let x = c(p.x, self.base.x).min(self.nx - 1);
        let y = c(p.y, self.base.y).min(self.ny - 1);
        x + self.nx * (y + self.ny * c(p.z, self.base.z))
    }

    /// Every point as `(key << 32) | index`, sorted by key (equal keys in index order). Keys
    /// that do not fit 32 bits are replaced by their rank: only which points share a cell, and
    /// the cell order, matter to [`centroids`].
    fn sorted_keys(&self, points: &[Point3<f32>]) -> Vec<u64> {
        let mut order: Vec<u64>;
        if self.max_key < (1 << 32) {
            // Key in the high half, point index in the low half: one u64 per point, sorted by
            // a least-significant-digit radix sort.
            order = points
                .par_iter()
                .with_min_len(16_384)
                .enumerate()
                .map(|(i, p)| (self.key_of(p) << 32) | i as u64)
                .collect();
            radix_sort_high_bits(&mut order, 64 - self.max_key.leading_zeros());
        } else {
            let mut pairs: Vec<(u64, u32)> = points
                .iter()
                .enumerate()
                .map(|(i, p)| (self.key_of(p), i as u32))
                .collect();
            pairs.sort_unstable();
            order = pairs
                .into_iter()
                .map(|(k, i)| (k << 32) | u64::from(i))
                .collect();
            // Only the run structure matters below: re-key runs by rank so keys fit 32 bits.
            let mut rank = 0u64;
            let mut previous = None;
            for o in &mut order {
                let k = *o >> 32;
                if previous.is_some_and(|p| p != k) {
                    rank += 1;
                }
                previous = Some(k);
                *o = (rank << 32) | (*o & 0xFFFF_FFFF);
            }
        }
        order
    }
}

/// One point per run of equal keys in `order` (from [`Grid::sorted_keys`]): the centroid of the
/// run's points, voxels numbered in key order.
fn centroids(points: &[Point3<f32>], order: &[u64]) -> VoxelCloud {
    let mut out_points = Vec::new();
    let mut counts: Vec<u32> = Vec::new();
    // Every entry is written below: `order` holds each point index once.
    let mut voxel_of_point = vec![0; points.len()];
    let mut run_key = u64::MAX;
    // Sums relative to the run's first point: exact enough in f32 (offsets < one voxel).
    let mut anchor = Point3::origin();
    let mut sum = Vector3::<f32>::zeros();
    let mut n = 0u32;
    for &o in order {
        let key = o >> 32;
        let i = (o & 0xFFFF_FFFF) as usize;
        let (Some(p), Some(v)) = (points.get(i), voxel_of_point.get_mut(i)) else {
            continue;
        };
        if key != run_key {
            if n > 0 {
                out_points.push(anchor + sum / n as f32);
                counts.push(n);
            }
            run_key = key;
            anchor = *p;
            sum = Vector3::zeros();
            n = 0;
        }
        sum += p - anchor;
        n += 1;
        *v = out_points.len() as u32;
    }
    if n > 0 {
        out_points.push(anchor + sum / n as f32);
        counts.push(n);
    }
    VoxelCloud {
        points: out_points,
        voxel_of_point,
        points_per_voxel: counts,
    }
}

/// Sorts `values` by their bits `32..32 + key_bits` (stable: equal keys keep their order).
fn radix_sort_high_bits(values: &mut Vec<u64>, key_bits: u32) {
    // As few passes of at most 12 bits as cover the key.
    let passes = key_bits.div_ceil(12).max(1);
    let digit = key_bits.div_ceil(passes).max(1);
    let buckets = 1usize << digit;
    let mask = buckets - 1;
    let mut scratch = vec![0u64; values.len()];
    let mut histogram = vec![0usize; buckets];
    let mut shift = 32;
    while shift < 32 + key_bits {
        histogram.fill(0);
        for &v in values.iter() {
            if let Some(h) = histogram.get_mut(((v >> shift) as usize) & mask) {
                *h += 1;
            }
        }
        let mut total = 0;
        for h in &mut histogram {
            let c = *h;
            *h = total;
            total += c;
        }
        for &v in values.iter() {
            if let Some(h) = histogram.get_mut(((v >> shift) as usize) & mask)
                && let Some(slot) = scratch.get_mut(*h)
            {
                *slot = v;
                *h += 1;
            }
        }
        std::mem::swap(values, &mut scratch);
        shift += digit;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroids_and_counts() {
        let s = 0.01;
        let mut points = Vec::new();
        // Voxel (0,0,0): 4 points; voxel (2,0,0): 1 point; voxel (-1,-1,-1): 2 points.
        for (x, y, z) in [
            (0.001, 0.002, 0.003),
            (0.009, 0.008, 0.007),
            (0.005, 0.005, 0.005),
            (0.001, 0.001, 0.001),
        ] {
            points.push(Point3::new(x, y, z));
        }
        points.push(Point3::new(0.025, 0.001, 0.001));
        points.push(Point3::new(-0.002, -0.002, -0.002));
        points.push(Point3::new(-0.008, -0.004, -0.006));
        points.push(Point3::new(0.002, 0.002, 0.002));
        let v = voxel_downsample(&points, s, "points").unwrap();
        // Cell order: (-1,-1,-1) first, then (0,0,0), then (2,0,0).
        assert_eq!(v.points.len(), 3);
        assert_eq!(v.points_per_voxel, vec![2, 5, 1]);
        assert_eq!(v.voxel_of_point, vec![1, 1, 1, 1, 2, 0, 0, 1]);
        let c0 = Point3::new(0.018 / 5.0, 0.018 / 5.0, 0.018 / 5.0);
        assert!((v.points[1] - c0).norm() < 1e-6);
        assert!((v.points[2] - Point3::new(0.025, 0.001, 0.001)).norm() < 1e-7);
        assert!((v.points[0] - Point3::new(-0.005, -0.003, -0.004)).norm() < 1e-7);
        let total: u32 = v.points_per_voxel.iter().sum();
        assert_eq!(total as usize, points.len());
    }

    #[test]
    fn dense_grid_keeps_one_point_per_voxel() {
        // 1 mm lattice over a 4 cm cube, 4 mm voxels: 10 × 10 × 10 voxels of 64 points each.
        let points: Vec<Point3<f32>> = (0..40)
            .flat_map(|i| {
                (0..40).flat_map(move |j| {
                    (0..40).map(move |k| {
                        Point3::new(
                            0.0005 + i as f32 * 0.001,
                            0.0005 + j as f32 * 0.001,
                            0.0005 + k as f32 * 0.001,
                        )
                    })
                })
            })
            .collect();
        let v = voxel_downsample(&points, 0.004, "points").unwrap();
        assert_eq!(v.points.len(), 1000);
        assert!(v.points_per_voxel.iter().all(|&n| n == 64));
        // Centroids sit at voxel centres.
        for p in &v.points {
            for c in [p.x, p.y, p.z] {
                let r = (c / 0.004).fract();
                assert!((r - 0.5).abs() < 1e-3, "{c}");
            }
        }
    }

    #[test]
    fn errors() {
        let p = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0e4, 0.0, 0.0)];
        assert!(matches!(
            voxel_downsample(&p, 0.004, "points"),
            Err(PerceptionError::CloudTooLarge { axis: 'x', .. })
        ));
        assert_eq!(
            voxel_downsample(&p, 0.0, "points").unwrap_err().field(),
            "perception.voxel_size"
        );
        // Every point at infinity along x (a camera pose past f32's range moves a cloud there):
        // refused, not a grid of no cells (found by fuzzing).
        let far = [
            Point3::new(f32::INFINITY, 0.0, 0.0),
            Point3::new(f32::INFINITY, 1.0, 0.0),
        ];
        for points in [
            &far[..],
            &far[..1],
            &[Point3::new(0.0, f32::NEG_INFINITY, 1.0)][..],
        ] {
            match voxel_downsample(points, 0.004, "points") {
                Err(PerceptionError::CloudTooLarge { extent_m, .. }) => {
                    assert!(extent_m.is_infinite());
                }
                other => panic!("{other:?}"),
            }
        }
        assert!(
            voxel_downsample(&[], 0.004, "points")
                .unwrap()
                .points
                .is_empty()
        );
    }
}
