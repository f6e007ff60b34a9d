//! Input decoding: packed float32 point clouds and depth images (uint16 or float32) with pinhole
//! intrinsics, into points in the camera's optical frame (x right, y down, z forward).
//!
//! Invalid points (NaN, Inf, all zero; pixels without depth) are dropped and counted, never
//! refused. Structural problems (lengths that do not add up, a focal length that cannot
//! deproject) are [`PerceptionError`]s naming the field.

use std::time::{Duration, Instant};

use nalgebra::Point3;

use crate::error::PerceptionError;

/// Metres per uint16 depth unit when a request leaves `depth_scale` at zero (1 mm, as a
/// RealSense D435 streams by default).
pub const DEFAULT_DEPTH_SCALE: f64 = 0.001;

/// Most input points (or pixels) one frame may carry: indices are 32-bit.
pub const MAX_INPUT_POINTS: usize = u32::MAX as usize - 1;

/// Pinhole intrinsics of a rectified depth camera, in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraIntrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point, column, pixels.
    pub cx: f64,
    /// Principal point, row, pixels.
    pub cy: f64,
}

impl CameraIntrinsics {
    /// Checks the intrinsics can deproject: a non-empty image, finite positive focal lengths and
    /// a finite principal point. `field` prefixes the field names (`depth_image.intrinsics`).
    ///
    /// # Errors
    /// [`PerceptionError::InvalidValue`] naming the first bad field, e.g.
    /// `depth_image.intrinsics.fx`.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        // The pipeline computes in single precision: a double beyond its range is not finite.
        let positive = |field, value: f64| {
            if single_finite(value) && value > 0.0 {
                Ok(())
            } else {
                Err(PerceptionError::InvalidValue {
                    field,
                    value,
                    expected: "a finite value > 0 (within single precision)",
                })
            }
        };
        let finite = |field, value: f64| {
            if single_finite(value) {
                Ok(())
            } else {
                Err(PerceptionError::InvalidValue {
                    field,
                    value,
                    expected: "a finite value (within single precision)",
                })
            }
        };
        positive("depth_image.intrinsics.width", f64::from(self.width))?;
        positive("depth_image.intrinsics.height", f64::from(self.height))?;
        positive("depth_image.intrinsics.fx", self.fx)?;
        positive("depth_image.intrinsics.fy", self.fy)?;
        finite("depth_image.intrinsics.cx", self.cx)?;
        finite("depth_image.intrinsics.cy", self.cy)?;
        Ok(())
    }

    /// Pixels in the image.
    #[must_use]
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The camera-frame point seen at column `u`, row `v` at depth `z` metres.
    #[must_use]
    #[inline]
    pub fn deproject(&self, u: u32, v: u32, z: f32) -> Point3<f32> {
        let x = (f64::from(u) - self.cx) / self.fx;
        let y = (f64::from(v) - self.cy) / self.fy;
        Point3::new(x as f32 * z, y as f32 * z, z)
    }
}

/// How a depth image's pixels are stored.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum DepthEncoding {
    /// Little-endian uint16, in units of `depth_scale` metres; 0 is "no depth".
    Uint16 {
        /// Metres per unit (see [`DEFAULT_DEPTH_SCALE`]).
        depth_scale: f64,
    },
    /// Little-endian float32, metres; 0, negative, NaN and Inf are "no depth".
    Float32,
}

impl DepthEncoding {
    /// Bytes per pixel.
    #[must_use]
    pub fn bytes_per_pixel(&self) -> usize {
        match self {
            Self::Uint16 { .. } => 2,
            Self::Float32 => 4,
        }
    }
}

/// A borrowed depth image: row-major, `width × height` pixels.
#[derive(Debug, Clone, Copy)]
pub struct DepthImage<'a> {
    /// Intrinsics that deproject it.
    pub intrinsics: CameraIntrinsics,
    /// Pixel encoding.
    pub encoding: DepthEncoding,
    /// The pixels, `width × height × bytes_per_pixel` bytes.
    pub data: &'a [u8],
    /// Optional packed r, g, b per pixel (empty: none).
    pub rgb: &'a [u8],
}

/// Where the points of a [`CameraCloud`] came from in its depth image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PixelMap {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// For each point, its pixel as `row × width + column`.
    pub pixel_of_point: Vec<u32>,
}

/// Valid points in the camera's optical frame, with what was dropped on the way.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CameraCloud {
    /// Finite, non-zero points, metres, camera frame.
    pub points_in_camera: Vec<Point3<f32>>,
    /// Colour per point when the input had it.
    pub rgb: Option<Vec<[u8; 3]>>,
    /// Pixel per point when the input was a depth image.
    pub pixels: Option<PixelMap>,
    /// Points (or pixels) in the input.
    pub input_points: usize,
    /// Input points dropped as invalid (NaN, Inf, all zero, no depth).
    pub invalid_points: usize,
    /// Time spent decoding.
    pub decode_time: Duration,
}

impl CameraCloud {
    /// A cloud of points already decoded (invalid ones are still dropped and counted).
    #[must_use]
    pub fn from_points(points_in_camera: impl IntoIterator<Item = Point3<f32>>) -> Self {
        let mut input_points = 0;
        let points_in_camera: Vec<_> = points_in_camera
            .into_iter()
            .inspect(|_| input_points += 1)
            .filter(is_valid_point)
            .collect();
        let invalid_points = input_points - points_in_camera.len();
        Self {
            points_in_camera,
            input_points,
            invalid_points,
            ..Self::default()
        }
    }

    /// Valid points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points_in_camera.len()
    }

    /// Whether no point is valid.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points_in_camera.is_empty()
    }
}

#[inline]
fn is_valid_point(p: &Point3<f32>) -> bool {
    p.x.is_finite()
        && p.y.is_finite()
        && p.z.is_finite()
        && !(p.x == 0.0 && p.y == 0.0 && p.z == 0.0)
}

fn too_many(field: &'static str, count: usize) -> Result<(), PerceptionError> {
    if count > MAX_INPUT_POINTS {
        Err(PerceptionError::TooManyPoints {
            field,
            count,
            max: MAX_INPUT_POINTS,
        })
    } else {
        Ok(())
    }
}

/// Decodes a packed point cloud: `xyz` holds little-endian float32 triples (12 bytes a point,
/// metres, camera frame); `rgb`, when not empty, uint8 triples in the same order.
///
/// ```
/// use graspd_perception::decode_point_cloud;
/// let xyz: Vec<u8> = [0.1f32, 0.2, 0.5, f32::NAN, 0.0, 1.0]
///     .iter().flat_map(|v| v.to_le_bytes()).collect();
/// let cloud = decode_point_cloud(&xyz, &[]).unwrap();
/// assert_eq!((cloud.input_points, cloud.invalid_points, cloud.len()), (2, 1, 1));
/// ```
///
/// # Errors
/// `point_cloud.xyz` not a multiple of 12 bytes; `point_cloud.rgb` neither empty nor 3 bytes a
/// point; more than [`MAX_INPUT_POINTS`] points.
pub fn decode_point_cloud(xyz: &[u8], rgb: &[u8]) -> Result<CameraCloud, PerceptionError> {
    let start = Instant::now();
    let (records, rest) = xyz.as_chunks::<12>();
    if !rest.is_empty() {
        return Err(PerceptionError::Misaligned {
            field: "point_cloud.xyz",
            len: xyz.len(),
            stride: 12,
            record: "3 little-endian float32 a point",
        });
    }
    too_many("point_cloud.xyz", records.len())?;
    let colours = if rgb.is_empty() {
        None
    } else {
        let (c, rest) = rgb.as_chunks::<3>();
        if !rest.is_empty() || c.len() != records.len() {
            return Err(PerceptionError::LengthMismatch {
                field: "point_cloud.rgb",
                expected: records.len() * 3,
                actual: rgb.len(),
                reason: format!("{} points × 3 bytes, or empty", records.len()),
            });
        }
        Some(c)
    };
    let mut points_in_camera = Vec::with_capacity(records.len());
    let mut rgb_out = colours.map(|c| Vec::with_capacity(c.len()));
    for (i, r) in records.iter().enumerate() {
        let [x0, x1, x2, x3, y0, y1, y2, y3, z0, z1, z2, z3] = *r;
        let p = Point3::new(
            f32::from_le_bytes([x0, x1, x2, x3]),
            f32::from_le_bytes([y0, y1, y2, y3]),
            f32::from_le_bytes([z0, z1, z2, z3]),
        );
        if is_valid_point(&p) {
            points_in_camera.push(p);
            if let (Some(out), Some(c)) = (rgb_out.as_mut(), colours.and_then(|c| c.get(i))) {
                out.push(*c);
            }
        }
    }
    let invalid_points = records.len() - points_in_camera.len();
    Ok(CameraCloud {
        points_in_camera,
        rgb: rgb_out,
        pixels: None,
        input_points: records.len(),
        invalid_points,
        decode_time: start.elapsed(),
    })
}

/// Deprojects a depth image into camera-frame points, keeping each point's pixel.
///
/// Column `u`, row `v` at depth `z` becomes `((u − cx)·z/fx, (v − cy)·z/fy, z)`.
///
/// ```
/// use graspd_perception::{deproject_depth, CameraIntrinsics, DepthEncoding, DepthImage};
/// let intrinsics = CameraIntrinsics { width: 2, height: 1, fx: 100.0, fy: 100.0, cx: 0.0, cy: 0.0 };
/// let data: Vec<u8> = [0u16, 500].iter().flat_map(|v| v.to_le_bytes()).collect();
/// let image = DepthImage {
///     intrinsics, encoding: DepthEncoding::Uint16 { depth_scale: 0.001 }, data: &data, rgb: &[],
/// };
/// let cloud = deproject_depth(&image).unwrap();
/// assert_eq!(cloud.invalid_points, 1);
/// assert!((cloud.points_in_camera[0].x - 0.005).abs() < 1e-6);
/// assert_eq!(cloud.pixels.unwrap().pixel_of_point, vec![1]);
/// ```
///
/// # Errors
/// Bad intrinsics (`depth_image.intrinsics.fx`, …), a bad `depth_image.depth_scale`,
/// `depth_image.data` not `width × height × bytes per pixel` long, `depth_image.rgb` neither
/// empty nor 3 bytes a pixel.
pub fn deproject_depth(image: &DepthImage<'_>) -> Result<CameraCloud, PerceptionError> {
    let start = Instant::now();
    let k = &image.intrinsics;
    let colours = check_depth_image(image)?;
    let pixels = k.pixel_count();
    let (points_in_camera, pixel_of_point) = deproject_pixels(image)?;
    let rgb = colours.map(|c| {
        pixel_of_point
            .iter()
            .map(|&p| c.get(p as usize).copied().unwrap_or_default())
            .collect()
    });
    let invalid_points = pixels - points_in_camera.len();
    Ok(CameraCloud {
        points_in_camera,
        rgb,
        pixels: Some(PixelMap {
            width: k.width,
            height: k.height,
            pixel_of_point,
        }),
        input_points: pixels,
        invalid_points,
        decode_time: start.elapsed(),
    })
}

/// Checks a depth image's intrinsics and that its pixel data and colours (if any) have the
/// image's size; returns the colours, one r, g, b triple a pixel.
fn check_depth_image<'a>(image: &DepthImage<'a>) -> Result<Option<&'a [[u8; 3]]>, PerceptionError> {
    let k = &image.intrinsics;
    k.validate()?;
    let pixels = k.pixel_count();
    too_many("depth_image.data", pixels)?;
    let bpp = image.encoding.bytes_per_pixel();
    if image.data.len() != pixels.saturating_mul(bpp) {
        return Err(PerceptionError::LengthMismatch {
            field: "depth_image.data",
            expected: pixels.saturating_mul(bpp),
            actual: image.data.len(),
            reason: format!("{} × {} pixels × {bpp} bytes", k.width, k.height),
        });
    }
    if image.rgb.is_empty() {
        return Ok(None);
    }
    let (c, rest) = image.rgb.as_chunks::<3>();
    if !rest.is_empty() || c.len() != pixels {
        return Err(PerceptionError::LengthMismatch {
            field: "depth_image.rgb",
            expected: pixels * 3,
            actual: image.rgb.len(),
            reason: format!("{} × {} pixels × 3 bytes, or empty", k.width, k.height),
        });
    }
    Ok(Some(c))
}

/// Deprojects every pixel with depth of a checked image, row by row: the camera-frame points
/// and, for each, its pixel (`row × width + column`).
///
/// # Errors
/// A uint16 `depth_scale` that is not finite and positive (`depth_image.depth_scale`).
fn deproject_pixels(
    image: &DepthImage<'_>,
) -> Result<(Vec<Point3<f32>>, Vec<u32>), PerceptionError> {
    let k = &image.intrinsics;
    let pixels = k.pixel_count();
    let width = k.width as usize;
    // Per-column and per-row ray slopes, so each pixel costs two multiplies.
    let slope_x: Vec<f32> = (0..k.width)
        .map(|u| ((f64::from(u) - k.cx) / k.fx) as f32)
        .collect();
    let slope_y: Vec<f32> = (0..k.height)
        .map(|v| ((f64::from(v) - k.cy) / k.fy) as f32)
        .collect();

    let mut points_in_camera = Vec::with_capacity(pixels);
    let mut pixel_of_point = Vec::with_capacity(pixels);
    match image.encoding {
        DepthEncoding::Uint16 { depth_scale } => {
            if !(depth_scale.is_finite() && depth_scale > 0.0) {
                return Err(PerceptionError::InvalidValue {
                    field: "depth_image.depth_scale",
                    value: depth_scale,
                    expected: "a finite value > 0 metres per unit",
                });
            }
            let scale = depth_scale as f32;
            let (px, _) = image.data.as_chunks::<2>();
            for (row, line) in px.chunks_exact(width).enumerate() {
                push_row(
                    &mut points_in_camera,
                    &mut pixel_of_point,
                    &slope_x,
                    slope_y.get(row).copied().unwrap_or(0.0),
                    row * width,
                    line.iter()
                        .map(|b| f32::from(u16::from_le_bytes(*b)) * scale),
                );
            }
        }
        DepthEncoding::Float32 => {
            let (px, _) = image.data.as_chunks::<4>();
            for (row, line) in px.chunks_exact(width).enumerate() {
                push_row(
                    &mut points_in_camera,
                    &mut pixel_of_point,
                    &slope_x,
                    slope_y.get(row).copied().unwrap_or(0.0),
                    row * width,
                    line.iter().map(|b| f32::from_le_bytes(*b)),
                );
            }
        }
    }
    Ok((points_in_camera, pixel_of_point))
}

/// Deprojects one image row of depths (metres), keeping the valid ones.
#[inline]
fn push_row(
    points_in_camera: &mut Vec<Point3<f32>>,
    pixel_of_point: &mut Vec<u32>,
    slope_x: &[f32],
    slope_y: f32,
    first_pixel: usize,
    depths: impl Iterator<Item = f32>,
) {
    for ((col, z), sx) in depths.enumerate().zip(slope_x) {
        if z > 0.0 && z.is_finite() {
            points_in_camera.push(Point3::new(sx * z, slope_y * z, z));
            pixel_of_point.push((first_pixel + col) as u32);
        }
    }
}

/// Whether `value` is finite once cast to single precision, as the pipeline computes.
#[must_use]
pub fn single_finite(value: f64) -> bool {
    (value as f32).is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pack(values: &[f32]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    #[test]
    fn point_cloud_drops_and_counts_invalid_points() {
        let xyz = pack(&[
            0.1,
            0.2,
            0.5, // valid
            f32::NAN,
            0.0,
            1.0, // NaN
            0.0,
            0.0,
            0.0, // all zero
            1.0,
            f32::INFINITY,
            1.0, // Inf
            0.0,
            0.0,
            0.7, // valid (only x, y zero)
            -0.3,
            0.1,
            f32::NEG_INFINITY, // -Inf
        ]);
        let rgb: Vec<u8> = (0..18).collect();
        let cloud = decode_point_cloud(&xyz, &rgb).unwrap();
        assert_eq!(cloud.input_points, 6);
        assert_eq!(cloud.invalid_points, 4);
        assert_eq!(
            cloud.points_in_camera,
            vec![Point3::new(0.1, 0.2, 0.5), Point3::new(0.0, 0.0, 0.7)]
        );
        assert_eq!(cloud.rgb, Some(vec![[0, 1, 2], [12, 13, 14]]));
        assert!(cloud.pixels.is_none());
        let plain = decode_point_cloud(&xyz, &[]).unwrap();
        assert!(plain.rgb.is_none());
        assert!(decode_point_cloud(&[], &[]).unwrap().is_empty());
    }

    #[test]
    fn point_cloud_errors_name_the_field() {
        let xyz = pack(&[0.1, 0.2, 0.5, 0.1, 0.2, 0.5]);
        let e = decode_point_cloud(&xyz[..13], &[]).unwrap_err();
        assert_eq!(e.field(), "point_cloud.xyz");
        assert!(
            e.to_string().starts_with("point_cloud.xyz: 13 bytes"),
            "{e}"
        );
        let e = decode_point_cloud(&xyz, &[1, 2, 3]).unwrap_err();
        assert_eq!(e.field(), "point_cloud.rgb");
        assert!(e.to_string().contains("expected 6 bytes"), "{e}");
    }

    fn intrinsics() -> CameraIntrinsics {
        CameraIntrinsics {
            width: 3,
            height: 2,
            fx: 100.0,
            fy: 200.0,
            cx: 1.0,
            cy: 0.5,
        }
    }

    #[test]
    fn uint16_depth_deprojects_hand_computed_pixels() {
        // Row 0: 0 (no depth), 500, 1000; row 1: 1000, 0, 2000 (units of 1 mm).
        let data: Vec<u8> = [0u16, 500, 1000, 1000, 0, 2000]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let rgb: Vec<u8> = (0..18).collect();
        let image = DepthImage {
            intrinsics: intrinsics(),
            encoding: DepthEncoding::Uint16 { depth_scale: 0.001 },
            data: &data,
            rgb: &rgb,
        };
        let cloud = deproject_depth(&image).unwrap();
        assert_eq!((cloud.input_points, cloud.invalid_points), (6, 2));
        let pixels = cloud.pixels.as_ref().unwrap();
        assert_eq!(pixels.pixel_of_point, vec![1, 2, 3, 5]);
        assert_eq!((pixels.width, pixels.height), (3, 2));
        // (u, v, z) → ((u − 1)·z/100, (v − 0.5)·z/200, z).
        let expected = [
            Point3::new(0.0, -0.5 * 0.5 / 200.0, 0.5),
            Point3::new(0.01, -0.5 / 200.0, 1.0),
            Point3::new(-0.01, 0.5 / 200.0, 1.0),
            Point3::new(0.02, 0.5 * 2.0 / 200.0, 2.0),
        ];
        for (p, e) in cloud.points_in_camera.iter().zip(&expected) {
            assert!((p - e).norm() < 1e-6, "{p} vs {e}");
        }
        assert_eq!(
            cloud.rgb,
            Some(vec![[3, 4, 5], [6, 7, 8], [9, 10, 11], [15, 16, 17]])
        );
        // The helper agrees.
        assert!((intrinsics().deproject(2, 0, 1.0) - expected[1]).norm() < 1e-6);
    }

    #[test]
    fn float32_depth_drops_nan_inf_zero_and_negative() {
        let data = pack(&[f32::NAN, 0.5, 0.0, f32::INFINITY, -1.0, 2.0]);
        let image = DepthImage {
            intrinsics: intrinsics(),
            encoding: DepthEncoding::Float32,
            data: &data,
            rgb: &[],
        };
        let cloud = deproject_depth(&image).unwrap();
        assert_eq!((cloud.input_points, cloud.invalid_points), (6, 4));
        assert_eq!(cloud.pixels.unwrap().pixel_of_point, vec![1, 5]);
        assert!((cloud.points_in_camera[0] - Point3::new(0.0, -0.00125, 0.5)).norm() < 1e-7);
        assert!((cloud.points_in_camera[1] - Point3::new(0.02, 0.005, 2.0)).norm() < 1e-7);
    }

    #[test]
    fn depth_errors_name_the_field() {
        let data = vec![0u8; 12];
        let ok = DepthImage {
            intrinsics: intrinsics(),
            encoding: DepthEncoding::Uint16 { depth_scale: 0.001 },
            data: &data,
            rgb: &[],
        };
        let field = |image: DepthImage<'_>| deproject_depth(&image).unwrap_err().field();
        // 12 bytes is 3 × 2 × 2: right for uint16, wrong for float32.
        assert!(deproject_depth(&ok).is_ok());
        assert_eq!(
            field(DepthImage {
                encoding: DepthEncoding::Float32,
                ..ok
            }),
            "depth_image.data"
        );
        assert_eq!(
            field(DepthImage {
                data: &data[..10],
                ..ok
            }),
            "depth_image.data"
        );
        assert_eq!(field(DepthImage { rgb: &[0; 4], ..ok }), "depth_image.rgb");
        let with = |f: fn(&mut CameraIntrinsics)| {
            let mut k = intrinsics();
            f(&mut k);
            DepthImage {
                intrinsics: k,
                ..ok
            }
        };
        assert_eq!(field(with(|k| k.fx = 0.0)), "depth_image.intrinsics.fx");
        assert_eq!(
            field(with(|k| k.fy = f64::NAN)),
            "depth_image.intrinsics.fy"
        );
        assert_eq!(
            field(with(|k| k.cx = f64::INFINITY)),
            "depth_image.intrinsics.cx"
        );
        assert_eq!(field(with(|k| k.width = 0)), "depth_image.intrinsics.width");
        assert_eq!(
            field(DepthImage {
                encoding: DepthEncoding::Uint16 { depth_scale: 0.0 },
                ..ok
            }),
            "depth_image.depth_scale"
        );
        let e = deproject_depth(&DepthImage {
            data: &data[..10],
            ..ok
        })
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "depth_image.data: expected 12 bytes (3 × 2 pixels × 2 bytes), got 10"
        );
    }
}
