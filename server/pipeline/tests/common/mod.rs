//! Rendered frames and a pipeline for the integration tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::sync::Arc;

use bytes::Bytes;
use graspd_perception::synthetic::{Primitive, SyntheticScene};
use graspd_pipeline::{
    Frame, GraspSettings, GripperChoice, MotionSettings, Observer, PerceptionSettings, Pipeline,
    PlanRequest, RobotRegistry, Scorers, Unobserved,
};
use nalgebra::{Isometry3, Point3};

/// A rendered D435 frame (640 × 480, noisy) and the camera's pose in the world.
pub struct Rendered {
    pub frame: Frame,
    pub world_from_camera: Isometry3<f64>,
}

/// `primitives` on the table seen from 0.6 m above it, tilted 55°, from the side `azimuth`
/// (radians about world z).
pub fn frame_of(primitives: Vec<Primitive>, azimuth: f64) -> Rendered {
    let tilt = 55f64.to_radians();
    let reach = 0.6 / tilt.tan();
    let eye = Point3::new(reach * azimuth.sin(), -reach * azimuth.cos(), 0.6);
    render(&scene_from(&eye, &Point3::origin(), primitives))
}

/// A D435 (640 × 480, fx = fy = 385, noisy) at `eye` looking at `target`, over `primitives`.
pub fn scene_from(
    eye: &Point3<f64>,
    target: &Point3<f64>,
    primitives: Vec<Primitive>,
) -> SyntheticScene {
    SyntheticScene::d435_at(eye, target, primitives, 3)
}

/// The frame `scene` renders, as a uint16 depth image.
pub fn render(scene: &SyntheticScene) -> Rendered {
    let depth = scene.render().uint16_millimetres();
    Rendered {
        frame: Frame::Depth {
            intrinsics: scene.intrinsics,
            encoding: Frame::uint16(Some(0.001)),
            data: Bytes::from(depth),
            rgb: Bytes::new(),
        },
        world_from_camera: scene.world_from_camera,
    }
}

/// The request with every setting at its default.
pub fn request(rendered: Rendered) -> PlanRequest {
    PlanRequest {
        frame: rendered.frame,
        world_from_camera: Some(rendered.world_from_camera),
        workspace: None,
        support_plane: None,
        target: None,
        gripper: GripperChoice::Default,
        perception: PerceptionSettings::default(),
        grasp: GraspSettings::default(),
        motion: MotionSettings::default(),
        reach: None,
        seed: 0,
        grasp_model: None,
        cancel: graspd_perception::Cancel::default(),
    }
}

/// The built-in robots.
pub fn robots() -> Arc<RobotRegistry> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots");
    Arc::new(RobotRegistry::with_builtins(&dir).unwrap())
}

/// A pipeline with the built-in robots, no scorer, and `observer`.
pub fn observed(observer: Arc<dyn Observer>) -> Pipeline {
    Pipeline::new(robots(), Scorers::none(), observer)
}

/// A pipeline with the built-in robots, no scorer, unobserved.
pub fn pipeline() -> Pipeline {
    observed(Arc::new(Unobserved))
}

/// A box of half extents (hx, hy, hz) resting on the table at the origin.
pub fn resting_box(hx: f64, hy: f64, hz: f64) -> Primitive {
    Primitive::Box {
        min: Point3::new(-hx, -hy, 0.0),
        max: Point3::new(hx, hy, 2.0 * hz),
    }
}
