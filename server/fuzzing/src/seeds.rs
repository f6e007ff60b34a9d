//! The seed inputs of every target: real requests (a small cloud and depth image of a box on a
//! table, IK for the UR5e and the Panda, the shipped URDFs and DH tables, a policy session, …)
//! and minimal ones, written in each target's format. `fuzz/corpus/<target>/seed-<name>` holds
//! them; the corpus test checks the committed files are these bytes
//! (`GRASPD_FUZZ_WRITE_SEEDS=1` rewrites them).

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::input::Writer;
use crate::perception::flags;

/// One seed: its target, its name (the file is `seed-<name>`) and its bytes.
#[derive(Debug, Clone)]
pub struct Seed {
    /// The target's name.
    pub target: &'static str,
    /// The seed's name.
    pub name: &'static str,
    /// The input.
    pub bytes: Vec<u8>,
}

fn seed(target: &'static str, name: &'static str, bytes: Vec<u8>) -> Seed {
    Seed {
        target,
        name,
        bytes,
    }
}

/// Every seed of the targets built (`rpc_requests` needs the `rpc` feature).
#[must_use]
pub fn all() -> Vec<Seed> {
    let mut seeds = Vec::new();
    #[cfg(feature = "rpc")]
    seeds.extend(rpc::seeds());
    seeds.extend(urdf());
    seeds.extend(perception());
    seeds.extend(sampler());
    seeds.extend(ik());
    seeds
}

/// The camera 0.6 m above the world origin looking straight down (optical z = world −z).
fn camera_above() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.6),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// A table 0.6 m in front of the camera (a 41 × 41 grid, 10 mm apart) with a 40 mm cube on it
/// (its top, 9 × 9 points 5 mm apart, as a camera above sees it), camera frame.
fn table_with_cube() -> Vec<Point3<f32>> {
    let mut points = Vec::new();
    for i in -20..=20 {
        for j in -20..=20 {
            let (x, y) = (i as f32 * 0.01, j as f32 * 0.01);
            if x.abs() > 0.02 || y.abs() > 0.02 {
                points.push(Point3::new(x, y, 0.6));
            }
        }
    }
    for i in -4..=4 {
        for j in -4..=4 {
            points.push(Point3::new(i as f32 * 0.005, j as f32 * 0.005, 0.56));
        }
    }
    points
}

/// The perception target's depth image, pixels: 40 × 30.
const DEPTH_WIDTH: u32 = 40;
const DEPTH_HEIGHT: u32 = 30;

/// A `width × height` depth image, millimetres, of the same scene at fx = fy = 100 px (a pixel
/// spans 6 mm at the table): the table at 600 mm, the cube's top (9 × 9 pixels) at 560 mm.
fn depth_millimetres(width: u32, height: u32) -> Vec<u16> {
    (0..height)
        .flat_map(|v| {
            (0..width).map(move |u| {
                let (du, dv) = (u as i32 - width as i32 / 2, v as i32 - height as i32 / 2);
                if du.abs() <= 4 && dv.abs() <= 4 {
                    560
                } else {
                    600
                }
            })
        })
        .collect()
}

fn packed(points: &[Point3<f32>]) -> Vec<u8> {
    points
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .flat_map(f32::to_le_bytes)
        .collect()
}

fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

fn urdf() -> Vec<Seed> {
    let robots = crate::robots_dir();
    let read = |file: &str| std::fs::read(robots.join(file)).unwrap_or_default();
    let with_links = |mut text: Vec<u8>, base: &str, tip: &str| {
        text.push(0);
        text.extend_from_slice(base.as_bytes());
        text.push(0);
        text.extend_from_slice(tip.as_bytes());
        text
    };
    let two_links = br#"<robot name="two">
  <link name="base"/><link name="l1"/><link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="flange" type="fixed">
    <parent link="l1"/><child link="tool"/><origin xyz="0.5 0 0" rpy="0 1.57 0"/>
  </joint>
</robot>"#;
    vec![
        seed(
            "urdf",
            "ur5e",
            with_links(read("ur5e.urdf"), "base_link", "tool0"),
        ),
        seed(
            "urdf",
            "panda",
            with_links(read("panda.urdf"), "panda_link0", "panda_hand"),
        ),
        seed("urdf", "two-links", two_links.to_vec()),
        seed("urdf", "ur5e-dh", read("ur5e.dh.toml")),
        seed("urdf", "ur5-dh", read("ur5.dh.toml")),
        seed("urdf", "empty", Vec::new()),
    ]
}

/// The perception settings, all absent (seven flag bytes).
fn no_settings(w: &mut Writer) -> &mut Writer {
    w.bytes(&[0; 7])
}

/// The perception settings: voxel 5 mm, objects of 5 points or more, the rest absent.
fn small_object_settings(w: &mut Writer) -> &mut Writer {
    w.option_number(Some(0.005), 1e-4)
        .bytes(&[0, 0, 0, 0])
        .u8(1)
        .u8(0)
        .u8(5)
        .u8(0)
}

fn perception() -> Vec<Seed> {
    let camera = camera_above();
    let t = camera.translation.vector;
    let pose = |w: &mut Writer| {
        w.pose([t.x, t.y, t.z], wxyz(&camera.rotation));
    };
    let grid_cloud = {
        let mut w = Writer::new();
        w.u8(flags::GRID | flags::POSE);
        small_object_settings(&mut w).u64(1);
        pose(&mut w);
        for p in table_with_cube() {
            // 4 mm steps about (0, 0, 0.6): the table 0.2 m across fits the i8 steps.
            let step = |v: f32| (v / 0.004).round().clamp(-128.0, 127.0) as i8;
            w.grid_point([step(p.x), step(p.y), step(p.z - 0.6)]);
        }
        w.finish()
    };
    let raw_cloud = {
        let mut w = Writer::new();
        w.u8(flags::POSE | flags::TARGET);
        no_settings(&mut w).u64(2);
        pose(&mut w);
        // Target: object 0.
        w.u8(0).u8(0).u8(0);
        w.bytes(&packed(&table_with_cube()));
        w.finish()
    };
    let intrinsics = |w: &mut Writer| {
        w.u8(DEPTH_WIDTH as u8).u8(DEPTH_HEIGHT as u8);
        w.number(100.0, 1e-1)
            .number(100.0, 1e-1)
            .number(20.0, 1e-2)
            .number(15.0, 1e-2);
    };
    let depth = |float: bool, target: Option<u8>| {
        let mut w = Writer::new();
        let mut bits = flags::DEPTH | flags::POSE;
        if target.is_some() {
            bits |= flags::TARGET;
        }
        w.u8(bits);
        small_object_settings(&mut w).u64(3);
        pose(&mut w);
        match target {
            // A full mask.
            Some(1) => {
                w.u8(1)
                    .u8(DEPTH_WIDTH as u8)
                    .u8(DEPTH_HEIGHT as u8)
                    .u8(1)
                    .u8(0xff);
            }
            // The box around the cube.
            Some(_) => {
                w.u8(2)
                    .vector([-0.05, -0.05, 0.0], 1e-3)
                    .vector([0.05, 0.05, 0.1], 1e-3);
            }
            None => {}
        }
        intrinsics(&mut w);
        if float {
            w.u8(2);
            for mm in depth_millimetres(DEPTH_WIDTH, DEPTH_HEIGHT) {
                w.bytes(&(f32::from(mm) * 1e-3).to_le_bytes());
            }
        } else {
            w.u8(0);
            for mm in depth_millimetres(DEPTH_WIDTH, DEPTH_HEIGHT) {
                w.bytes(&mm.to_le_bytes());
            }
        }
        w.finish()
    };
    let grid_depth = {
        let mut w = Writer::new();
        w.u8(flags::DEPTH | flags::GRID);
        no_settings(&mut w).u64(4);
        intrinsics(&mut w);
        w.u8(0);
        for mm in depth_millimetres(DEPTH_WIDTH, DEPTH_HEIGHT) {
            w.u8(((mm - 400) / 4) as u8);
        }
        w.finish()
    };
    vec![
        seed("perception", "grid-cloud", grid_cloud),
        seed("perception", "raw-cloud-object", raw_cloud),
        seed("perception", "depth-uint16", depth(false, None)),
        seed("perception", "depth-float32-mask", depth(true, Some(1))),
        seed("perception", "depth-uint16-box", depth(false, Some(2))),
        seed("perception", "grid-depth", grid_depth),
        seed("perception", "empty", Vec::new()),
    ]
}

/// A 30 mm cube resting on the table (z = 0), its five visible faces sampled 6 mm apart, in
/// 2 mm grid steps about (0, 0, 0.05), with outward normals.
fn cube_faces() -> Vec<([i8; 3], [i8; 3])> {
    let mut out = Vec::new();
    let steps = [-7_i8, -4, -1, 2, 5, 7];
    for &a in &steps {
        for &b in &steps {
            // Top (z = 0.03 → −10 steps from 0.05) and the four sides.
            out.push(([a, b, -10], [0, 0, 100]));
            let z = -25 + (b + 7);
            out.push(([-8, a, z], [-100, 0, 0]));
            out.push(([8, a, z], [100, 0, 0]));
            out.push(([a, -8, z], [0, -100, 0]));
            out.push(([a, 8, z], [0, 100, 0]));
        }
    }
    out
}

fn sampler() -> Vec<Seed> {
    let plan = |ranking: u8, with_scorer: bool, view: bool| {
        let mut w = Writer::new();
        w.u8(0);
        let faces = cube_faces();
        w.u16(faces.len() as u16);
        for (p, n) in &faces {
            w.grid_point(*p).grid_point(*n).u8(0);
        }
        // Table at z = 0, up.
        w.bool(true).number(0.0, 1e-4).grid_point([0, 0, 100]);
        // Sample from every point: no.
        w.bool(false);
        w.bool(view);
        if view {
            w.u8(16).u8(12);
            w.number(20.0, 1e-1)
                .number(20.0, 1e-1)
                .number(7.5, 1e-2)
                .number(5.5, 1e-2);
            // camera_from_world: 0.5 m above, looking down.
            w.pose([0.0, 0.0, 0.5], [0.0, 1.0, 0.0, 0.0]);
            for _ in 0..16 * 12 {
                w.u8(110);
            }
        }
        // Gripper: the Franka Hand.
        w.u8(0);
        // Settings: 40 samples, friction 0.5, no approach, the rest absent, the ranking.
        w.u8(39)
            .option_number(Some(0.5), 1e-3)
            .bool(false)
            .bytes(&[0, 0, 0, 0])
            .u8(ranking)
            .bool(true);
        // No workspace, seed, scorer mode 4 (sane), pattern, with the scorer or not.
        w.bool(false).u64(5).u8(4).u8(77).bool(with_scorer);
        // Rotations, pre-grasp distance, keep rejected, learned front.
        w.u8(3).u8(100).u8(0).u8(0).u8(32);
        w.vector([0.0, 0.0, 0.5], 1e-3);
        w.finish()
    };
    let quality = {
        let mut w = Writer::new();
        w.u8(1)
            .vector([-0.02, 0.0, 0.0], 1e-4)
            .vector([0.02, 0.0, 0.0], 1e-4)
            .grid_point([-100, 0, 0])
            .grid_point([100, 0, 0])
            .vector([0.0, 0.0, 0.0], 1e-4)
            .number(0.5, 1e-3)
            .number(0.02, 1e-4);
        w.finish()
    };
    vec![
        seed("sampler", "cube-analytic", plan(1, false, false)),
        seed("sampler", "cube-learned", plan(2, true, false)),
        seed("sampler", "cube-random-view", plan(3, false, true)),
        seed("sampler", "antipodal-quality", quality),
        seed("sampler", "empty", Vec::new()),
    ]
}

fn ik() -> Vec<Seed> {
    let request = |w: &mut Writer, mode: u8| {
        // Seed length: the DoF; no seed; default tolerances; mode; all solutions; 1 ms; RNG.
        w.u8(1)
            .bool(false)
            .bool(false)
            .bool(false)
            .u8(mode)
            .bool(false);
        w.u16(1_000).u64(11);
    };
    let builtin = |pick: u8, q: &[f64], mode: u8, numeric: bool| {
        let mut w = Writer::new();
        w.u8(pick).bool(false).bool(false);
        for &v in q {
            w.number(v, 1e-3);
        }
        request(&mut w, mode);
        w.bool(numeric);
        if numeric {
            w.u8(24).u8(3).u8(0).u16(100).bool(true);
        }
        w.finish()
    };
    let dh = {
        let mut w = Writer::new();
        // An arbitrary table: three revolute rows, standard.
        w.u8(4).bool(false).u8(2);
        for (a, alpha, d) in [(0.0, FRAC_PI_2, 0.2), (0.4, 0.0, 0.0), (0.3, 0.0, 0.1)] {
            w.number(-3.0, 1e-3)
                .number(3.0, 1e-3)
                .bool(false)
                .number(a, 1e-4)
                .number(alpha, 1e-4)
                .number(d, 1e-4)
                .number(0.0, 1e-4)
                .u8(0);
        }
        // No TCP; the target is the forward kinematics of (0.3, -0.5, 0.8).
        w.bool(false).bool(false);
        for q in [0.3, -0.5, 0.8] {
            w.number(q, 1e-3);
        }
        request(&mut w, 2);
        w.bool(false);
        w.finish()
    };
    let ur = [0.3, -1.0, 1.4, -0.9, 1.2, 0.5];
    let panda = [0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.7];
    vec![
        seed("ik", "ur5e-analytic", builtin(0, &ur, 1, false)),
        seed("ik", "ur5e-dh-auto", builtin(1, &ur, 0, false)),
        seed("ik", "ur5-numerical", builtin(2, &ur, 2, true)),
        seed("ik", "panda-numerical", builtin(3, &panda, 2, true)),
        seed("ik", "dh-three-rows", dh),
        seed("ik", "empty", Vec::new()),
    ]
}

#[cfg(feature = "rpc")]
mod rpc {
    //! The `rpc_requests` seeds: real requests of every RPC, encoded with prost.

    use graspd::rpc::pb;
    use nalgebra::Isometry3;
    use prost::Message;

    use super::{Seed, camera_above, depth_millimetres, packed, seed, table_with_cube};
    use crate::rpc::Rpc;

    fn request(rpc: Rpc, message: &impl Message) -> Vec<u8> {
        let mut bytes = vec![rpc as u8];
        bytes.extend(message.encode_to_vec());
        bytes
    }

    use graspd::rpc::convert::pose;

    fn fk(robot: &str, q: &[f64]) -> pb::Pose {
        let chain = crate::ik::builtins()
            .iter()
            .find(|r| r.name == robot)
            .map(|r| r.chain.clone());
        let pose_of = chain.and_then(|c| c.joint_vector(q.to_vec()).ok().map(|q| c.fk(&q)));
        pose(&pose_of.unwrap_or_else(Isometry3::identity))
    }

    fn plan_grasps() -> pb::PlanGraspsRequest {
        pb::PlanGraspsRequest {
            world_from_camera: Some(pose(&camera_above())),
            grasp: Some(pb::GraspParams {
                num_samples: 60,
                ..pb::GraspParams::default()
            }),
            perception: Some(pb::PerceptionParams {
                voxel_size: 0.005,
                min_cluster_points: 5,
                ..pb::PerceptionParams::default()
            }),
            max_grasps: 5,
            seed: 9,
            ..pb::PlanGraspsRequest::default()
        }
    }

    pub(super) fn seeds() -> Vec<Seed> {
        use pb::plan_grasps_request::Input;
        let ur = [0.3, -1.0, 1.4, -0.9, 1.2, 0.5];
        let panda = [0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.7];
        let ur5e_urdf =
            std::fs::read_to_string(crate::robots_dir().join("ur5e.urdf")).unwrap_or_default();
        let cloud = pb::PlanGraspsRequest {
            input: Some(Input::PointCloud(pb::PointCloud {
                xyz: packed(&table_with_cube()).into(),
                rgb: Vec::new().into(),
            })),
            ..plan_grasps()
        };
        let depth = pb::PlanGraspsRequest {
            input: Some(Input::DepthImage(pb::DepthImage {
                intrinsics: Some(pb::CameraIntrinsics {
                    width: 80,
                    height: 60,
                    fx: 100.0,
                    fy: 100.0,
                    cx: 40.0,
                    cy: 30.0,
                }),
                encoding: pb::DepthEncoding::Uint16.into(),
                data: depth_millimetres(80, 60)
                    .iter()
                    .flat_map(|mm| mm.to_le_bytes())
                    .collect::<Vec<u8>>()
                    .into(),
                depth_scale: 0.001,
                rgb: Vec::new().into(),
            })),
            reachability: Some(pb::Reachability {
                robot: "ur5e".to_owned(),
                world_from_base: Some(pose(&Isometry3::translation(-0.4, 0.0, 0.0))),
                ..pb::Reachability::default()
            }),
            ..plan_grasps()
        };
        let observation = vec![0.1_f32; 20];
        let stream: Vec<u8> = [
            pb::PolicyStreamRequest {
                model: "grasp_lift".to_owned(),
                sequence: 1,
                observation: observation.clone(),
            },
            pb::PolicyStreamRequest {
                model: String::new(),
                sequence: 2,
                observation: observation.clone(),
            },
        ]
        .iter()
        .flat_map(|m| {
            let bytes = m.encode_to_vec();
            std::iter::once(bytes.len() as u8).chain(bytes)
        })
        .collect();
        let mut stream_seed = vec![Rpc::StreamPolicy as u8];
        stream_seed.extend(stream);
        vec![
            seed(
                "rpc_requests",
                "solve-ik-ur5e",
                request(
                    Rpc::SolveIk,
                    &pb::SolveIkRequest {
                        robot: "ur5e".to_owned(),
                        targets_in_base: vec![fk("ur5e", &ur)],
                        all_solutions: true,
                        ..pb::SolveIkRequest::default()
                    },
                ),
            ),
            seed(
                "rpc_requests",
                "solve-ik-panda",
                request(
                    Rpc::SolveIk,
                    &pb::SolveIkRequest {
                        robot: "panda".to_owned(),
                        targets_in_base: vec![fk("panda", &panda)],
                        mode: pb::IkMode::Numerical.into(),
                        timeout_us: 2_000,
                        random_seed: 3,
                        ..pb::SolveIkRequest::default()
                    },
                ),
            ),
            seed(
                "rpc_requests",
                "forward-kinematics-ur5e",
                request(
                    Rpc::ForwardKinematics,
                    &pb::ForwardKinematicsRequest {
                        robot: "ur5e".to_owned(),
                        configurations: vec![pb::JointPositions {
                            positions: ur.to_vec(),
                        }],
                        all_links: true,
                        tip_from_tcp: None,
                    },
                ),
            ),
            seed(
                "rpc_requests",
                "register-robot-ur5e",
                request(
                    Rpc::RegisterRobot,
                    &pb::RegisterRobotRequest {
                        name: "arm".to_owned(),
                        urdf: ur5e_urdf.clone(),
                        base_link: "base_link".to_owned(),
                        tip_link: "tool0".to_owned(),
                        tip_from_tcp: Some(pose(&Isometry3::translation(0.0, 0.0, 0.1))),
                        replace: false,
                    },
                ),
            ),
            seed("rpc_requests", "register-robot-session", {
                let register = pb::RegisterRobotRequest {
                    name: "arm".to_owned(),
                    urdf: ur5e_urdf.clone(),
                    base_link: "base_link".to_owned(),
                    tip_link: "tool0".to_owned(),
                    tip_from_tcp: None,
                    replace: false,
                }
                .encode_to_vec();
                let solve = pb::SolveIkRequest {
                    targets_in_base: vec![fk("ur5e", &ur)],
                    seed: Some(pb::JointPositions {
                        positions: ur.to_vec(),
                    }),
                    all_solutions: true,
                    ..pb::SolveIkRequest::default()
                };
                let mut bytes = vec![Rpc::RegisterRobot as u8 | crate::rpc::SESSION];
                bytes.extend((register.len() as u16).to_le_bytes());
                bytes.extend(register);
                bytes.extend(solve.encode_to_vec());
                bytes
            }),
            seed(
                "rpc_requests",
                "list-robots",
                request(Rpc::ListRobots, &pb::ListRobotsRequest {}),
            ),
            seed(
                "rpc_requests",
                "plan-grasps-cloud",
                request(Rpc::PlanGrasps, &cloud),
            ),
            seed(
                "rpc_requests",
                "plan-grasps-depth-reach",
                request(Rpc::PlanGrasps, &depth),
            ),
            seed(
                "rpc_requests",
                "step-policy",
                request(
                    Rpc::StepPolicy,
                    &pb::StepPolicyRequest {
                        model: "grasp_lift".to_owned(),
                        observations: [observation.clone(), observation].concat(),
                        batch_size: 2,
                    },
                ),
            ),
            seed("rpc_requests", "stream-policy", stream_seed),
            seed(
                "rpc_requests",
                "list-models",
                request(Rpc::ListModels, &pb::ListModelsRequest {}),
            ),
        ]
    }
}
