//! Inspection: records each PlanGrasps call to rerun (`graspd serve --rerun off|save:DIR|
//! connect:ADDR`) — the input cloud, the filtered object cloud with normals, the table, every
//! candidate coloured by score, the refused hand frames by reason, and the returned grasps as
//! gripper shapes — under one entity path per call. It is the pipeline's
//! [`Observer`](graspd_pipeline::Observer): it sees each call after the answer is made and never
//! changes it; off, it costs nothing.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use graspd_grasp::{Gripper, Rejection};
use graspd_pipeline::{Observer, PlanOut, PlanRecord};
use nalgebra::{Isometry3, Point3, Vector3};

/// Where recordings go.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum RerunTarget {
    /// No recording.
    #[default]
    Off,
    /// An `.rrd` file in this folder, one per server run.
    Save(PathBuf),
    /// A running viewer or server at this address (`rerun+http://host:port/proxy`).
    Connect(String),
}

impl std::str::FromStr for RerunTarget {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text.split_once(':') {
            _ if text == "off" || text.is_empty() => Ok(Self::Off),
            Some(("save", dir)) if !dir.is_empty() => Ok(Self::Save(PathBuf::from(dir))),
            Some(("connect", addr)) if !addr.is_empty() => Ok(Self::Connect(addr.to_owned())),
            _ => Err(format!("`{text}`: expected off, save:DIR or connect:ADDR")),
        }
    }
}

/// The recorder of a server.
pub struct Inspector {
    stream: Option<rerun::RecordingStream>,
    calls: AtomicU64,
}

impl std::fmt::Debug for Inspector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Inspector")
            .field("on", &self.is_on())
            .finish_non_exhaustive()
    }
}

impl Inspector {
    /// An inspector that records nothing.
    pub fn off() -> Self {
        Self {
            stream: None,
            calls: AtomicU64::new(0),
        }
    }

    /// Opens the recording.
    pub fn open(target: &RerunTarget) -> anyhow::Result<Self> {
        let builder = rerun::RecordingStreamBuilder::new("graspd");
        let stream = match target {
            RerunTarget::Off => return Ok(Self::off()),
            RerunTarget::Save(dir) => {
                std::fs::create_dir_all(dir)?;
                let stamp = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs());
                let path = dir.join(format!("graspd-{stamp}-{}.rrd", std::process::id()));
                tracing::info!(path = %path.display(), "recording PlanGrasps calls to rerun");
                builder.save(path)?
            }
            RerunTarget::Connect(addr) => {
                tracing::info!(%addr, "streaming PlanGrasps calls to rerun");
                builder.connect_grpc_opts(addr.clone())?
            }
        };
        Ok(Self {
            stream: Some(stream),
            calls: AtomicU64::new(0),
        })
    }

    /// Flushes buffered data (at shutdown).
    pub fn flush(&self) {
        if let Some(rec) = &self.stream
            && let Err(err) = rec.flush_blocking()
        {
            tracing::warn!(%err, "rerun flush failed");
        }
    }
}

impl Observer for Inspector {
    fn is_on(&self) -> bool {
        self.stream.is_some()
    }

    /// Records one call. Failures to log are reported, never returned: inspection must not fail
    /// a request.
    fn observe(&self, record: &PlanRecord<'_>) {
        let Some(rec) = &self.stream else { return };
        let call = self.calls.fetch_add(1, Ordering::Relaxed);
        if let Err(err) = log_plan(rec, call, record) {
            tracing::warn!(%err, "rerun logging failed");
        }
    }
}

/// Length of the arrows that draw candidates and refused frames.
const APPROACH_ARROW_M: f32 = 0.03;

/// Refusal reasons, their entity names and colours.
const REJECTIONS: [(Rejection, &str, [u8; 3]); 6] = [
    (Rejection::Collided, "collided", [200, 60, 60]),
    (Rejection::Empty, "empty", [150, 150, 150]),
    (Rejection::OutOfRange, "out_of_range", [220, 160, 40]),
    (Rejection::Approach, "approach", [140, 90, 200]),
    (Rejection::Workspace, "workspace", [60, 140, 200]),
    (Rejection::Unseen, "unseen", [90, 200, 120]),
];

/// Hand frames as arrows along their approach (x) ending at the frame's origin.
fn approach_arrows<'a>(poses: impl Iterator<Item = &'a Isometry3<f32>>) -> rerun::Arrows3D {
    let (origins, vectors): (Vec<[f32; 3]>, Vec<[f32; 3]>) = poses
        .map(|pose| {
            let approach = pose.rotation * Vector3::x() * APPROACH_ARROW_M;
            let tip = pose.translation.vector - approach;
            ([tip.x, tip.y, tip.z], [approach.x, approach.y, approach.z])
        })
        .unzip();
    rerun::Arrows3D::from_vectors(vectors).with_origins(origins)
}

fn rgb(score: f32) -> rerun::Color {
    // Red (poor) → green (good).
    let s = score.clamp(0.0, 1.0);
    rerun::Color::from_rgb((255.0 * (1.0 - s)) as u8, (255.0 * s) as u8, 40)
}

/// The gripper as two polylines in the world: fingertips–finger bases–palm, and the approach
/// stem behind the palm.
fn gripper_strips(
    gripper: &Gripper,
    depth: f32,
    width: f32,
    pose: &Isometry3<f64>,
) -> [Vec<[f32; 3]>; 2] {
    let base = depth - gripper.finger_length;
    let half = width.max(0.005) / 2.0 + gripper.finger_thickness / 2.0;
    let jaw = [
        [depth, -half, 0.0],
        [base, -half, 0.0],
        [base, half, 0.0],
        [depth, half, 0.0],
    ];
    let stem = [[base, 0.0, 0.0], [base - gripper.palm_depth, 0.0, 0.0]];
    [
        jaw.iter().map(|p| world(pose, p)).collect(),
        stem.iter().map(|p| world(pose, p)).collect(),
    ]
}

fn world(pose: &Isometry3<f64>, p: &[f32; 3]) -> [f32; 3] {
    let q = pose * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    [q.x as f32, q.y as f32, q.z as f32]
}

fn xyz(p: &Point3<f32>) -> [f32; 3] {
    [p.x, p.y, p.z]
}

/// One call under `plan/CALL`: what it saw, what it tried, what it answered.
fn log_plan(
    rec: &rerun::RecordingStream,
    call: u64,
    record: &PlanRecord<'_>,
) -> Result<(), rerun::RecordingStreamError> {
    rec.set_time_sequence("call", i64::try_from(call).unwrap_or(i64::MAX));
    let root = format!("plan/{call}");
    log_scene(rec, &root, record.input_in_world, record.scene)?;
    log_grasps(rec, &root, record.out)?;
    log_tried(rec, &root, record.scored, record.rejected)?;
    log_summary(rec, &root, record.out)
}

/// The input cloud, the table, the objects by cluster and a sample of their normals.
fn log_scene(
    rec: &rerun::RecordingStream,
    root: &str,
    input_in_world: &[Point3<f32>],
    scene: &graspd_perception::Scene,
) -> Result<(), rerun::RecordingStreamError> {
    rec.log(
        format!("{root}/input"),
        &rerun::Points3D::new(input_in_world.iter().map(xyz))
            .with_radii([0.0008])
            .with_colors([rerun::Color::from_rgb(160, 160, 160)]),
    )?;
    rec.log(
        format!("{root}/table"),
        &rerun::Points3D::new(scene.table_points().iter().map(xyz))
            .with_radii([0.001])
            .with_colors([rerun::Color::from_rgb(90, 90, 200)]),
    )?;
    rec.log(
        format!("{root}/objects"),
        &rerun::Points3D::new(scene.points().iter().map(xyz))
            .with_radii([0.0015])
            .with_class_ids(
                scene
                    .labels()
                    .iter()
                    .map(|l| l.map_or(0, |l| u16::try_from(l + 1).unwrap_or(u16::MAX))),
            ),
    )?;
    let step = (scene.points().len() / 800).max(1);
    let (origins, normals): (Vec<[f32; 3]>, Vec<[f32; 3]>) = scene
        .points()
        .iter()
        .zip(scene.normals())
        .step_by(step)
        .map(|(p, n)| (xyz(p), [n.x * 0.01, n.y * 0.01, n.z * 0.01]))
        .unzip();
    rec.log(
        format!("{root}/normals"),
        &rerun::Arrows3D::from_vectors(normals).with_origins(origins),
    )
}

/// The returned grasps as the gripper, coloured and labelled by rank.
fn log_grasps(
    rec: &rerun::RecordingStream,
    root: &str,
    out: &PlanOut,
) -> Result<(), rerun::RecordingStreamError> {
    let grasps = &out.grasps;
    rec.log(
        format!("{root}/grasps"),
        &rerun::LineStrips3D::new(grasps.iter().flat_map(|g| {
            gripper_strips(
                &out.gripper,
                g.grasp.candidate.depth,
                g.grasp.candidate.width,
                &g.world_from_grasp,
            )
        }))
        .with_colors(grasps.iter().flat_map(|g| [rgb(g.grasp.rank); 2]))
        .with_labels(
            grasps
                .iter()
                .enumerate()
                .flat_map(|(i, g)| [format!("#{i} rank {:.2}", g.grasp.rank), String::new()]),
        ),
    )
}

/// Every candidate as an arrow along its approach into the grasp centre, by score, and the
/// refused frames, one entity per reason (toggled apart in the viewer).
fn log_tried(
    rec: &rerun::RecordingStream,
    root: &str,
    scored: &[(Isometry3<f32>, f32)],
    rejected: &[graspd_grasp::RejectedFrame],
) -> Result<(), rerun::RecordingStreamError> {
    rec.log(
        format!("{root}/candidates"),
        &approach_arrows(scored.iter().map(|(pose, _)| pose))
            .with_colors(scored.iter().map(|(_, score)| rgb(*score))),
    )?;
    for (why, name, [r, g, b]) in REJECTIONS {
        let mut refused = rejected.iter().filter(|f| f.why == why).peekable();
        if refused.peek().is_none() {
            continue;
        }
        rec.log(
            format!("{root}/rejected/{name}"),
            &approach_arrows(refused.map(|f| &f.world_from_hand))
                .with_colors([rerun::Color::from_rgb(r, g, b)]),
        )?;
    }
    Ok(())
}

/// The counts and stage times as text.
fn log_summary(
    rec: &rerun::RecordingStream,
    root: &str,
    out: &PlanOut,
) -> Result<(), rerun::RecordingStreamError> {
    let counts = &out.counts;
    rec.log(
        format!("{root}/summary"),
        &rerun::TextDocument::new(format!(
            "sampled {} · collided {} · empty {} · out of range {} · approach {} · workspace {} · unseen {} · candidates {} · unreachable {} · kept {}\n{}",
            counts.sampled,
            counts.collided,
            counts.empty,
            counts.out_of_range,
            counts.approach_rejected,
            counts.workspace_rejected,
            counts.unseen,
            counts.candidates,
            counts.unreachable,
            counts.kept,
            out.timings
                .iter()
                .map(|(stage, d)| format!("{stage} {:.2} ms", d.as_secs_f64() * 1e3))
                .collect::<Vec<_>>()
                .join(" · ")
        )),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_parse() {
        assert_eq!("off".parse::<RerunTarget>().unwrap(), RerunTarget::Off);
        assert_eq!(
            "save:/tmp/x".parse::<RerunTarget>().unwrap(),
            RerunTarget::Save("/tmp/x".into())
        );
        assert_eq!(
            "connect:rerun+http://127.0.0.1:9876/proxy"
                .parse::<RerunTarget>()
                .unwrap(),
            RerunTarget::Connect("rerun+http://127.0.0.1:9876/proxy".into())
        );
        assert!("save:".parse::<RerunTarget>().is_err());
        assert!("tcp:1".parse::<RerunTarget>().is_err());
    }
}
