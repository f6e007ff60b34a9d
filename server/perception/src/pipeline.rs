//! The perception pipeline: camera-frame points in, a [`Scene`] out — transform to the world
//! frame, crop to the workspace, voxelise, find the table plane, drop statistical outliers among
//! the rest, estimate normals and cluster objects — with per-stage timings and counts.
//!
//! The table is found before outliers are removed: RANSAC shrugs off outliers, and the
//! neighbourhood stages then only see the few thousand points off the table (a full frame is
//! ~160k voxels, almost all table). One radius search per remaining point feeds outlier removal,
//! normals and clustering.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use graspd_geometry::{Aabb, Cancel, Plane};
use nalgebra::{Isometry3, Point3, Unit, Vector3};

use crate::cloud::{CameraCloud, PixelMap};
use crate::error::PerceptionError;
use crate::normals::estimate_normals;
use crate::outliers::statistical_inliers;
use crate::plane::{RansacParams, fit_plane};
use crate::segment::{Cluster, euclidean_clusters_or_cancelled};
use crate::spatial::{Neighbourhoods, PointIndex};
use crate::voxel::voxel_downsample;

/// Perception tuning. [`Default`] gives the server defaults; the rpc layer replaces each zero
/// of the protobuf `PerceptionParams` by the default here.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionParams {
    /// Voxel edge for downsampling, metres.
    pub voxel_size: f32,
    /// Statistical outlier removal: neighbours considered (0 disables the stage).
    pub outlier_neighbours: usize,
    /// Statistical outlier removal: standard deviations above the mean neighbour distance.
    pub outlier_std_ratio: f32,
    /// RANSAC inlier distance for the table plane, metres.
    pub plane_distance: f32,
    /// RANSAC hypotheses.
    pub plane_iterations: usize,
    /// Largest angle between the table's normal and world +z, radians (`>= π/2`: any plane).
    pub plane_max_tilt: f32,
    /// Fewest inliers for the table to count as found.
    pub plane_min_points: usize,
    /// Euclidean clustering: neighbour distance, metres.
    pub cluster_tolerance: f32,
    /// Euclidean clustering: smallest object, in (voxel) points.
    pub min_cluster_points: usize,
    /// Neighbours used for normal estimation.
    pub normal_neighbours: usize,
    /// Seed of every random choice (RANSAC).
    pub seed: u64,
    /// Stops the work between stages ([`PerceptionError::Cancelled`]).
    pub cancel: Cancel,
}

impl Default for PerceptionParams {
    fn default() -> Self {
        Self {
            voxel_size: 0.004,
            outlier_neighbours: 16,
            outlier_std_ratio: 2.0,
            plane_distance: 0.005,
            plane_iterations: 200,
            plane_max_tilt: 30f32.to_radians(),
            plane_min_points: 500,
            cluster_tolerance: 0.01,
            min_cluster_points: 20,
            normal_neighbours: 16,
            seed: 0,
            cancel: Cancel::default(),
        }
    }
}

impl PerceptionParams {
    /// [`PerceptionError::Cancelled`] once the call's token is cancelled.
    fn check_cancel(&self) -> Result<(), PerceptionError> {
        if self.cancel.is_cancelled() {
            Err(PerceptionError::Cancelled)
        } else {
            Ok(())
        }
    }

    /// Checks every value is in range.
    ///
    /// # Errors
    /// [`PerceptionError::InvalidValue`] naming the first bad field, e.g.
    /// `perception.voxel_size`.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let positive = |field, value: f32| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(PerceptionError::InvalidValue {
                    field,
                    value: f64::from(value),
                    expected: "a finite value > 0",
                })
            }
        };
        let at_least = |field, value: usize, min: usize, expected| {
            if value >= min {
                Ok(())
            } else {
                Err(PerceptionError::InvalidValue {
                    field,
                    value: value as f64,
                    expected,
                })
            }
        };
        positive("perception.voxel_size", self.voxel_size)?;
        positive("perception.outlier_std_ratio", self.outlier_std_ratio)?;
        positive("perception.plane_distance", self.plane_distance)?;
        positive("perception.plane_max_tilt", self.plane_max_tilt)?;
        positive("perception.cluster_tolerance", self.cluster_tolerance)?;
        at_least(
            "perception.normal_neighbours",
            self.normal_neighbours,
            3,
            "at least 3",
        )?;
        at_least(
            "perception.min_cluster_points",
            self.min_cluster_points,
            1,
            "at least 1",
        )?;
        Ok(())
    }
}

/// How many points each stage kept or dropped (mirrors the protobuf `PlanCounts`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PerceptionCounts {
    /// Points (or pixels) in the input.
    pub input_points: usize,
    /// Input points dropped as NaN, Inf, all zero or without depth.
    pub invalid_points: usize,
    /// Valid points inside the workspace box (all valid points when there is none).
    pub workspace_points: usize,
    /// Points after voxel downsampling.
    pub voxel_points: usize,
    /// Voxel points off the table removed as statistical outliers.
    pub outlier_points: usize,
    /// Voxel points on the table plane.
    pub table_points: usize,
    /// Voxel points beyond the table, on the side away from the camera (kept as obstacles).
    pub below_table_points: usize,
    /// Voxel points left for objects.
    pub object_points: usize,
    /// Object points in no cluster (components smaller than `min_cluster_points`).
    pub unclustered_points: usize,
    /// Objects (clusters).
    pub objects: usize,
}

/// Which points of a [`Scene`] a request targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target<'a> {
    /// A cluster by id.
    Object(u32),
    /// Pixels of the depth image the scene came from.
    Mask(ImageMask<'a>),
    /// A box in the world frame.
    BoxInWorld(Aabb),
}

/// A binary mask over the depth image: one byte a pixel, non-zero = selected, row-major.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageMask<'a> {
    /// Mask width, pixels (must match the image).
    pub width: u32,
    /// Mask height, pixels (must match the image).
    pub height: u32,
    /// `width × height` bytes.
    pub data: &'a [u8],
}

/// The object points a [`Target`] selects.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Selection {
    /// Indices into [`Scene::points`], ascending.
    pub indices: Vec<u32>,
    /// Clusters hit and how many selected points each has, most first (ties: lower id first).
    pub objects: Vec<(u32, usize)>,
}

/// Where voxel points came from: enough to map image pixels to object points.
#[derive(Debug, Clone, Default)]
struct Provenance {
    pixels: Option<PixelMap>,
    /// For each cropped point, its index in the input cloud.
    input_of_kept: Vec<u32>,
    /// For each cropped point, its voxel.
    voxel_of_kept: Vec<u32>,
    /// For each voxel, its index in the object points (`None`: an outlier, on or beyond the
    /// table).
    object_of_voxel: Vec<Option<u32>>,
}

/// A perceived scene, world frame: object points with normals and cluster labels, the table, the
/// obstacle points, and the indexes to query them.
#[derive(Debug, Clone)]
pub struct Scene {
    points: Vec<Point3<f32>>,
    normals: Vec<Unit<Vector3<f32>>>,
    curvatures: Vec<f32>,
    labels: Vec<Option<u32>>,
    clusters: Vec<Cluster>,
    table: Option<Plane>,
    table_points: Vec<Point3<f32>>,
    camera_in_world: Point3<f32>,
    timings: Vec<(&'static str, Duration)>,
    counts: PerceptionCounts,
    object_index: PointIndex,
    scene_index: OnceLock<PointIndex>,
    provenance: Provenance,
}

impl Scene {
    /// Object points (everything but the table, outliers and what lies beyond the table),
    /// voxel centroids, world frame.
    #[must_use]
    pub fn points(&self) -> &[Point3<f32>] {
        &self.points
    }

    /// Unit normal per object point, facing the camera.
    #[must_use]
    pub fn normals(&self) -> &[Unit<Vector3<f32>>] {
        &self.normals
    }

    /// Surface variation per object point, `λ₀ / (λ₀ + λ₁ + λ₂)`: 0 on flat surfaces.
    #[must_use]
    pub fn curvatures(&self) -> &[f32] {
        &self.curvatures
    }

    /// Cluster id per object point (`None`: in no object).
    #[must_use]
    pub fn labels(&self) -> &[Option<u32>] {
        &self.labels
    }

    /// Objects, largest first; `clusters()[i].id == i`.
    #[must_use]
    pub fn clusters(&self) -> &[Cluster] {
        &self.clusters
    }

    /// The cluster with this id.
    #[must_use]
    pub fn cluster(&self, id: u32) -> Option<&Cluster> {
        self.clusters.get(id as usize)
    }

    /// The table plane, its normal pointing to the camera's side (up), if one was found.
    #[must_use]
    pub fn table(&self) -> Option<&Plane> {
        self.table.as_ref()
    }

    /// Obstacle points that are not objects: the table's inliers and anything beyond the table,
    /// world frame.
    #[must_use]
    pub fn table_points(&self) -> &[Point3<f32>] {
        &self.table_points
    }

    /// The camera's optical centre, world frame.
    #[must_use]
    pub fn camera_in_world(&self) -> Point3<f32> {
        self.camera_in_world
    }

    /// Duration per stage, in order: `decode` (when the cloud was decoded), `crop`, `voxel`,
    /// `plane`, `outliers` (including the shared neighbour search), `normals`, `clusters`.
    #[must_use]
    pub fn timings(&self) -> &[(&'static str, Duration)] {
        &self.timings
    }

    /// Point counts per stage.
    #[must_use]
    pub fn counts(&self) -> &PerceptionCounts {
        &self.counts
    }

    /// kd-tree over [`Scene::points`] (the object points).
    #[must_use]
    pub fn object_index(&self) -> &PointIndex {
        &self.object_index
    }

    /// kd-tree over every scene point: index `i < points().len()` is object point `i`, the rest
    /// are [`Scene::table_points`] from `points().len()` on (see [`Scene::scene_point`]). Built
    /// on first use, once.
    #[must_use]
    pub fn scene_index(&self) -> &PointIndex {
        self.scene_index.get_or_init(|| {
            let coords: Vec<[f32; 3]> = self
                .points
                .iter()
                .chain(&self.table_points)
                .map(|p| [p.x, p.y, p.z])
                .collect();
            PointIndex::from_coords(&coords)
        })
    }

    /// The scene point with [`Scene::scene_index`] index `i`.
    #[must_use]
    pub fn scene_point(&self, i: u32) -> Option<&Point3<f32>> {
        let i = i as usize;
        self.points
            .get(i)
            .or_else(|| self.table_points.get(i.checked_sub(self.points.len())?))
    }

    /// Object points inside a world-frame box, ascending.
    #[must_use]
    pub fn points_in_box(&self, aabb: &Aabb) -> Vec<u32> {
        self.object_index.in_box(&self.points, aabb)
    }

    /// The object points a target selects.
    ///
    /// # Errors
    /// [`PerceptionError::UnknownObject`] (`object_id`) for an id the scene lacks;
    /// [`PerceptionError::Unsupported`] (`mask`) for a mask over a cloud that came without pixels;
    /// [`PerceptionError::LengthMismatch`] (`mask.width`, `mask.height`, `mask.data`) for a mask
    /// the image's size disagrees with.
    pub fn select_target(&self, target: &Target<'_>) -> Result<Selection, PerceptionError> {
        let indices = match target {
            Target::Object(id) => self
                .cluster(*id)
                .ok_or(PerceptionError::UnknownObject {
                    field: "object_id",
                    id: *id,
                    count: self.clusters.len(),
                })?
                .indices
                .clone(),
            Target::BoxInWorld(aabb) => self.points_in_box(aabb),
            Target::Mask(mask) => self.select_by_mask(mask)?,
        };
        let mut hits = vec![0usize; self.clusters.len()];
        for &i in &indices {
            if let Some(Some(l)) = self.labels.get(i as usize)
                && let Some(h) = hits.get_mut(*l as usize)
            {
                *h += 1;
            }
        }
        let mut objects: Vec<(u32, usize)> = hits
            .into_iter()
            .enumerate()
            .filter(|&(_, n)| n > 0)
            .map(|(id, n)| (id as u32, n))
            .collect();
        objects.sort_by_key(|&(id, n)| (std::cmp::Reverse(n), id));
        Ok(Selection { indices, objects })
    }

    fn select_by_mask(&self, mask: &ImageMask<'_>) -> Result<Vec<u32>, PerceptionError> {
        let p = &self.provenance;
        let Some(pixels) = &p.pixels else {
            return Err(PerceptionError::Unsupported {
                field: "mask",
                reason: "an image mask needs a depth image input",
            });
        };
        for (field, got, want) in [
            ("mask.width", mask.width, pixels.width),
            ("mask.height", mask.height, pixels.height),
        ] {
            if got != want {
                return Err(PerceptionError::LengthMismatch {
                    field,
                    expected: want as usize,
                    actual: got as usize,
                    reason: "the depth image's size, pixels".to_owned(),
                });
            }
        }
        let expected = pixels.width as usize * pixels.height as usize;
        if mask.data.len() != expected {
            return Err(PerceptionError::LengthMismatch {
                field: "mask.data",
                expected,
                actual: mask.data.len(),
                reason: format!("{} × {} pixels × 1 byte", pixels.width, pixels.height),
            });
        }
        let mut selected = vec![false; self.points.len()];
        for (&input, &voxel) in p.input_of_kept.iter().zip(&p.voxel_of_kept) {
            let hit = pixels
                .pixel_of_point
                .get(input as usize)
                .and_then(|&px| mask.data.get(px as usize))
                .is_some_and(|&m| m != 0);
            if hit
                && let Some(&Some(o)) = p.object_of_voxel.get(voxel as usize)
                && let Some(s) = selected.get_mut(o as usize)
            {
                *s = true;
            }
        }
        Ok(selected
            .iter()
            .enumerate()
            .filter(|&(_, &s)| s)
            .map(|(i, _)| i as u32)
            .collect())
    }
}

/// Runs the pipeline on camera-frame points: crop to the workspace in the world frame, voxelise,
/// split off the table, remove statistical outliers among the rest, estimate normals and cluster
/// objects, timing each stage.
///
/// `world_from_camera` places the camera in the world; `workspace_in_world`, when given, keeps
/// only the points inside it. The same input, pose, workspace and parameters (seed included)
/// give the same scene.
///
/// # Errors
/// Invalid parameters (see [`PerceptionParams::validate`]), a non-finite pose
/// (`world_from_camera`), a cloud too large for the voxel grid.
pub fn perceive(
    cloud: CameraCloud,
    world_from_camera: &Isometry3<f64>,
    workspace_in_world: Option<&Aabb>,
    params: &PerceptionParams,
) -> Result<Scene, PerceptionError> {
    params.validate()?;
    check_pose(world_from_camera)?;
    let mut counts = PerceptionCounts {
        input_points: cloud.input_points,
        invalid_points: cloud.invalid_points,
        ..PerceptionCounts::default()
    };
    let world_from_camera = world_from_camera.cast::<f32>();
    let camera_in_world = Point3::from(world_from_camera.translation.vector);
    let mut laps = Laps::start(cloud.decode_time);

    let cropped = crop(
        &cloud.points_in_camera,
        &world_from_camera,
        workspace_in_world,
    );
    counts.workspace_points = cropped.points_in_world.len();
    laps.lap("crop");
    params.check_cancel()?;

    let voxels = voxel_downsample(
        &cropped.points_in_world,
        params.voxel_size,
        "points_in_world",
    )?;
    drop(cropped.points_in_world);
    counts.voxel_points = voxels.points.len();
    laps.lap("voxel");
    params.check_cancel()?;

    let split = split_table(&voxels.points, params, &camera_in_world);
    counts.table_points = split.on_table;
    counts.below_table_points = split.below_table;
    laps.lap("plane");
    params.check_cancel()?;

    let objects = remove_outliers(&split, voxels.points.len(), params);
    counts.outlier_points = objects.outliers;
    counts.object_points = objects.points.len();
    laps.lap("outliers");
    params.check_cancel()?;

    let normals = estimate_normals(
        &objects.points,
        &objects.hoods,
        params.normal_neighbours,
        &camera_in_world,
    );
    laps.lap("normals");
    params.check_cancel()?;

    let clustering = euclidean_clusters_or_cancelled(
        &objects.points,
        &objects.hoods,
        params.cluster_tolerance,
        params.min_cluster_points,
        &params.cancel,
    );
    params.check_cancel()?;
    counts.objects = clustering.clusters.len();
    counts.unclustered_points = clustering.labels.iter().filter(|l| l.is_none()).count();
    let object_index = PointIndex::new(&objects.points);
    laps.lap("clusters");

    Ok(Scene {
        points: objects.points,
        normals: normals.normals,
        curvatures: normals.curvatures,
        labels: clustering.labels,
        clusters: clustering.clusters,
        table: split.table,
        table_points: split.table_points,
        camera_in_world,
        timings: laps.timings,
        counts,
        object_index,
        scene_index: OnceLock::new(),
        provenance: Provenance {
            pixels: cloud.pixels,
            input_of_kept: cropped.input_of_kept,
            voxel_of_kept: voxels.voxel_of_point,
            object_of_voxel: objects.object_of_voxel,
        },
    })
}

/// Refuses a camera pose with a non-finite translation or rotation.
fn check_pose(world_from_camera: &Isometry3<f64>) -> Result<(), PerceptionError> {
    let finite = world_from_camera
        .translation
        .vector
        .iter()
        .all(|v| crate::cloud::single_finite(*v))
        && world_from_camera
            .rotation
            .coords
            .iter()
            .all(|v| crate::cloud::single_finite(*v));
    if finite {
        Ok(())
    } else {
        Err(PerceptionError::InvalidValue {
            field: "world_from_camera",
            value: f64::NAN,
            expected: "a finite pose (within single precision)",
        })
    }
}

/// Stage timings: each lap is the time since the previous lap (the first since the start),
/// after the input's decode time when it has one.
struct Laps {
    clock: Instant,
    timings: Vec<(&'static str, Duration)>,
}

impl Laps {
    /// Starts the clock; a non-zero `decode_time` is the first stage, `decode`.
    fn start(decode_time: Duration) -> Self {
        let mut timings = Vec::with_capacity(7);
        if decode_time > Duration::ZERO {
            timings.push(("decode", decode_time));
        }
        Self {
            clock: Instant::now(),
            timings,
        }
    }

    /// Ends stage `name` now.
    fn lap(&mut self, name: &'static str) {
        let now = Instant::now();
        self.timings.push((name, now - self.clock));
        self.clock = now;
    }
}

/// The points a crop kept.
struct Cropped {
    /// Kept points, world frame, in input order.
    points_in_world: Vec<Point3<f32>>,
    /// For each kept point, its index in the input cloud.
    input_of_kept: Vec<u32>,
}

/// Transforms every camera-frame point into the world once and keeps those inside the
/// workspace (all of them without one).
fn crop(
    points_in_camera: &[Point3<f32>],
    world_from_camera: &Isometry3<f32>,
    workspace_in_world: Option<&Aabb>,
) -> Cropped {
    let rotation = world_from_camera.rotation.to_rotation_matrix().into_inner();
    let translation = world_from_camera.translation.vector;
    let mut points_in_world = Vec::with_capacity(points_in_camera.len());
    let mut input_of_kept = Vec::with_capacity(points_in_camera.len());
    for (i, p) in points_in_camera.iter().enumerate() {
        let q = Point3::from(rotation * p.coords + translation);
        if workspace_in_world.is_none_or(|w| w.contains(&q)) {
            points_in_world.push(q);
            input_of_kept.push(i as u32);
        }
    }
    Cropped {
        points_in_world,
        input_of_kept,
    }
}

/// The voxel cloud split by the table plane.
struct TableSplit {
    /// The table, when RANSAC found one.
    table: Option<Plane>,
    /// Voxel points neither on the table nor beyond it, in voxel order.
    rest: Vec<Point3<f32>>,
    /// For each point of `rest`, its voxel.
    voxel_of_rest: Vec<u32>,
    /// The table's inliers and the points beyond it, in voxel order.
    table_points: Vec<Point3<f32>>,
    /// Voxel points on the table plane.
    on_table: usize,
    /// Voxel points beyond the table (more than `plane_distance` on the side away from the
    /// camera).
    below_table: usize,
}

/// Finds the table plane on the whole voxel cloud (seeded RANSAC is robust to the outliers
/// still in it) and splits the voxels into table, beyond the table, and the rest.
fn split_table(
    voxels: &[Point3<f32>],
    params: &PerceptionParams,
    camera_in_world: &Point3<f32>,
) -> TableSplit {
    let ransac = RansacParams {
        distance: params.plane_distance,
        iterations: params.plane_iterations,
        max_tilt: params.plane_max_tilt,
        up: Vector3::z_axis(),
        min_inliers: params.plane_min_points,
        seed: params.seed,
        ..RansacParams::default()
    };
    let fit = fit_plane(voxels, &ransac, camera_in_world);
    let table = fit.as_ref().map(|f| f.plane);
    let mut split = TableSplit {
        table,
        rest: Vec::new(),
        voxel_of_rest: Vec::new(),
        table_points: Vec::new(),
        on_table: 0,
        below_table: 0,
    };
    for (v, p) in voxels.iter().enumerate() {
        let on_table = fit
            .as_ref()
            .is_some_and(|f| f.inliers.get(v).copied().unwrap_or(false));
        if on_table {
            split.on_table += 1;
            split.table_points.push(*p);
        } else if table.is_some_and(|t| t.signed_distance(p) < -params.plane_distance) {
            split.below_table += 1;
            split.table_points.push(*p);
        } else {
            split.rest.push(*p);
            split.voxel_of_rest.push(v as u32);
        }
    }
    split
}

/// The object points: what is left once the statistical outliers are gone.
struct ObjectPoints {
    /// The points kept, in the order of the input.
    points: Vec<Point3<f32>>,
    /// Their neighbourhoods, renumbered to `points`.
    hoods: Neighbourhoods,
    /// For each voxel, its index in `points` (`None`: not an object point).
    object_of_voxel: Vec<Option<u32>>,
    /// Points removed as outliers.
    outliers: usize,
}

/// Gathers one radius neighbourhood per point off the table, wide enough for the clustering
/// tolerance and for `k` neighbours on a surface sampled at the voxel size (it serves outliers,
/// normals and clusters), and drops the statistical outliers (unless
/// `outlier_neighbours` is 0) from the points off the table, out of `voxel_count` voxels.
fn remove_outliers(
    split: &TableSplit,
    voxel_count: usize,
    params: &PerceptionParams,
) -> ObjectPoints {
    let (rest, voxel_of_rest) = (&split.rest, &split.voxel_of_rest);
    let radius = params.cluster_tolerance.max(2.5 * params.voxel_size);
    let hoods = Neighbourhoods::within_radius_or_cancelled(
        rest,
        &PointIndex::new(rest),
        radius,
        &params.cancel,
    );
    let keep = if params.outlier_neighbours == 0 {
        vec![true; rest.len()]
    } else {
        statistical_inliers(&hoods, params.outlier_neighbours, params.outlier_std_ratio)
    };
    let hoods = hoods.retain(&keep);
    let mut points = Vec::with_capacity(rest.len());
    let mut object_of_voxel = vec![None; voxel_count];
    let mut outliers = 0;
    for ((p, &v), &k) in rest.iter().zip(voxel_of_rest).zip(&keep) {
        if k {
            if let Some(o) = object_of_voxel.get_mut(v as usize) {
                *o = Some(points.len() as u32);
            }
            points.push(*p);
        } else {
            outliers += 1;
        }
    }
    ObjectPoints {
        points,
        hoods,
        object_of_voxel,
        outliers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{DepthEncoding, deproject_depth};
    use crate::synthetic::{Hit, SyntheticScene};

    fn frame() -> (SyntheticScene, Vec<crate::synthetic::Hit>, CameraCloud) {
        let synthetic = SyntheticScene::tabletop(320, 240, 192.5);
        let rendered = synthetic.render();
        let bytes = rendered.uint16_millimetres();
        let image = synthetic.depth_image(&bytes, DepthEncoding::Uint16 { depth_scale: 0.001 });
        let cloud = deproject_depth(&image).unwrap();
        (synthetic, rendered.hits, cloud)
    }

    #[test]
    fn tabletop_frame_end_to_end() {
        let (synthetic, hits, cloud) = frame();
        let params = PerceptionParams {
            seed: 9,
            ..PerceptionParams::default()
        };
        let scene = perceive(cloud.clone(), &synthetic.world_from_camera, None, &params).unwrap();
        let c = scene.counts();
        assert_eq!(c.input_points, 320 * 240);
        assert_eq!(c.invalid_points, 0);
        assert_eq!(c.workspace_points, c.input_points);
        assert!(c.voxel_points < c.workspace_points);
        assert_eq!(
            c.voxel_points,
            c.outlier_points + c.table_points + c.below_table_points + c.object_points
        );
        let table = scene.table().unwrap();
        assert!(table.normal.z > 0.999, "{table:?}");
        assert!(table.d.abs() < 0.003, "{table:?}");
        assert!(c.table_points > 5 * c.object_points);

        // Every primitive is one cluster: the pixels that see it select mostly one object, and
        // different primitives select different objects.
        let mut owners = Vec::new();
        for (i, _) in synthetic.primitives.iter().enumerate() {
            let mask: Vec<u8> = hits
                .iter()
                .map(|h| u8::from(*h == Hit::Object(i)))
                .collect();
            let selection = scene
                .select_target(&Target::Mask(ImageMask {
                    width: 320,
                    height: 240,
                    data: &mask,
                }))
                .unwrap();
            let (owner, n) = selection.objects[0];
            assert!(
                n as f32 >= 0.9 * selection.indices.len() as f32,
                "primitive {i}: {selection:?}"
            );
            owners.push(owner);
        }
        let mut distinct = owners.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), synthetic.primitives.len(), "{owners:?}");
        assert_eq!(c.objects, synthetic.primitives.len());

        // The tall box's top (z = 0.10) faces up; its cluster's box matches the primitive.
        let top = Aabb::from_corners(
            Point3::new(-0.115, -0.045, 0.095),
            Point3::new(-0.065, 0.025, 0.105),
        );
        let on_top = scene.points_in_box(&top);
        assert!(on_top.len() > 20);
        for &i in &on_top {
            assert!(scene.normals()[i as usize].z > 0.9);
        }
        let tall = scene.cluster(owners[0]).unwrap();
        assert!((tall.aabb.max.z - 0.10).abs() < 0.01, "{:?}", tall.aabb);
        assert!((tall.centroid.x + 0.09).abs() < 0.02, "{:?}", tall.centroid);
        let by_id = scene.select_target(&Target::Object(owners[0])).unwrap();
        assert_eq!(by_id.indices, tall.indices);
        assert_eq!(by_id.objects, vec![(owners[0], tall.indices.len())]);

        // Normals face the camera.
        let camera = scene.camera_in_world();
        for (p, n) in scene.points().iter().zip(scene.normals()) {
            assert!(n.dot(&(camera - p)) >= 0.0);
        }
        // The scene index covers objects and table.
        let all = scene.scene_index();
        assert_eq!(all.len(), scene.points().len() + scene.table_points().len());
        let near_origin = all.within_radius(&Point3::new(0.0, -0.15, 0.0), 0.02);
        assert!(!near_origin.is_empty());
        assert!(near_origin.iter().all(|&i| scene.scene_point(i).is_some()));
        let stages: Vec<&str> = scene.timings().iter().map(|(s, _)| *s).collect();
        assert_eq!(
            stages,
            [
                "decode", "crop", "voxel", "plane", "outliers", "normals", "clusters"
            ]
        );

        // Deterministic.
        let again = perceive(cloud, &synthetic.world_from_camera, None, &params).unwrap();
        assert_eq!(again.points(), scene.points());
        assert_eq!(again.labels(), scene.labels());
        assert_eq!(again.table(), scene.table());
        assert_eq!(again.counts(), scene.counts());
    }

    #[test]
    fn workspace_crop_and_target_errors() {
        let (synthetic, _, cloud) = frame();
        let workspace =
            Aabb::from_corners(Point3::new(-0.2, -0.2, -0.05), Point3::new(0.2, 0.2, 0.3));
        let scene = perceive(
            cloud.clone(),
            &synthetic.world_from_camera,
            Some(&workspace),
            &PerceptionParams::default(),
        )
        .unwrap();
        let c = scene.counts();
        assert!(c.workspace_points < c.input_points / 2, "{c:?}");
        assert!(
            scene
                .points()
                .iter()
                .chain(scene.table_points())
                .all(|p| workspace.contains(p))
        );
        assert!(scene.table().is_some());

        let e = scene.select_target(&Target::Object(99)).unwrap_err();
        assert_eq!(e.field(), "object_id");
        let mask = vec![1u8; 10];
        let e = scene
            .select_target(&Target::Mask(ImageMask {
                width: 320,
                height: 240,
                data: &mask,
            }))
            .unwrap_err();
        assert_eq!(e.field(), "mask.data");
        let e = scene
            .select_target(&Target::Mask(ImageMask {
                width: 32,
                height: 240,
                data: &mask,
            }))
            .unwrap_err();
        assert_eq!(e.field(), "mask.width");
        let b = scene.select_target(&Target::BoxInWorld(workspace)).unwrap();
        assert_eq!(b.indices.len(), scene.points().len());

        // A cloud without pixels cannot take a mask.
        let plain = CameraCloud::from_points(cloud.points_in_camera.iter().copied());
        let scene = perceive(
            plain,
            &synthetic.world_from_camera,
            Some(&workspace),
            &PerceptionParams::default(),
        )
        .unwrap();
        let e = scene
            .select_target(&Target::Mask(ImageMask {
                width: 320,
                height: 240,
                data: &[],
            }))
            .unwrap_err();
        assert_eq!(e.field(), "mask");
        assert_eq!(scene.timings().first().map(|t| t.0), Some("crop"));
    }

    #[test]
    fn parameter_and_pose_errors() {
        let cloud = CameraCloud::from_points([Point3::new(0.0, 0.0, 1.0)]);
        let pose = Isometry3::identity();
        let bad = |p: PerceptionParams| {
            perceive(cloud.clone(), &pose, None, &p)
                .unwrap_err()
                .field()
        };
        assert_eq!(
            bad(PerceptionParams {
                voxel_size: 0.0,
                ..Default::default()
            }),
            "perception.voxel_size"
        );
        assert_eq!(
            bad(PerceptionParams {
                cluster_tolerance: f32::NAN,
                ..Default::default()
            }),
            "perception.cluster_tolerance"
        );
        assert_eq!(
            bad(PerceptionParams {
                normal_neighbours: 2,
                ..Default::default()
            }),
            "perception.normal_neighbours"
        );
        let mut nan_pose = Isometry3::identity();
        nan_pose.translation.vector.x = f64::NAN;
        let e = perceive(cloud.clone(), &nan_pose, None, &PerceptionParams::default()).unwrap_err();
        assert_eq!(e.field(), "world_from_camera");
        // A single point: no table, no object, no error.
        let scene = perceive(cloud, &pose, None, &PerceptionParams::default()).unwrap();
        assert!(scene.table().is_none());
        assert_eq!(scene.counts().objects, 0);
        assert_eq!(scene.points().len(), 1);
    }
}
