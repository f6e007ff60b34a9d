//! Synthetic depth frames for tests and benchmarks: a pinhole camera over a table (the world
//! plane z = 0) with boxes, standing and lying cylinders, cups and spheres on it, ray cast per
//! pixel, with the D435-like noise σ(z) = 0.001·z² m and 1 mm quantisation. What the camera sees
//! of a point ([`SyntheticScene::sees`]) is the ground truth the visibility tests check against.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cloud::{CameraIntrinsics, DepthEncoding, DepthImage};

/// A solid standing in the scene, world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// An axis-aligned box.
    Box {
        /// Smallest corner.
        min: Point3<f64>,
        /// Largest corner.
        max: Point3<f64>,
    },
    /// A cylinder with a vertical (world z) axis.
    Cylinder {
        /// Centre of its bottom face.
        base: Point3<f64>,
        /// Radius.
        radius: f64,
        /// Height along +z.
        height: f64,
    },
    /// A cylinder lying on its side, its axis along world x.
    LyingCylinder {
        /// Centre of its axis.
        centre: Point3<f64>,
        /// Radius.
        radius: f64,
        /// Length along x.
        length: f64,
    },
    /// A sphere.
    Sphere {
        /// Centre.
        centre: Point3<f64>,
        /// Radius.
        radius: f64,
    },
    /// A cup (a mug without its handle): a hollow cylinder with a vertical axis, open at the top,
    /// closed by a bottom.
    Cup {
        /// Centre of its bottom face.
        base: Point3<f64>,
        /// Outer radius.
        radius: f64,
        /// Wall thickness (the inner radius is `radius − wall`).
        wall: f64,
        /// Height along +z, rim included.
        height: f64,
        /// Thickness of the bottom (the inside's floor is this far above `base`).
        bottom: f64,
    },
}

/// What a pixel of a synthetic frame sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hit {
    /// Nothing within range.
    None,
    /// The table.
    Table,
    /// The primitive with this index.
    Object(usize),
}

/// A camera over a table with objects.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticScene {
    /// The camera's intrinsics.
    pub intrinsics: CameraIntrinsics,
    /// The camera's optical frame (x right, y down, z forward) in the world.
    pub world_from_camera: Isometry3<f64>,
    /// Objects on the table.
    pub primitives: Vec<Primitive>,
    /// Depth beyond which a pixel has no depth, metres.
    pub max_range: f64,
    /// Whether to add σ(z) = 0.001·z² noise.
    pub noise: bool,
    /// Noise seed.
    pub seed: u64,
}

/// A rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticFrame {
    /// Depth per pixel, metres along the optical axis, row-major (0: none).
    pub depth_m: Vec<f32>,
    /// What each pixel sees.
    pub hits: Vec<Hit>,
}

impl SyntheticFrame {
    /// The depth as little-endian uint16 millimetres (quantised), for [`DepthEncoding::Uint16`]
    /// with `depth_scale` 0.001.
    #[must_use]
    pub fn uint16_millimetres(&self) -> Vec<u8> {
        self.depth_m
            .iter()
            .flat_map(|&z| ((z * 1000.0).round().clamp(0.0, 65535.0) as u16).to_le_bytes())
            .collect()
    }

    /// The depth as little-endian float32 metres.
    #[must_use]
    pub fn float32_metres(&self) -> Vec<u8> {
        self.depth_m.iter().flat_map(|z| z.to_le_bytes()).collect()
    }
}

/// The optical frame of a camera at `eye` looking at `target`, image "up" toward world +z.
#[must_use]
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z
        .cross(&Vector3::z())
        .try_normalize(1e-9)
        .unwrap_or(Vector3::x());
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

impl SyntheticScene {
    /// A 640×480 D435 (fx = fy = 385, cx = 320, cy = 240, noisy, 3 m range) at `eye` looking at
    /// `target`, over `primitives`, its noise drawn from `seed`.
    #[must_use]
    pub fn d435_at(
        eye: &Point3<f64>,
        target: &Point3<f64>,
        primitives: Vec<Primitive>,
        seed: u64,
    ) -> Self {
        Self {
            intrinsics: CameraIntrinsics {
                width: 640,
                height: 480,
                fx: 385.0,
                fy: 385.0,
                cx: 320.0,
                cy: 240.0,
            },
            world_from_camera: look_at(eye, target),
            primitives,
            max_range: 3.0,
            noise: true,
            seed,
        }
    }

    /// The benchmark frame: a 640×480 D435 (fx = fy = 385, cx = 320, cy = 240) 0.6 m above the
    /// table, tilted 55° down, looking at three boxes, two cylinders and a ball; every pixel
    /// sees the table or an object (≈ 307k valid points).
    #[must_use]
    pub fn d435_tabletop() -> Self {
        Self::tabletop(640, 480, 385.0)
    }

    /// The same scene at another resolution (focal length in pixels scales with it).
    #[must_use]
    pub fn tabletop(width: u32, height: u32, focal: f64) -> Self {
        let tilt = 55f64.to_radians();
        let height_m = 0.6;
        let eye = Point3::new(0.0, -height_m / tilt.tan(), height_m);
        let world_from_camera = look_at(&eye, &Point3::origin());
        let b = |min: [f64; 3], max: [f64; 3]| Primitive::Box {
            min: Point3::from(min),
            max: Point3::from(max),
        };
        let primitives = vec![
            b([-0.12, -0.05, 0.0], [-0.06, 0.03, 0.10]),
            b([0.0, -0.03, 0.0], [0.05, 0.02, 0.04]),
            b([0.08, 0.06, 0.0], [0.16, 0.11, 0.025]),
            Primitive::Cylinder {
                base: Point3::new(-0.02, 0.10, 0.0),
                radius: 0.035,
                height: 0.12,
            },
            Primitive::Cylinder {
                base: Point3::new(0.12, -0.06, 0.0),
                radius: 0.02,
                height: 0.07,
            },
            Primitive::Sphere {
                centre: Point3::new(-0.15, 0.12, 0.03),
                radius: 0.03,
            },
        ];
        Self {
            intrinsics: CameraIntrinsics {
                width,
                height,
                fx: focal,
                fy: focal,
                cx: f64::from(width) / 2.0,
                cy: f64::from(height) / 2.0,
            },
            world_from_camera,
            primitives,
            max_range: 3.0,
            noise: true,
            seed: 1,
        }
    }

    /// Ray casts every pixel.
    #[must_use]
    pub fn render(&self) -> SyntheticFrame {
        let k = &self.intrinsics;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let origin = Point3::from(self.world_from_camera.translation.vector);
        let rotation = self.world_from_camera.rotation;
        let n = k.pixel_count();
        let mut depth_m = Vec::with_capacity(n);
        let mut hits = Vec::with_capacity(n);
        for v in 0..k.height {
            for u in 0..k.width {
                let ray_in_camera = Vector3::new(
                    (f64::from(u) - k.cx) / k.fx,
                    (f64::from(v) - k.cy) / k.fy,
                    1.0,
                );
                let dir = rotation * ray_in_camera;
                let (t, hit) = self.cast(&origin, &dir);
                if hit == Hit::None || t > self.max_range {
                    depth_m.push(0.0);
                    hits.push(Hit::None);
                    continue;
                }
                let mut z = t;
                if self.noise {
                    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
                    let u2: f64 = rng.random_range(0.0..1.0);
                    let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    z += 0.001 * t * t * g;
                }
                depth_m.push(z as f32);
                hits.push(hit);
            }
        }
        SyntheticFrame { depth_m, hits }
    }

    /// A depth image over `data` (bytes from [`SyntheticFrame`]).
    #[must_use]
    pub fn depth_image<'a>(&self, data: &'a [u8], encoding: DepthEncoding) -> DepthImage<'a> {
        DepthImage {
            intrinsics: self.intrinsics,
            encoding,
            data,
            rgb: &[],
        }
    }

    /// Whether the camera sees the world point `p`: nothing (object or table) lies on the ray
    /// from the optical centre to it, short of `tolerance` metres before it. A point on a
    /// visible surface is seen; one behind a surface, inside an object or under the table is
    /// not. Noise-free, the whole ray (no field of view, no range).
    #[must_use]
    pub fn sees(&self, p: &Point3<f64>, tolerance: f64) -> bool {
        let origin = Point3::from(self.world_from_camera.translation.vector);
        let to = p - origin;
        let length = to.norm();
        if length <= EPS {
            return true;
        }
        let (t, _) = self.cast(&origin, &(to / length));
        t >= length - tolerance
    }

    /// Nearest hit along `origin + t·dir` (`t` is the optical-axis depth for rays whose camera z
    /// component is 1).
    fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> (f64, Hit) {
        let mut best = (f64::INFINITY, Hit::None);
        if dir.z < 0.0 {
            best = (-origin.z / dir.z, Hit::Table);
        }
        for (i, p) in self.primitives.iter().enumerate() {
            if let Some(t) = intersect(p, origin, dir)
                && t < best.0
            {
                best = (t, Hit::Object(i));
            }
        }
        best
    }
}

/// Where a ray, projected onto the plane of a circle of `radius` about the origin (`o` its start
/// relative to the centre, `d` its direction), enters the circle.
fn circle_entry(o: [f64; 2], d: [f64; 2], radius: f64) -> Option<f64> {
    let a = d[0] * d[0] + d[1] * d[1];
    if a <= 1e-9 {
        return None;
    }
    let b = o[0] * d[0] + o[1] * d[1];
    let c = o[0] * o[0] + o[1] * o[1] - radius * radius;
    let disc = b * b - a * c;
    (disc >= 0.0).then(|| (-b - disc.sqrt()) / a)
}

/// Rays closer than this to parallel with a face count as parallel, and hits nearer than this
/// to the ray's start are ignored.
const EPS: f64 = 1e-9;

/// The ray parameter `t` of the nearest hit of `o + t·d` (t > 0) on the primitive's surface.
fn intersect(p: &Primitive, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    match p {
        Primitive::Box { min, max } => intersect_box(min, max, o, d),
        Primitive::Sphere { centre, radius } => intersect_sphere(centre, *radius, o, d),
        Primitive::Cylinder {
            base,
            radius,
            height,
        } => intersect_cylinder(base, *radius, *height, o, d),
        Primitive::LyingCylinder {
            centre,
            radius,
            length,
        } => intersect_lying_cylinder(centre, *radius, *length, o, d),
        Primitive::Cup {
            base,
            radius,
            wall,
            height,
            bottom,
        } => intersect_cup(base, *radius, *wall, *height, *bottom, o, d),
    }
}

/// An axis-aligned box, by the slab method.
fn intersect_box(
    min: &Point3<f64>,
    max: &Point3<f64>,
    o: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<f64> {
    let mut t0 = 0.0f64;
    let mut t1 = f64::INFINITY;
    for a in 0..3 {
        let (oa, da, lo, hi) = (o[a], d[a], min[a], max[a]);
        if da.abs() < EPS {
            if oa < lo || oa > hi {
                return None;
            }
        } else {
            let (mut ta, mut tb) = ((lo - oa) / da, (hi - oa) / da);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
    }
    (t0 > EPS).then_some(t0)
}

/// A sphere: the nearer root of the quadratic.
fn intersect_sphere(
    centre: &Point3<f64>,
    radius: f64,
    o: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<f64> {
    let oc = o - centre;
    let a = d.norm_squared();
    let b = oc.dot(d);
    let c = oc.norm_squared() - radius * radius;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / a;
    (t > EPS).then_some(t)
}

/// A standing cylinder: its side and its top cap (the bottom lies on the table).
fn intersect_cylinder(
    base: &Point3<f64>,
    radius: f64,
    height: f64,
    o: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<f64> {
    let top = base.z + height;
    let mut best: Option<f64> = None;
    let mut take = |t: f64| {
        if t > EPS && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    // Side.
    if let Some(t) = circle_entry([o.x - base.x, o.y - base.y], [d.x, d.y], radius) {
        let z = o.z + t * d.z;
        if z >= base.z && z <= top {
            take(t);
        }
    }
    // Top cap.
    if d.z.abs() > EPS {
        let t = (top - o.z) / d.z;
        let (x, y) = (o.x + t * d.x - base.x, o.y + t * d.y - base.y);
        if x * x + y * y <= radius * radius {
            take(t);
        }
    }
    best
}

/// A cup: the outer side from outside, the rim (an annulus at the top), the inner side from
/// inside (where a ray that came in over the rim leaves the inner circle) and the inside's floor.
/// The nearest of these is the hit: a ray that meets the outer side first never reaches the
/// inside, and one that comes in over the rim meets the inner side or the floor first.
fn intersect_cup(
    base: &Point3<f64>,
    radius: f64,
    wall: f64,
    height: f64,
    bottom: f64,
    o: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<f64> {
    let inner = (radius - wall).max(0.0);
    let (top, floor) = (base.z + height, base.z + bottom.min(height));
    let (ox, oy) = (o.x - base.x, o.y - base.y);
    let mut best: Option<f64> = None;
    let mut take = |t: f64| {
        if t > EPS && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    // Outer side, entered from outside.
    if let Some(t) = circle_entry([ox, oy], [d.x, d.y], radius) {
        let z = o.z + t * d.z;
        if z >= base.z && z <= top {
            take(t);
        }
    }
    // Rim and floor: horizontal faces at their heights, an annulus and the inner disc.
    if d.z.abs() > EPS {
        for (z, r_min, r_max) in [(top, inner, radius), (floor, 0.0, inner)] {
            let t = (z - o.z) / d.z;
            let r2 = (ox + t * d.x).powi(2) + (oy + t * d.y).powi(2);
            if r2 >= r_min * r_min && r2 <= r_max * r_max {
                take(t);
            }
        }
    }
    // Inner side, met from inside: where the ray leaves the inner circle.
    let a = d.x * d.x + d.y * d.y;
    if a > EPS {
        let b = ox * d.x + oy * d.y;
        let c = ox * ox + oy * oy - inner * inner;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b + disc.sqrt()) / a;
            let z = o.z + t * d.z;
            if z >= floor && z <= top {
                take(t);
            }
        }
    }
    best
}

/// A cylinder lying along world x: its side and both end caps.
fn intersect_lying_cylinder(
    centre: &Point3<f64>,
    radius: f64,
    length: f64,
    o: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<f64> {
    let half = length / 2.0;
    let mut best: Option<f64> = None;
    let mut take = |t: f64| {
        if t > EPS && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    // Side: the circle in the y–z plane.
    if let Some(t) = circle_entry([o.y - centre.y, o.z - centre.z], [d.y, d.z], radius)
        && (o.x + t * d.x - centre.x).abs() <= half
    {
        take(t);
    }
    // End caps.
    if d.x.abs() > EPS {
        for end in [centre.x - half, centre.x + half] {
            let t = (end - o.x) / d.x;
            let (y, z) = (o.y + t * d.y - centre.y, o.z + t * d.z - centre.z);
            if y * y + z * z <= radius * radius {
                take(t);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cup() -> Primitive {
        Primitive::Cup {
            base: Point3::origin(),
            radius: 0.045,
            wall: 0.006,
            height: 0.09,
            bottom: 0.01,
        }
    }

    #[test]
    fn rays_meet_a_cup_outside_on_its_rim_inside_and_on_its_floor() {
        let hit = |o: [f64; 3], d: [f64; 3]| {
            intersect(&cup(), &Point3::from(o), &Vector3::from(d).normalize())
        };
        let close = |t: Option<f64>, want: f64| t.is_some_and(|t| (t - want).abs() < 1e-9);
        // Horizontally at mid-height: the outer side.
        assert!(close(hit([-1.0, 0.0, 0.05], [1.0, 0.0, 0.0]), 1.0 - 0.045));
        // Straight down onto the rim, and into the opening onto the floor.
        assert!(close(hit([0.042, 0.0, 1.0], [0.0, 0.0, -1.0]), 1.0 - 0.09));
        assert!(close(hit([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]), 1.0 - 0.01));
        // Down at 45° through the opening: the far inner wall.
        let t = hit([-0.03 - 0.5, 0.0, 0.09 + 0.5], [1.0, 0.0, -1.0]).unwrap();
        let x = -0.53 + t / 2f64.sqrt();
        assert!((x - 0.039).abs() < 1e-9, "{x}");
        // Beside it, nothing.
        assert_eq!(hit([-1.0, 0.1, 0.05], [1.0, 0.0, 0.0]), None);
    }

    #[test]
    fn the_camera_sees_the_outside_of_a_cup_seen_from_the_side_but_not_its_inside() {
        let scene = SyntheticScene {
            world_from_camera: look_at(&Point3::new(0.0, -0.6, 0.2), &Point3::new(0.0, 0.0, 0.05)),
            primitives: vec![cup()],
            ..SyntheticScene::tabletop(64, 48, 38.5)
        };
        assert!(scene.sees(&Point3::new(0.0, -0.05, 0.05), 0.001));
        assert!(scene.sees(&Point3::new(0.0, -0.045, 0.05), 0.001));
        assert!(!scene.sees(&Point3::new(0.0, -0.03, 0.05), 0.001));
        assert!(!scene.sees(&Point3::new(0.0, 0.06, 0.02), 0.001));
        assert!(!scene.sees(&Point3::new(0.3, 0.3, -0.01), 0.001));
        assert!(scene.sees(&Point3::new(0.3, 0.3, 0.01), 0.001));
    }
}
