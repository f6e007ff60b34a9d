//! Statistical outlier removal (as PCL's `StatisticalOutlierRemoval`): a point whose mean
//! distance to its `k` nearest neighbours exceeds the cloud's mean of that statistic by more
//! than `std_ratio` standard deviations is an outlier (flying pixels, speckle).

use crate::spatial::Neighbourhoods;

/// Which points are inliers (`true`), from their neighbourhoods.
///
/// The statistic is the mean distance to the `k` nearest neighbours (the point itself not
/// counted); neighbours missing from a neighbourhood (fewer than `k` within its radius) count
/// at the radius, so isolated points score highest. With `k == 0` or at most `k` points, every
/// point is kept.
///
/// ```
/// use graspd_perception::{statistical_inliers, Neighbourhoods, PointIndex};
/// use nalgebra::Point3;
/// let mut points: Vec<Point3<f32>> = (0..100).map(|i| Point3::new((i % 10) as f32 * 0.01, (i / 10) as f32 * 0.01, 0.0)).collect();
/// points.push(Point3::new(0.05, 0.05, 0.5));
/// let hoods = Neighbourhoods::within_radius(&points, &PointIndex::new(&points), 0.05);
/// let keep = statistical_inliers(&hoods, 8, 3.0);
/// assert!(!keep[100] && keep[..100].iter().all(|&k| k));
/// ```
#[must_use]
pub fn statistical_inliers(neighbourhoods: &Neighbourhoods, k: usize, std_ratio: f32) -> Vec<bool> {
    let n = neighbourhoods.len();
    if k == 0 || n <= k {
        return vec![true; n];
    }
    let cap = neighbourhoods.radius();
    let mean_distances: Vec<f32> = (0..n)
        .map(|i| {
            let (sum, found) = neighbourhoods
                .of(i)
                .iter()
                .filter(|nb| nb.index as usize != i)
                .take(k)
                .fold((0.0f32, 0usize), |(s, c), nb| {
                    (s + nb.distance_squared.sqrt(), c + 1)
                });
            (sum + (k - found) as f32 * cap) / k as f32
        })
        .collect();
    let count = mean_distances.len() as f64;
    let mean = mean_distances.iter().map(|&d| f64::from(d)).sum::<f64>() / count;
    let variance = mean_distances
        .iter()
        .map(|&d| (f64::from(d) - mean).powi(2))
        .sum::<f64>()
        / (count - 1.0).max(1.0);
    let threshold = (mean + f64::from(std_ratio) * variance.sqrt()) as f32;
    mean_distances.iter().map(|&d| d <= threshold).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::PointIndex;
    use nalgebra::Point3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn removes_planted_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // A 20 × 20 cm surface sampled every 4 mm, plus 20 points floating 2–10 cm off it.
        let mut points: Vec<Point3<f32>> = (0..50)
            .flat_map(|i| {
                (0..50).map(move |j| Point3::new(i as f32 * 0.004, j as f32 * 0.004, 0.0))
            })
            .map(|p| p + nalgebra::Vector3::new(0.0, 0.0, rng.random_range(-0.0005..0.0005)))
            .collect();
        let surface = points.len();
        for _ in 0..20 {
            points.push(Point3::new(
                rng.random_range(0.0..0.2),
                rng.random_range(0.0..0.2),
                rng.random_range(0.02..0.1),
            ));
        }
        let hoods = Neighbourhoods::within_radius(&points, &PointIndex::new(&points), 0.02);
        let keep = statistical_inliers(&hoods, 16, 2.0);
        assert!(
            keep[surface..].iter().all(|&k| !k),
            "every planted outlier removed"
        );
        let kept_surface = keep[..surface].iter().filter(|&&k| k).count();
        assert!(
            kept_surface as f32 > 0.97 * surface as f32,
            "{kept_surface}/{surface}"
        );
    }
}
