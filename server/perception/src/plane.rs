//! The table plane by RANSAC: seeded (deterministic), preferring planes roughly perpendicular to
//! an "up" direction, scored on a fixed random subset and refined by least squares over all its
//! inliers.

use graspd_geometry::Plane;
use nalgebra::{Matrix3, Point3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// RANSAC tuning.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacParams {
    /// Inlier distance, metres.
    pub distance: f32,
    /// Most hypotheses drawn (fewer once the best plane's inlier ratio makes a better one
    /// unlikely at 99.9 % confidence; at least 10).
    pub iterations: usize,
    /// Largest angle between the plane's normal and `up`, radians; `>= π/2` accepts any plane.
    pub max_tilt: f32,
    /// The direction planes should face (world +z for a table).
    pub up: Unit<Vector3<f32>>,
    /// Fewest inliers for a plane to count as found.
    pub min_inliers: usize,
    /// Points hypotheses are scored on (a random subset of this size; all points when fewer).
    pub score_sample: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            distance: 0.005,
            iterations: 200,
            max_tilt: 30f32.to_radians(),
            up: Vector3::z_axis(),
            min_inliers: 500,
            score_sample: 4096,
            seed: 0,
        }
    }
}

/// A plane found by [`fit_plane`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// The plane, its normal on the side of `viewpoint` (see [`fit_plane`]).
    pub plane: Plane,
    /// Whether each point lies within `distance` of the plane.
    pub inliers: Vec<bool>,
    /// How many `true`s `inliers` holds.
    pub inlier_count: usize,
}

/// Fits the dominant plane of `points` within `params.max_tilt` of `params.up`, its normal
/// pointing to the side `viewpoint` is on (or along `up` when `viewpoint` is on the plane).
/// `None` when no such plane has `params.min_inliers` inliers.
///
/// The same points, parameters and seed give the same plane.
#[must_use]
pub fn fit_plane(
    points: &[Point3<f32>],
    params: &RansacParams,
    viewpoint: &Point3<f32>,
) -> Option<PlaneFit> {
    let n = points.len();
    if n < 3 || params.iterations == 0 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let sample: Vec<Point3<f32>> = if n <= params.score_sample {
        points.to_vec()
    } else {
        (0..params.score_sample)
            .filter_map(|_| points.get(rng.random_range(0..n)).copied())
            .collect()
    };
    let tilt = TiltLimit::new(params);
    let best = best_hypothesis(points, &sample, params, &tilt, &mut rng)?;
    let mut plane = refine(points, best, params, &tilt);
    let side = plane.signed_distance(viewpoint);
    if side < 0.0 || (side == 0.0 && plane.normal.dot(&params.up) < 0.0) {
        plane = plane.flipped();
    }
    let inliers: Vec<bool> = points
        .par_iter()
        .with_min_len(16_384)
        .map(|p| plane.signed_distance(p).abs() <= params.distance)
        .collect();
    let inlier_count = inliers.iter().filter(|&&i| i).count();
    (inlier_count >= params.min_inliers.max(3)).then_some(PlaneFit {
        plane,
        inliers,
        inlier_count,
    })
}

/// The planes [`RansacParams::max_tilt`] allows: those whose normal lies within the tilt of
/// `up`, either way.
struct TiltLimit<'a> {
    up: &'a Unit<Vector3<f32>>,
    /// Cosine of the largest tilt (−1: any plane).
    min_cos: f32,
}

impl<'a> TiltLimit<'a> {
    fn new(params: &'a RansacParams) -> Self {
        let min_cos = if params.max_tilt >= std::f32::consts::FRAC_PI_2 {
            -1.0
        } else {
            params.max_tilt.cos()
        };
        Self {
            up: &params.up,
            min_cos,
        }
    }

    /// Whether a plane with this normal is allowed.
    fn allows(&self, normal: &Vector3<f32>) -> bool {
        normal.dot(self.up).abs() >= self.min_cos
    }
}

/// The RANSAC loop: planes through three points drawn from `points`, scored by their inliers
/// among `sample`; the best allowed one, or `None` when none was. Draws stop early once a
/// better plane is unlikely (99.9 % confidence for the best inlier ratio so far; at least 10).
fn best_hypothesis(
    points: &[Point3<f32>],
    sample: &[Point3<f32>],
    params: &RansacParams,
    tilt: &TiltLimit<'_>,
    rng: &mut ChaCha8Rng,
) -> Option<Plane> {
    let n = points.len();
    let mut best: Option<(usize, Plane)> = None;
    let mut needed = params.iterations;
    let mut drawn = 0;
    while drawn < needed.min(params.iterations) {
        drawn += 1;
        let pick = |rng: &mut ChaCha8Rng| points.get(rng.random_range(0..n)).copied();
        let (Some(a), Some(b), Some(c)) = (pick(rng), pick(rng), pick(rng)) else {
            continue;
        };
        let Some(normal) = Unit::try_new((b - a).cross(&(c - a)), 1e-12) else {
            continue;
        };
        if !tilt.allows(&normal) {
            continue;
        }
        let plane = Plane::from_point_normal(&a, normal);
        let score = sample
            .iter()
            .filter(|p| plane.signed_distance(p).abs() <= params.distance)
            .count();
        if best.as_ref().is_none_or(|(s, _)| score > *s) {
            best = Some((score, plane));
            let w = score as f64 / sample.len().max(1) as f64;
            let miss = 1.0 - w * w * w;
            if miss <= 0.0 {
                needed = 0;
            } else if miss < 1.0 {
                needed = ((0.001f64).ln() / miss.ln()).ceil().max(10.0) as usize;
            }
        }
    }
    best.map(|(_, plane)| plane)
}

/// Least-squares refinement of `plane` over its inliers (at most ~16k of them, evenly
/// strided), twice: the second pass sees the refined set. A refinement the tilt limit refuses
/// (or one over too few inliers) stops it.
fn refine(
    points: &[Point3<f32>],
    mut plane: Plane,
    params: &RansacParams,
    tilt: &TiltLimit<'_>,
) -> Plane {
    let stride = points.len().div_ceil(16_384).max(1);
    for _ in 0..2 {
        let inliers = points
            .iter()
            .step_by(stride)
            .filter(|p| plane.signed_distance(p).abs() <= params.distance);
        match least_squares_plane(inliers) {
            Some(refined) if tilt.allows(&refined.normal) => plane = refined,
            _ => break,
        }
    }
    plane
}

/// The least-squares plane through `points` (smallest principal axis of their covariance).
fn least_squares_plane<'a>(points: impl Iterator<Item = &'a Point3<f32>> + Clone) -> Option<Plane> {
    let mut sum = Vector3::<f64>::zeros();
    let mut count = 0usize;
    for p in points.clone() {
        sum += p.coords.cast::<f64>();
        count += 1;
    }
    if count < 3 {
        return None;
    }
    let centroid = sum / count as f64;
    let mut cov = Matrix3::<f64>::zeros();
    for p in points {
        let d = p.coords.cast::<f64>() - centroid;
        cov += d * d.transpose();
    }
    let eigen = cov.symmetric_eigen();
    let (smallest, _) = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let normal = Unit::try_new(
        eigen
            .eigenvectors
            .column(smallest)
            .into_owned()
            .cast::<f32>(),
        1e-12,
    )?;
    Some(Plane::from_point_normal(
        &Point3::from(centroid.cast::<f32>()),
        normal,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr_free::normal as gaussian;

    /// Box–Muller, so the tests need no extra crate.
    mod rand_distr_free {
        use rand::Rng;
        pub fn normal(rng: &mut impl Rng, sigma: f32) -> f32 {
            let u1: f32 = rng.random_range(f32::EPSILON..1.0);
            let u2: f32 = rng.random_range(0.0..1.0);
            sigma * (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
        }
    }

    fn noisy_plane_with_clutter(seed: u64) -> (Vec<Point3<f32>>, Unit<Vector3<f32>>, f32) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // A plane tilted 10° about x, 5 cm above the origin, 2 mm noise; plus a box and scatter.
        let normal = Unit::new_normalize(Vector3::new(
            0.0,
            -(10f32.to_radians().sin()),
            10f32.to_radians().cos(),
        ));
        let d = -0.05;
        let u = normal.cross(&Vector3::x()).normalize();
        let v = normal.cross(&u);
        let mut points = Vec::new();
        for _ in 0..5000 {
            let a = rng.random_range(-0.3..0.3);
            let b = rng.random_range(-0.3..0.3);
            let on = normal.into_inner() * -d + u * a + v * b;
            points.push(Point3::from(
                on + normal.into_inner() * gaussian(&mut rng, 0.002),
            ));
        }
        for _ in 0..1500 {
            // A 10 cm cube resting on the plane, and a vertical wall: planes the tilt limit rejects.
            let c = Vector3::new(
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
                rng.random_range(0.06..0.16),
            );
            points.push(Point3::from(c));
            points.push(Point3::new(
                0.35,
                rng.random_range(-0.3..0.3),
                rng.random_range(0.0..0.5),
            ));
        }
        (points, normal, d)
    }

    #[test]
    fn finds_a_noisy_plane_with_a_known_normal() {
        let (points, normal, d) = noisy_plane_with_clutter(7);
        let params = RansacParams {
            distance: 0.006,
            seed: 42,
            ..RansacParams::default()
        };
        let viewpoint = Point3::new(0.0, -0.5, 0.8);
        let fit = fit_plane(&points, &params, &viewpoint).unwrap();
        let angle = fit.plane.normal.dot(&normal).clamp(-1.0, 1.0).acos();
        assert!(angle < 0.5f32.to_radians(), "normal off by {angle} rad");
        assert!((fit.plane.d - d).abs() < 0.001, "d = {}", fit.plane.d);
        assert!(fit.plane.signed_distance(&viewpoint) > 0.0);
        // ~99.7 % of the 5000 plane points are within 3σ.
        assert!(
            fit.inlier_count >= 4900 && fit.inlier_count < 5300,
            "{}",
            fit.inlier_count
        );
        assert!(fit.inliers[..5000].iter().filter(|&&i| i).count() >= 4900);

        // Deterministic by seed.
        let again = fit_plane(&points, &params, &viewpoint).unwrap();
        assert_eq!(fit, again);
        let other = fit_plane(
            &points,
            &RansacParams {
                seed: 43,
                ..params.clone()
            },
            &viewpoint,
        )
        .unwrap();
        assert!(other.plane.normal.dot(&normal) > 0.9999);
    }

    #[test]
    fn tilt_limit_and_minimum() {
        let (points, _, _) = noisy_plane_with_clutter(1);
        // Only the wall (normal along x) is allowed when "up" is x: it has 1500 points.
        let params = RansacParams {
            up: Vector3::x_axis(),
            max_tilt: 0.2,
            min_inliers: 1000,
            seed: 5,
            ..RansacParams::default()
        };
        let fit = fit_plane(&points, &params, &Point3::origin()).unwrap();
        assert!(
            fit.plane.normal.x < -0.99,
            "faces the viewpoint at the origin: {:?}",
            fit.plane
        );
        let strict = RansacParams {
            min_inliers: 2000,
            ..params
        };
        assert!(fit_plane(&points, &strict, &Point3::origin()).is_none());
        assert!(fit_plane(&points[..2], &RansacParams::default(), &Point3::origin()).is_none());
    }
}
