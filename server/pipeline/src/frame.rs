//! What a PlanGrasps call brings to look at: the frame (a packed cloud, or a depth image with
//! its intrinsics), owned as it came off the wire, and the part of it to grasp. Decoding turns
//! the frame into a checked camera-frame cloud; it runs on the planning worker, not on the
//! thread that received the call.

use bytes::Bytes;
use graspd_perception::{
    Aabb, CameraCloud, CameraIntrinsics, DEFAULT_DEPTH_SCALE, DepthEncoding, DepthImage, ImageMask,
    PerceptionError, Target,
};

/// The sensor data of one call.
#[derive(Debug, Clone)]
pub enum Frame {
    /// Packed little-endian float32 x, y, z per point, camera frame, metres (and optional
    /// packed r, g, b per point).
    Cloud {
        /// 12 bytes a point.
        xyz: Bytes,
        /// 3 bytes a point, or empty.
        rgb: Bytes,
    },
    /// A depth image with the intrinsics that deproject it.
    Depth {
        /// The pinhole model.
        intrinsics: CameraIntrinsics,
        /// How the pixels are stored.
        encoding: DepthEncoding,
        /// The pixels, row-major.
        data: Bytes,
        /// 3 bytes a pixel, or empty.
        rgb: Bytes,
    },
}

impl Frame {
    /// The uint16 encoding at `depth_scale` metres a unit (`None`: the RealSense default).
    #[must_use]
    pub fn uint16(depth_scale: Option<f64>) -> DepthEncoding {
        DepthEncoding::Uint16 {
            depth_scale: depth_scale.unwrap_or(DEFAULT_DEPTH_SCALE),
        }
    }

    /// The points, camera frame, checked.
    ///
    /// # Errors
    /// [`PerceptionError`] naming the request field (`point_cloud.xyz`, `depth_image.data`, …).
    pub fn decode(&self) -> Result<CameraCloud, PerceptionError> {
        match self {
            Self::Cloud { xyz, rgb } => graspd_perception::decode_point_cloud(xyz, rgb),
            Self::Depth {
                intrinsics,
                encoding,
                data,
                rgb,
            } => graspd_perception::deproject_depth(&DepthImage {
                intrinsics: *intrinsics,
                encoding: *encoding,
                data,
                rgb,
            }),
        }
    }
}

/// What to grasp, as the request said it.
#[derive(Debug, Clone, PartialEq)]
pub enum TargetSpec {
    /// An object id from an earlier call on the same frame.
    Object(u32),
    /// A binary mask over the depth image, one byte a pixel (non-zero: selected).
    Mask {
        /// Pixels across.
        width: u32,
        /// Pixels down.
        height: u32,
        /// `width × height` bytes.
        data: Bytes,
    },
    /// Object points inside a box, world frame.
    BoxInWorld(Aabb),
}

impl TargetSpec {
    /// The perception target, borrowing the mask.
    #[must_use]
    pub fn target(&self) -> Target<'_> {
        match self {
            Self::Object(id) => Target::Object(*id),
            Self::Mask {
                width,
                height,
                data,
            } => Target::Mask(ImageMask {
                width: *width,
                height: *height,
                data,
            }),
            Self::BoxInWorld(b) => Target::BoxInWorld(*b),
        }
    }
}
