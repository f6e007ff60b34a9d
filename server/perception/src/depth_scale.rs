//! Depth-scale calibration against a known support plane.
//!
//! A depth camera's calibration bias scales every depth of a frame alike (a D435 is off by up
//! to a few per cent). That moves the whole cloud along its rays: at 0.6 m a 3 % bias puts the
//! table and every object 18 mm nearer or farther, objects come out larger or smaller, and a
//! hand placed from them closes centimetres off. A cell that knows where its table is can undo
//! it: along each pixel's ray, the ratio of the measured distance to the table's distance is
//! the frame's scale factor on every table pixel (and less on the objects standing in front of
//! the table). The most common ratio is the factor; dividing every point by it undoes the bias.

use graspd_geometry::Plane;
use nalgebra::Point3;

/// Largest scale error looked for: factors outside `1 ± MAX_SCALE_ERROR` are not searched.
pub const MAX_SCALE_ERROR: f32 = 0.10;
/// Histogram bin of the ratios.
const BIN: f32 = 0.000_5;
/// Bins either side summed when looking for the peak (±0.002 in ratio, ±1.2 mm at 0.6 m).
const PEAK_HALF_WIDTH: usize = 4;
/// Ratios within this of the peak are the support's points; their median is the factor.
const SUPPORT_WINDOW: f32 = 0.01;
/// Fewest support points for a factor to be measured.
pub const MIN_SUPPORT_POINTS: usize = 500;
/// Most points the ratios are taken of: a larger frame is sampled evenly (every k-th point),
/// which leaves tens of thousands of table points in a full frame.
const MAX_SAMPLED_POINTS: usize = 65_536;

/// The depth-scale factor of a frame: measured depth = `factor` × true depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthScale {
    /// The factor the frame's depths are off by (1: none).
    pub factor: f32,
    /// Sampled points whose ratio fell within the support window of the peak (the table
    /// seen).
    pub support_points: usize,
}

/// The depth-scale factor of camera-frame `points` (camera at the origin) seen above
/// `support_in_camera`, the known support plane in the camera frame with its normal towards the
/// camera (at most 65 536 of them, evenly sampled). `None` when the camera is not above the
/// plane, or fewer than [`MIN_SUPPORT_POINTS`] sampled points lie on it within
/// `1 ± MAX_SCALE_ERROR`.
#[must_use]
pub fn depth_scale(points: &[Point3<f32>], support_in_camera: &Plane) -> Option<DepthScale> {
    // The camera's height above the plane; each ray meets the plane at depth ratio 1.
    let height = support_in_camera.d;
    if height.is_nan() || height <= 0.0 {
        return None;
    }
    let stride = points.len().div_ceil(MAX_SAMPLED_POINTS).max(1);
    let ratios: Vec<f32> = points
        .iter()
        .step_by(stride)
        .filter_map(|p| {
            // −n·p / h: the measured distance over the plane's distance along p's ray.
            let ratio = -support_in_camera.normal.dot(&p.coords) / height;
            (ratio.is_finite() && (ratio - 1.0).abs() < MAX_SCALE_ERROR).then_some(ratio)
        })
        .collect();
    let bins = (2.0 * MAX_SCALE_ERROR / BIN).ceil() as usize;
    let bin_of = |ratio: f32| {
        (((ratio - (1.0 - MAX_SCALE_ERROR)) / BIN).floor().max(0.0) as usize).min(bins - 1)
    };
    let mut histogram = vec![0_usize; bins];
    for &ratio in &ratios {
        if let Some(count) = histogram.get_mut(bin_of(ratio)) {
            *count += 1;
        }
    }
    let window = |centre: usize| -> usize {
        let lo = centre.saturating_sub(PEAK_HALF_WIDTH);
        let hi = (centre + PEAK_HALF_WIDTH + 1).min(bins);
        histogram
            .get(lo..hi)
            .map_or(0, |counts| counts.iter().sum())
    };
    // The first bin of the largest window: ties go to the smaller factor, deterministically.
    let peak = (0..bins).max_by_key(|&bin| (window(bin), std::cmp::Reverse(bin)))?;
    let peak_ratio = (1.0 - MAX_SCALE_ERROR) + (peak as f32 + 0.5) * BIN;
    let mut support: Vec<f32> = ratios
        .into_iter()
        .filter(|ratio| (ratio - peak_ratio).abs() <= SUPPORT_WINDOW)
        .collect();
    if support.len() < MIN_SUPPORT_POINTS {
        return None;
    }
    let middle = support.len() / 2;
    let (_, &mut factor, _) = support.select_nth_unstable_by(middle, f32::total_cmp);
    Some(DepthScale {
        factor,
        support_points: support.len(),
    })
}

/// Divides every point by the frame's depth-scale `factor` (about the camera origin).
pub fn undo_depth_scale(points: &mut [Point3<f32>], factor: f32) {
    let inverse = 1.0 / factor;
    for p in points {
        p.coords *= inverse;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Unit, Vector3};

    /// A table 0.6 m below a camera looking straight down (camera z = world −z), seen on a
    /// 100 × 100 grid of rays, with a box of `box_points` rays standing 5 cm proud of it; every
    /// depth multiplied by `scale`.
    fn frame(scale: f32, box_points: usize) -> (Vec<Point3<f32>>, Plane) {
        let table = Plane::from_point_normal(
            &Point3::new(0.0, 0.0, 0.6),
            Unit::new_normalize(Vector3::new(0.0, 0.0, -1.0)),
        );
        let mut points = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let ray = Vector3::new(i as f32 / 100.0 - 0.5, j as f32 / 100.0 - 0.5, 1.0);
                let depth = if i * 100 + j < box_points { 0.55 } else { 0.6 };
                points.push(Point3::from(ray * depth * scale));
            }
        }
        (points, table)
    }

    #[test]
    fn the_factor_of_a_scaled_frame_is_found_and_undone() {
        for scale in [0.97, 1.0, 1.03] {
            let (mut points, table) = frame(scale, 3000);
            let found = depth_scale(&points, &table).expect("the table is seen");
            assert!((found.factor - scale).abs() < 1e-4, "{scale}: {found:?}");
            assert_eq!(found.support_points, 7000);
            undo_depth_scale(&mut points, found.factor);
            let last = points.last().expect("points");
            assert!((last.z - 0.6).abs() < 1e-4);
        }
    }

    #[test]
    fn a_frame_that_misses_the_table_gives_no_factor() {
        // Everything a third of the way down: ratios near 0.33, outside the search.
        let (points, table) = frame(1.0, 0);
        let near: Vec<Point3<f32>> = points
            .iter()
            .map(|p| Point3::from(p.coords / 3.0))
            .collect();
        assert_eq!(depth_scale(&near, &table), None);
        // The table in view on too few rays.
        assert_eq!(depth_scale(&points[..MIN_SUPPORT_POINTS - 1], &table), None);
    }

    #[test]
    fn a_camera_below_the_plane_gives_no_factor() {
        let (points, table) = frame(1.0, 0);
        assert_eq!(depth_scale(&points, &table.flipped()), None);
    }
}
