//! The typed errors of perception: every variant names the request field it is about, so the
//! rpc layer can answer `INVALID_ARGUMENT` with a field violation without parsing messages.

/// An input or parameter that perception refuses.
///
/// Invalid *points* (NaN, Inf, all zero, no depth) are not errors: they are dropped and counted
/// in [`crate::PerceptionCounts::invalid_points`]. Errors are structural: lengths that do not add
/// up, intrinsics that cannot deproject, parameters out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PerceptionError {
    /// A packed buffer whose length is not a whole number of records.
    #[error("{field}: {len} bytes is not a multiple of {stride} ({record})")]
    Misaligned {
        /// The field, e.g. `point_cloud.xyz`.
        field: &'static str,
        /// The buffer's length in bytes.
        len: usize,
        /// Bytes per record.
        stride: usize,
        /// What one record is, e.g. `3 little-endian float32 a point`.
        record: &'static str,
    },
    /// A buffer whose length disagrees with another field.
    #[error("{field}: expected {expected} bytes ({reason}), got {actual}")]
    LengthMismatch {
        /// The field, e.g. `depth_image.data`.
        field: &'static str,
        /// The length implied by the other fields.
        expected: usize,
        /// The length received.
        actual: usize,
        /// Where `expected` comes from, e.g. `640 × 480 pixels × 2 bytes`.
        reason: String,
    },
    /// A scalar outside its valid range.
    #[error("{field}: {value} is invalid, expected {expected}")]
    InvalidValue {
        /// The field, e.g. `depth_image.intrinsics.fx` or `perception.voxel_size`.
        field: &'static str,
        /// The value received.
        value: f64,
        /// The valid range in words, e.g. `a finite value > 0`.
        expected: &'static str,
    },
    /// More points than the 32-bit indices used throughout perception can address.
    #[error("{field}: {count} points, more than the {max} supported")]
    TooManyPoints {
        /// The field carrying the points.
        field: &'static str,
        /// Points received.
        count: usize,
        /// Most points supported.
        max: usize,
    },
    /// The cloud spans more voxels along one axis than the voxel grid can key.
    #[error(
        "{field}: the cloud spans {extent_m:.1} m along {axis}, more than 2^21 voxels of {voxel_size} m; crop it with a workspace box or use a larger voxel"
    )]
    CloudTooLarge {
        /// The field the points came from.
        field: &'static str,
        /// `x`, `y` or `z` (world frame).
        axis: char,
        /// Extent of the cloud along that axis, metres.
        extent_m: f64,
        /// The voxel edge in use, metres.
        voxel_size: f64,
    },
    /// A target selection that names no cluster of the scene.
    #[error("{field}: no object {id} in this scene ({count} objects)")]
    UnknownObject {
        /// The field, e.g. `object_id`.
        field: &'static str,
        /// The id asked for.
        id: u32,
        /// Objects the scene has.
        count: usize,
    },
    /// A selection that needs something the input does not have (e.g. an image mask over a
    /// point cloud that came without pixels).
    #[error("{field}: {reason}")]
    Unsupported {
        /// The field, e.g. `mask`.
        field: &'static str,
        /// Why, in words.
        reason: &'static str,
    },
    /// The call was cancelled (its client went away or its deadline passed) mid-way.
    #[error("cancelled: the call's client went away or its deadline passed")]
    Cancelled,
}

impl PerceptionError {
    /// The request field this error is about (for a `BadRequest` field violation).
    #[must_use]
    pub fn field(&self) -> &'static str {
        match self {
            Self::Misaligned { field, .. }
            | Self::LengthMismatch { field, .. }
            | Self::InvalidValue { field, .. }
            | Self::TooManyPoints { field, .. }
            | Self::CloudTooLarge { field, .. }
            | Self::UnknownObject { field, .. }
            | Self::Unsupported { field, .. } => field,
            Self::Cancelled => "",
        }
    }
}
