//! The `perception` target: a packed cloud or a small depth image with arbitrary intrinsics,
//! encoding and colours, decoded as a PlanGrasps frame ([`graspd_pipeline::Frame`]), its depth
//! view built, perceived with request settings resolved as the pipeline resolves them, and a
//! target (object id, image mask or box) selected in the scene.
//!
//! Input ([`crate::input::Reader`] format): a flags byte ([`flags`]), the perception settings,
//! the seed, the camera pose, workspace and target when flagged, then the frame. A *grid* frame
//! reads one byte per pixel depth (or three `i8` per point, 4 mm steps, 0.6 m in front of the
//! camera), so that tables and objects are within reach of the mutator; a *raw* frame is the
//! wire bytes themselves.

use bytes::Bytes;
use graspd_perception::{Aabb, CameraIntrinsics, DepthEncoding, ImageMask, Target};
use graspd_pipeline::{Frame, PerceptionSettings};
use nalgebra::{Isometry3, Point3, Vector3};

use crate::Reached;
use crate::input::Reader;

/// Bits of the first byte.
pub mod flags {
    /// A depth image (else a packed cloud).
    pub const DEPTH: u8 = 1;
    /// A camera pose follows (else none: the pipeline's identity, any table tilt).
    pub const POSE: u8 = 2;
    /// A workspace box follows.
    pub const WORKSPACE: u8 = 4;
    /// A target follows.
    pub const TARGET: u8 = 8;
    /// The frame is on the grid (else raw wire bytes).
    pub const GRID: u8 = 16;
    /// The frame has colours.
    pub const RGB: u8 = 32;
}

/// Widest and tallest depth image read, pixels.
pub const MAX_SIDE: usize = 64;
/// Most points of a packed cloud read.
pub const MAX_POINTS: usize = 4096;

/// A count: mostly a byte, sometimes any `u32` (the wire's range).
pub(crate) fn count(r: &mut Reader<'_>) -> u32 {
    match r.u8() {
        tag if tag < 240 => u32::from(r.u8()),
        _ => r.u32(),
    }
}

/// A present-or-absent count.
pub(crate) fn option_count(r: &mut Reader<'_>) -> Option<u32> {
    r.bool().then(|| count(r))
}

/// A box from two corners (numbers, millimetres).
pub(crate) fn aabb(r: &mut Reader<'_>) -> Aabb {
    let a = r.vector(1e-3).cast::<f32>();
    let b = r.vector(1e-3).cast::<f32>();
    Aabb::from_corners(Point3::from(a), Point3::from(b))
}

fn settings(r: &mut Reader<'_>) -> PerceptionSettings {
    PerceptionSettings {
        voxel_size: r.option_number(1e-4),
        outlier_neighbours: option_count(r),
        outlier_std_ratio: r.option_number(1e-2),
        plane_distance: r.option_number(1e-4),
        cluster_tolerance: r.option_number(1e-4),
        min_cluster_points: option_count(r),
        normal_neighbours: option_count(r),
    }
}

/// What the target reads: its kind and, for a mask, its size and bytes.
enum TargetInput {
    Object(u32),
    Mask(u32, u32, Vec<u8>),
    Box(Aabb),
}

fn target(r: &mut Reader<'_>) -> TargetInput {
    match r.u8() % 3 {
        0 => TargetInput::Object(count(r)),
        1 => {
            let width = r.below(MAX_SIDE + 1) as u32;
            let height = r.below(MAX_SIDE + 1) as u32;
            let len = match r.u8() {
                0 => r.below(MAX_SIDE * MAX_SIDE + 1),
                _ => width as usize * height as usize,
            };
            let fill = r.u8();
            let data = (0..len)
                .map(|i| fill.rotate_left(i as u32 % 8) & 1)
                .collect();
            TargetInput::Mask(width, height, data)
        }
        _ => TargetInput::Box(aabb(r)),
    }
}

fn depth_frame(r: &mut Reader<'_>, grid: bool, rgb: bool) -> Frame {
    let width = r.below(MAX_SIDE + 1) as u32;
    let height = r.below(MAX_SIDE + 1) as u32;
    let intrinsics = CameraIntrinsics {
        width,
        height,
        fx: r.number(1e-1),
        fy: r.number(1e-1),
        cx: r.number(1e-2),
        cy: r.number(1e-2),
    };
    let encoding = match r.u8() % 3 {
        0 => Frame::uint16(None),
        1 => Frame::uint16(Some(r.number(1e-6))),
        _ => DepthEncoding::Float32,
    };
    let pixels = width as usize * height as usize;
    let colours = if rgb {
        let len = if r.bool() { pixels * 3 } else { r.below(512) };
        r.bytes(len).to_vec()
    } else {
        Vec::new()
    };
    let data: Vec<u8> = if grid {
        r.bytes(pixels)
            .iter()
            .flat_map(|&b| match encoding {
                DepthEncoding::Float32 => (0.4 + f32::from(b) * 0.004).to_le_bytes().to_vec(),
                _ => (400 + u16::from(b) * 4).to_le_bytes().to_vec(),
            })
            .collect()
    } else {
        r.bytes(pixels * encoding.bytes_per_pixel()).to_vec()
    };
    Frame::Depth {
        intrinsics,
        encoding,
        data: Bytes::from(data),
        rgb: Bytes::from(colours),
    }
}

fn cloud_frame(r: &mut Reader<'_>, grid: bool, rgb: bool) -> Frame {
    let colour_len = if rgb { Some(r.u16()) } else { None };
    let xyz: Vec<u8> = if grid {
        let offset = Vector3::new(0.0, 0.0, 0.6);
        let mut points = Vec::new();
        while r.len() >= 3 && points.len() < MAX_POINTS {
            points.push(r.grid_point(0.004, &offset));
        }
        points
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .flat_map(f32::to_le_bytes)
            .collect()
    } else {
        r.bytes(MAX_POINTS * 12).to_vec()
    };
    let colours = match colour_len {
        // Even: one colour a point; odd: that many bytes.
        Some(n) if n % 2 == 0 => vec![n as u8; xyz.len() / 12 * 3],
        Some(n) => vec![0x80; usize::from(n) % 1024],
        None => Vec::new(),
    };
    Frame::Cloud {
        xyz: Bytes::from(xyz),
        rgb: Bytes::from(colours),
    }
}

/// One `perception` input.
pub fn run(data: &[u8]) -> Reached {
    let mut r = Reader::new(data);
    let bits = r.u8();
    let settings = settings(&mut r);
    let seed = r.u64();
    let world_from_camera = (bits & flags::POSE != 0).then(|| r.pose());
    let workspace = (bits & flags::WORKSPACE != 0).then(|| aabb(&mut r));
    let target = (bits & flags::TARGET != 0).then(|| target(&mut r));
    let (grid, rgb) = (bits & flags::GRID != 0, bits & flags::RGB != 0);
    let frame = if bits & flags::DEPTH != 0 {
        depth_frame(&mut r, grid, rgb)
    } else {
        cloud_frame(&mut r, grid, rgb)
    };
    perceive(
        &frame,
        world_from_camera,
        workspace,
        &settings,
        seed,
        target,
    )
}

fn perceive(
    frame: &Frame,
    world_from_camera: Option<Isometry3<f64>>,
    workspace: Option<Aabb>,
    settings: &PerceptionSettings,
    seed: u64,
    target: Option<TargetInput>,
) -> Reached {
    let Ok(cloud) = frame.decode() else {
        return Reached::at("refused: decode", 0);
    };
    assert_eq!(
        cloud.input_points,
        cloud.len() + cloud.invalid_points,
        "every input point is kept or counted invalid"
    );
    if let Some(rgb) = &cloud.rgb {
        assert_eq!(rgb.len(), cloud.len(), "a colour a kept point");
    }
    if let Some(pixels) = &cloud.pixels {
        assert_eq!(
            pixels.pixel_of_point.len(),
            cloud.len(),
            "a pixel a kept point"
        );
    }
    let pose = world_from_camera.unwrap_or_else(Isometry3::identity);
    let intrinsics = match frame {
        Frame::Depth { intrinsics, .. } => Some(*intrinsics),
        Frame::Cloud { .. } => None,
    };
    let _ = graspd_perception::depth_view(&cloud, intrinsics.as_ref(), &pose);
    let Ok(mut params) = settings.resolve(seed) else {
        return Reached::at("refused: settings", 0);
    };
    if world_from_camera.is_none() {
        params.plane_max_tilt = std::f32::consts::FRAC_PI_2;
    }
    let Ok(scene) = graspd_perception::perceive(cloud, &pose, workspace.as_ref(), &params) else {
        return Reached::at("refused: perceive", 0);
    };
    let n = scene.points().len();
    assert_eq!(scene.normals().len(), n, "a normal an object point");
    assert_eq!(scene.labels().len(), n, "a label an object point");
    assert_eq!(scene.curvatures().len(), n, "a curvature an object point");
    assert_eq!(
        scene.object_index().len(),
        n,
        "the index holds every object point"
    );
    for cluster in scene.clusters() {
        assert!(
            cluster.indices.iter().all(|&i| (i as usize) < n),
            "cluster indices are object points"
        );
    }
    let selection = match &target {
        Some(TargetInput::Object(id)) => scene.select_target(&Target::Object(*id)),
        Some(TargetInput::Mask(width, height, data)) => {
            scene.select_target(&Target::Mask(ImageMask {
                width: *width,
                height: *height,
                data,
            }))
        }
        Some(TargetInput::Box(b)) => scene.select_target(&Target::BoxInWorld(*b)),
        None => return Reached::at("perceived", scene.clusters().len()),
    };
    let Ok(selection) = selection else {
        return Reached::at("refused: target", scene.clusters().len());
    };
    {
        assert!(
            selection.indices.iter().all(|&i| (i as usize) < n),
            "a selection holds object points"
        );
        assert!(
            selection.indices.windows(2).all(|w| w.first() < w.get(1)),
            "a selection is ascending"
        );
    }
    Reached::at("selected", selection.indices.len())
}
