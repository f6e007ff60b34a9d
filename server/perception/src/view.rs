//! The [`DepthView`] of a decoded frame: what the camera saw free and what its surfaces hide.
//!
//! A depth image gives it directly: each point's depth at the pixel it came from, with its own
//! intrinsics. A packed cloud carries no image, only points in the camera frame with the camera
//! at the origin, so its view is a virtual pinhole image there: intrinsics that cover the cloud's
//! rays, a pixel pitch that matches the cloud's density, and per pixel the nearest point's depth
//! (a z-buffer).
//!
//! Pixels without depth are unknown along their whole ray, with one exception: a short run of
//! them between two pixels with depth, along a row or a column. A D435 loses the pixels beside
//! a near edge that its second imager cannot see (the stereo shadow, a few pixels wide on a
//! table top), and a virtual image has pixels no point fell into between its samples. Such a
//! pixel's ray passes the edge that bounds the run, so it is taken as free up to the nearer of
//! the two bounding depths (never farther); runs longer than [`MAX_GAP_PIXELS`], or open at the
//! image border (the band a D435's second imager does not see), stay unknown.

use graspd_geometry::{DepthView, Pinhole};
use nalgebra::{Isometry3, Point3};

use crate::cloud::{CameraCloud, CameraIntrinsics};

/// Rays of a virtual image are kept within this slope (tan of the angle) of the optical axis,
/// ±63°: wider than any depth camera's field of view, so that a stray point at a grazing angle
/// cannot stretch the image (and coarsen its pixels) over nothing.
const MAX_SLOPE: f32 = 2.0;
/// Most pixels a virtual image has.
const MAX_VIRTUAL_PIXELS: usize = 4096 * 4096;
/// Longest run of pixels without depth that takes the nearer of its bounding depths: a D435's
/// stereo shadow is `f·b·(1/z_near − 1/z_far)` pixels wide (f ≈ 385 px, baseline b = 5 cm),
/// 3 px beside a 5 cm object 0.6 m away and about 16 px beside a 15 cm one 0.5 m away.
pub const MAX_GAP_PIXELS: usize = 16;

/// The view of a decoded frame from a camera at `world_from_camera`: with the depth image's
/// `intrinsics` and a cloud that kept its pixels (a depth-image frame), the measured depth;
/// otherwise the cloud's virtual image (see [`virtual_view`]). Short gaps are closed in both
/// (see the module docs). `None` when neither can be made (no point in front of the camera, or
/// all of them on one ray).
#[must_use]
pub fn depth_view(
    cloud: &CameraCloud,
    intrinsics: Option<&CameraIntrinsics>,
    world_from_camera: &Isometry3<f64>,
) -> Option<DepthView> {
    let camera_from_world = world_from_camera.inverse().cast::<f32>();
    if let (Some(k), Some(pixels)) = (intrinsics, &cloud.pixels)
        && (k.width, k.height) == (pixels.width, pixels.height)
    {
        let mut depth = vec![0.0; k.pixel_count()];
        for (p, &pixel) in cloud.points_in_camera.iter().zip(&pixels.pixel_of_point) {
            if let Some(z) = depth.get_mut(pixel as usize) {
                *z = p.z;
            }
        }
        close_gaps(&mut depth, k.width as usize, k.height as usize);
        let pinhole = Pinhole {
            width: k.width,
            height: k.height,
            fx: k.fx as f32,
            fy: k.fy as f32,
            cx: k.cx as f32,
            cy: k.cy as f32,
        };
        return DepthView::new(pinhole, camera_from_world, depth);
    }
    virtual_view(&cloud.points_in_camera, camera_from_world)
}

/// The virtual depth image of camera-frame points seen from the origin: a pinhole whose image
/// spans the points' rays (slopes `x/z`, `y/z` within ±2, a ±63° field of view) with square
/// pixels of pitch `√(area / points)` (one point a pixel where the cloud is as dense as its
/// mean), the nearest depth per pixel, and short gaps closed (see the module docs). `None`
/// without two points on distinct rays in front of the camera.
#[must_use]
pub fn virtual_view(
    points_in_camera: &[Point3<f32>],
    camera_from_world: Isometry3<f32>,
) -> Option<DepthView> {
    // Each point as its ray's slopes and its depth, those in front within the slope bound.
    let rays: Vec<[f32; 3]> = points_in_camera
        .iter()
        .filter_map(|p| {
            let inverse = 1.0 / p.z;
            let (sx, sy) = (p.x * inverse, p.y * inverse);
            (p.z > 0.0 && sx.abs() <= MAX_SLOPE && sy.abs() <= MAX_SLOPE).then_some([sx, sy, p.z])
        })
        .collect();
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for [sx, sy, _] in &rays {
        lo = [lo[0].min(*sx), lo[1].min(*sy)];
        hi = [hi[0].max(*sx), hi[1].max(*sy)];
    }
    let count = rays.len();
    let span = [hi[0] - lo[0], hi[1] - lo[1]];
    // A cloud on one line of rays has no area: pitch it by its length instead.
    let area = (span[0] * span[1]).max(span[0].max(span[1]).powi(2) / count.max(1) as f32);
    if count < 2 || !(area.is_finite() && area > 0.0) {
        return None;
    }
    let mut focal = (count as f32 / area).sqrt();
    // An area so small that the focal length overflows gives no view (nor a grid of usize::MAX).
    if !focal.is_finite() {
        return None;
    }
    let size = |focal: f32| span.map(|s| ((s * focal + 0.5).floor() as usize).saturating_add(1));
    while size(focal)[0].saturating_mul(size(focal)[1]) > MAX_VIRTUAL_PIXELS {
        focal *= 0.5;
    }
    let [width, height] = size(focal);
    let pinhole = Pinhole {
        width: width as u32,
        height: height as u32,
        fx: focal,
        fy: focal,
        cx: -lo[0] * focal,
        cy: -lo[1] * focal,
    };
    let mut depth = vec![f32::INFINITY; pinhole.pixel_count()];
    for [sx, sy, z] in rays {
        // The ray's pixel, as `Pinhole::pixel` rounds it (the slopes are what it projects); the
        // slopes lie within the image by construction.
        let (u, v) = (sx * focal + pinhole.cx + 0.5, sy * focal + pinhole.cy + 0.5);
        let (column, row) = (
            (u.max(0.0) as usize).min(width - 1),
            (v.max(0.0) as usize).min(height - 1),
        );
        if let Some(d) = depth.get_mut(row * width + column) {
            *d = d.min(z);
        }
    }
    for d in &mut depth {
        if d.is_infinite() {
            *d = 0.0;
        }
    }
    close_gaps(&mut depth, width, height);
    DepthView::new(pinhole, camera_from_world, depth)
}

/// Closes the short gaps of a row-major depth image (0: no depth) `width` × `height`: along
/// every row, then every column, each run of at most [`MAX_GAP_PIXELS`] pixels without depth
/// between two with depth takes the nearer of those two.
fn close_gaps(depth: &mut [f32], width: usize, height: usize) {
    for row in depth.chunks_mut(width.max(1)) {
        close_row(row);
    }
    close_columns(depth, width, height);
}

/// Closes the short gaps of one row.
fn close_row(row: &mut [f32]) {
    // The last pixel with depth so far: its column and depth.
    let mut last: Option<(usize, f32)> = None;
    for i in 0..row.len() {
        let Some(&z) = row.get(i) else {
            return;
        };
        if z <= 0.0 {
            continue;
        }
        if let Some((j, before)) = last
            && i > j + 1
            && i - j - 1 <= MAX_GAP_PIXELS
            && let Some(gap) = row.get_mut(j + 1..i)
        {
            gap.fill(before.min(z));
        }
        last = Some((i, z));
    }
}

/// Closes the short gaps of every column, row by row (in memory order), remembering the last
/// pixel with depth of each column.
fn close_columns(depth: &mut [f32], width: usize, height: usize) {
    let mut last: Vec<Option<(usize, f32)>> = vec![None; width];
    for row in 0..height {
        for (column, last) in last.iter_mut().enumerate() {
            let Some(&z) = depth.get(row * width + column) else {
                return;
            };
            if z <= 0.0 {
                continue;
            }
            if let Some((r, before)) = *last
                && row > r + 1
                && row - r - 1 <= MAX_GAP_PIXELS
            {
                let fill = before.min(z);
                for k in r + 1..row {
                    if let Some(d) = depth.get_mut(k * width + column) {
                        *d = fill;
                    }
                }
            }
            *last = Some((row, z));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{DepthEncoding, deproject_depth};
    use crate::synthetic::SyntheticScene;
    use graspd_geometry::Seen;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The benchmark table top at a quarter of the D435's resolution, decoded, and the points
    /// in the camera frame.
    fn frame() -> (SyntheticScene, CameraCloud) {
        let synthetic = SyntheticScene::tabletop(160, 120, 96.25);
        let bytes = synthetic.render().float32_metres();
        let image = synthetic.depth_image(&bytes, DepthEncoding::Float32);
        let cloud = deproject_depth(&image).unwrap();
        (synthetic, cloud)
    }

    #[test]
    fn a_depth_image_view_holds_the_measured_depth_at_each_pixel() {
        let (synthetic, cloud) = frame();
        let view = depth_view(
            &cloud,
            Some(&synthetic.intrinsics),
            &synthetic.world_from_camera,
        )
        .unwrap();
        let rendered = synthetic.render();
        assert_eq!(view.depth(), &rendered.depth_m[..]);
        assert_eq!(view.pinhole().width, 160);
        // A point on the table seen at a pixel is on the surface: free. Halfway to the camera
        // it is free; 2 cm beyond it (under the table) it is hidden.
        let camera = Point3::from(synthetic.world_from_camera.translation.vector.cast::<f32>());
        let pixel = 80 * 160 + 40;
        let on_surface = synthetic.world_from_camera.cast::<f32>()
            * synthetic
                .intrinsics
                .deproject(40, 80, rendered.depth_m[pixel]);
        let ray = (on_surface - camera).normalize();
        assert_eq!(view.seen(&on_surface, 0.002), Seen::Free);
        assert_eq!(
            view.seen(&nalgebra::center(&camera, &on_surface), 0.002),
            Seen::Free
        );
        assert_eq!(view.seen(&(on_surface + ray * 0.02), 0.002), Seen::Hidden);
    }

    #[test]
    fn a_clouds_virtual_image_agrees_with_the_depth_image_it_came_from() {
        let (synthetic, cloud) = frame();
        let measured = depth_view(
            &cloud,
            Some(&synthetic.intrinsics),
            &synthetic.world_from_camera,
        )
        .unwrap();
        let plain = CameraCloud::from_points(cloud.points_in_camera.iter().copied());
        let virtual_ = depth_view(&plain, None, &synthetic.world_from_camera).unwrap();
        // The cloud spans the whole image: the virtual one has about its size.
        let k = virtual_.pinhole();
        assert!((150..=170).contains(&k.width), "{k:?}");
        assert!((110..=130).contains(&k.height), "{k:?}");
        assert!(virtual_.depth().iter().all(|&z| z > 0.0));
        // Random points between the camera and 1.5 m: the two views agree on nearly all of them
        // (they differ only near depth edges, where the pixels do not coincide).
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let world_from_camera = synthetic.world_from_camera.cast::<f32>();
        let (mut agree, n) = (0, 20_000);
        for _ in 0..n {
            let z: f32 = rng.random_range(0.05..1.5);
            let u: f32 = rng.random_range(0.0..160.0);
            let v: f32 = rng.random_range(0.0..120.0);
            let p = Point3::new((u - 80.0) / 96.25 * z, (v - 60.0) / 96.25 * z, z);
            let p = world_from_camera * p;
            agree += usize::from(measured.seen(&p, 0.002) == virtual_.seen(&p, 0.002));
        }
        assert!(agree as f32 > 0.97 * n as f32, "{agree} of {n}");
    }

    #[test]
    fn a_virtual_image_keeps_the_nearest_point_and_closes_only_short_gaps() {
        // A 60 × 60 grid of rays 0.01 apart, a floor 1 m away; one ray doubled by a nearer
        // point; a post 0.5 m away 2 rays wide with a slot 3 rays wide beside it; and a 20 × 20
        // block of rays without points.
        let mut points = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                let (sx, sy) = (i as f32 * 0.01, j as f32 * 0.01);
                let slot = (5..8).contains(&i) && (45..55).contains(&j);
                let post = (8..10).contains(&i) && (45..55).contains(&j);
                let block = (20..40).contains(&i) && (20..40).contains(&j);
                if slot || block {
                    continue;
                }
                let z = if post { 0.5 } else { 1.0 };
                points.push(Point3::new(sx * z, sy * z, z));
                if (i, j) == (3, 4) {
                    points.push(Point3::new(sx * 0.5, sy * 0.5, 0.5));
                }
            }
        }
        let view = virtual_view(&points, Isometry3::identity()).unwrap();
        let seen = |sx: f32, sy: f32, z: f32| view.seen(&Point3::new(sx * z, sy * z, z), 0.001);
        assert_eq!(seen(0.03, 0.04, 0.4), Seen::Free);
        assert_eq!(seen(0.03, 0.04, 0.7), Seen::Hidden);
        assert_eq!(seen(0.15, 0.15, 0.9), Seen::Free);
        assert_eq!(seen(0.15, 0.15, 1.1), Seen::Hidden);
        // The slot is free up to the post's depth, the nearer of its bounds.
        assert_eq!(seen(0.06, 0.5, 0.45), Seen::Free);
        assert_eq!(seen(0.06, 0.5, 0.7), Seen::Hidden);
        // The block is too wide to close.
        assert_eq!(seen(0.30, 0.30, 0.5), Seen::NoDepth);
        assert_eq!(seen(0.8, 0.1, 0.5), Seen::OutOfView);
        assert!(virtual_view(&points[..1], Isometry3::identity()).is_none());
        assert!(virtual_view(&[Point3::new(0.0, 0.0, -1.0); 3], Isometry3::identity()).is_none());
    }

    #[test]
    fn only_short_runs_between_depths_are_closed() {
        // One row: open at the left border, a 2-pixel gap, a run one longer than the longest
        // closed, and open at the right border.
        let long = MAX_GAP_PIXELS + 1;
        let mut row = vec![0.0, 0.0, 0.8, 0.0, 0.0, 0.6];
        row.extend(std::iter::repeat_n(0.0, long));
        row.extend([0.7, 0.0]);
        let width = row.len();
        close_gaps(&mut row, width, 1);
        assert_eq!(&row[..6], &[0.0, 0.0, 0.8, 0.6, 0.6, 0.6]);
        assert!(row[6..6 + long].iter().all(|&z| z == 0.0));
        assert_eq!(&row[6 + long..], &[0.7, 0.0]);
        // The same along a column.
        let mut column = vec![0.5, 0.0, 0.9];
        close_gaps(&mut column, 1, 3);
        assert_eq!(column, vec![0.5, 0.5, 0.9]);
    }
}
