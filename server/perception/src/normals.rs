//! Surface normals by principal component analysis of each point's `k` nearest neighbours,
//! oriented toward a viewpoint (the camera), with the surface variation ("curvature")
//! `λ₀ / (λ₀ + λ₁ + λ₂)` that falls out of the same eigen-decomposition.

use nalgebra::{Matrix3, Point3, Unit, Vector3};
use rayon::prelude::*;

use crate::spatial::Neighbourhoods;

/// Normals and curvatures, one per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Normals {
    /// Unit normal per point, on the viewpoint's side of the local surface.
    pub normals: Vec<Unit<Vector3<f32>>>,
    /// Surface variation per point, 0 (flat) to 1/3 (isotropic).
    pub curvatures: Vec<f32>,
}

/// Estimates a normal for every point of `points` from its `k` nearest neighbours (itself
/// included) in `neighbourhoods` (gathered over `points`), flipped to face `viewpoint`. A point
/// with fewer than 3 neighbours gets the direction to the viewpoint and curvature 0.
///
/// ```
/// use graspd_perception::{estimate_normals, Neighbourhoods, PointIndex};
/// use nalgebra::Point3;
/// let points: Vec<Point3<f32>> = (0..100).map(|i| Point3::new((i % 10) as f32 * 0.01, (i / 10) as f32 * 0.01, 0.0)).collect();
/// let hoods = Neighbourhoods::within_radius(&points, &PointIndex::new(&points), 0.025);
/// let n = estimate_normals(&points, &hoods, 8, &Point3::new(0.0, 0.0, -1.0));
/// assert!(n.normals.iter().all(|n| n.z < -0.999));
/// ```
#[must_use]
pub fn estimate_normals(
    points: &[Point3<f32>],
    neighbourhoods: &Neighbourhoods,
    k: usize,
    viewpoint: &Point3<f32>,
) -> Normals {
    let (normals, curvatures) = points
        .par_iter()
        .enumerate()
        .with_min_len(256)
        .map(|(i, p)| {
            let neighbours = neighbourhoods.of(i);
            let used = neighbours.len().min(k.max(3));
            let (normal, curvature) = if used < 3 {
                (None, 0.0)
            } else {
                // Two passes over at most k neighbours, relative to the point for precision.
                let near = || {
                    neighbours
                        .iter()
                        .take(used)
                        .filter_map(|n| points.get(n.index as usize))
                        .map(|q| (q - p).cast::<f64>())
                };
                let mut mean = Vector3::<f64>::zeros();
                let mut count = 0usize;
                for q in near() {
                    mean += q;
                    count += 1;
                }
                mean /= count.max(1) as f64;
                let mut cov = Matrix3::<f64>::zeros();
                for q in near() {
                    let d = q - mean;
                    cov += d * d.transpose();
                }
                smallest_eigenvector(&cov)
            };
            let to_view = viewpoint - p;
            let normal = match normal {
                Some(n) if n.dot(&to_view) < 0.0 => -n,
                Some(n) => n,
                None => Unit::try_new(to_view, 1e-12).unwrap_or(Vector3::z_axis()),
            };
            (normal, curvature)
        })
        .unzip();
    Normals {
        normals,
        curvatures,
    }
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric positive semi-definite 3×3
/// matrix, and the surface variation `λ_min / trace`. Closed form (trigonometric eigenvalues,
/// eigenvector from cross products of rows) with nalgebra's iterative solver as the fallback for
/// repeated eigenvalues.
fn smallest_eigenvector(a: &Matrix3<f64>) -> (Option<Unit<Vector3<f32>>>, f32) {
    let trace = a.trace();
    if !(trace > 0.0 && trace.is_finite()) {
        return (None, 0.0);
    }
    // Scale to unit trace: keeps the cubic well conditioned whatever the neighbourhood size.
    let m = a / trace;
    let (a00, a11, a22) = (m.m11, m.m22, m.m33);
    let (a01, a02, a12) = (m.m12, m.m13, m.m23);
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let q = 1.0 / 3.0;
    let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let lambda_min = if p < 1e-12 {
        q
    } else {
        let b = (m - Matrix3::identity() * q) / p;
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos()
    };
    let curvature = lambda_min.clamp(0.0, 1.0) as f32;
    let shifted = m - Matrix3::identity() * lambda_min;
    let (r0, r1, r2) = (
        shifted.row(0).transpose(),
        shifted.row(1).transpose(),
        shifted.row(2).transpose(),
    );
    let candidates = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let best = candidates
        .iter()
        .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()));
    // Rows of a rank-2 matrix built from unit-trace entries: a clear cross product has a
    // squared norm far above this; below it the smallest eigenvalue is (nearly) repeated.
    if let Some(v) = best.filter(|v| v.norm_squared() > 1e-10) {
        return (Unit::try_new(v.cast::<f32>(), 1e-20), curvature);
    }
    let eigen = m.symmetric_eigen();
    let smallest = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))
        .map(|(i, _)| i)
        .unwrap_or(0);
    let v = eigen
        .eigenvectors
        .column(smallest)
        .into_owned()
        .cast::<f32>();
    (Unit::try_new(v, 1e-20), curvature)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a sphere of `radius` about `centre` by a Fibonacci lattice.
    fn sphere(centre: Point3<f32>, radius: f32, n: usize) -> Vec<Point3<f32>> {
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - z * z).sqrt();
                let t = golden * i as f32;
                centre + Vector3::new(r * t.cos(), r * t.sin(), z) * radius
            })
            .collect()
    }

    #[test]
    fn sphere_normals_face_a_camera_outside_it() {
        let centre = Point3::new(0.1, -0.2, 0.5);
        let radius = 0.05;
        let points = sphere(centre, radius, 3000);
        let camera = Point3::new(0.1, -0.2, 0.0);
        let index = crate::spatial::PointIndex::new(&points);
        let hoods = Neighbourhoods::within_radius(&points, &index, 0.012);
        let est = estimate_normals(&points, &hoods, 12, &camera);
        let mut worst = 1.0f32;
        for ((p, n), c) in points.iter().zip(&est.normals).zip(&est.curvatures) {
            let outward = (p - centre).normalize();
            let facing = outward.dot(&(camera - p).normalize());
            assert!(n.dot(&(camera - p)) >= 0.0);
            // Normals face the camera: outward on the visible side, inward on the far side; the
            // sign is a coin toss only where the view ray grazes the silhouette.
            if facing.abs() > 0.05 {
                let expected = if facing > 0.0 { outward } else { -outward };
                worst = worst.min(n.dot(&expected));
            }
            assert!((n.norm() - 1.0).abs() < 1e-5);
            assert!(*c < 0.05, "curvature {c}");
        }
        assert!(worst > 0.99, "worst cosine to the analytic normal {worst}");
    }

    #[test]
    fn closed_form_matches_the_iterative_solver() {
        let mats = [
            Matrix3::new(2.0, 0.3, 0.1, 0.3, 1.0, 0.05, 0.1, 0.05, 0.01),
            Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.001),
            Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.001, 0.0, 0.0, 0.0, 0.001),
        ];
        for m in mats {
            let (n, c) = smallest_eigenvector(&m);
            let n = n.unwrap().into_inner().cast::<f64>();
            let e = m.symmetric_eigen();
            let lmin = e.eigenvalues.min();
            assert!((f64::from(c) - lmin / m.trace()).abs() < 1e-5);
            // An eigenvector of the smallest eigenvalue.
            let r = m * n - n * lmin;
            assert!(r.norm() < 1e-4 * m.norm(), "{m} → {n:?}");
        }
    }
}
