//! Perception for graspd: a raw depth frame or point cloud in, a [`Scene`] out.
//!
//! The flow: decode ([`decode_point_cloud`], [`deproject_depth`]) into a [`CameraCloud`], then
//! [`perceive`]: transform to the world frame → crop to the workspace → voxel downsample →
//! table plane (seeded RANSAC) → statistical outliers off the table → normals (kNN PCA, facing
//! the camera) → Euclidean clusters. Each stage after the crop is also a public function over
//! plain point slices, and the [`Scene`] carries kd-trees for the collision checker's box and
//! radius queries. With a known support plane, [`depth_scale`] measures the frame's depth-scale
//! bias against it first and [`undo_depth_scale`] removes it. [`depth_view`] turns the decoded
//! frame into a [`DepthView`]: the space the camera saw free and the space its surfaces hide
//! (from the depth image itself, or from a packed cloud's virtual image). The box, plane and
//! view types, [`Aabb`], [`Plane`] and [`DepthView`], are `graspd_geometry`'s, re-exported (the
//! grasp planner uses the same ones).
//!
//! Conventions: metres, radians, right-handed; the camera frame is the optical frame (x right,
//! y down, z forward). This crate knows nothing of gRPC: the rpc layer converts protobuf into
//! these types and maps [`PerceptionError`] (which names the offending field) to a status.
//!
//! ```
//! use graspd_perception::{deproject_depth, perceive, DepthEncoding, PerceptionParams};
//! use graspd_perception::synthetic::SyntheticScene;
//!
//! let synthetic = SyntheticScene::tabletop(160, 120, 96.0);
//! let bytes = synthetic.render().uint16_millimetres();
//! let image = synthetic.depth_image(&bytes, DepthEncoding::Uint16 { depth_scale: 0.001 });
//! let cloud = deproject_depth(&image)?;
//! let params = PerceptionParams { voxel_size: 0.008, min_cluster_points: 5, ..PerceptionParams::default() };
//! let scene = perceive(cloud, &synthetic.world_from_camera, None, &params)?;
//! let table = scene.table().expect("the table is in view");
//! assert!(table.normal.z > 0.99);
//! assert!(!scene.clusters().is_empty());
//! # Ok::<(), graspd_perception::PerceptionError>(())
//! ```

mod cloud;
mod depth_scale;
mod error;
mod normals;
mod outliers;
mod pipeline;
mod plane;
mod segment;
mod spatial;
pub mod synthetic;
mod view;
mod voxel;

pub use cloud::{
    CameraCloud, CameraIntrinsics, DEFAULT_DEPTH_SCALE, DepthEncoding, DepthImage,
    MAX_INPUT_POINTS, PixelMap, decode_point_cloud, deproject_depth,
};
pub use depth_scale::{
    DepthScale, MAX_SCALE_ERROR, MIN_SUPPORT_POINTS, depth_scale, undo_depth_scale,
};
pub use error::PerceptionError;
pub use graspd_geometry::{Aabb, Cancel, DepthView, Pinhole, Plane, Seen};
pub use normals::{Normals, estimate_normals};
pub use outliers::statistical_inliers;
pub use pipeline::{
    ImageMask, PerceptionCounts, PerceptionParams, Scene, Selection, Target, perceive,
};
pub use plane::{PlaneFit, RansacParams, fit_plane};
pub use segment::{Cluster, Clustering, euclidean_clusters};
pub use spatial::{Neighbour, Neighbourhoods, PointIndex};
pub use view::{depth_view, virtual_view};
pub use voxel::{VoxelCloud, voxel_downsample};
