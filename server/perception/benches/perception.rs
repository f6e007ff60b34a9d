//! Perception on the PROTOCOLS §3 frame: a synthetic 640×480 D435 depth image (camera 0.6 m above
//! a table, tilted 55°, boxes, cylinders and a ball on it, ≈ 307k valid points) through decode +
//! perceive, as a depth image and as a packed float32 cloud. Before the criterion runs it prints
//! the median of each stage over 50 runs.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use graspd_perception::synthetic::SyntheticScene;
use graspd_perception::{
    Aabb, DepthEncoding, PerceptionParams, decode_point_cloud, deproject_depth, perceive,
};
use nalgebra::Point3;

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort_unstable();
    v.get(v.len() / 2).copied().unwrap_or_default()
}

fn stage_medians(label: &str, mut run: impl FnMut() -> Vec<(&'static str, Duration)>) {
    for _ in 0..5 {
        run();
    }
    let runs: Vec<Vec<(&'static str, Duration)>> = (0..50).map(|_| run()).collect();
    let Some(first) = runs.first() else { return };
    let mut line = format!("{label}:");
    for (i, (stage, _)) in first.iter().enumerate() {
        let m = median(runs.iter().filter_map(|r| r.get(i).map(|s| s.1)).collect());
        line += &format!(" {stage} {:.2} ms,", m.as_secs_f64() * 1e3);
    }
    let total = median(runs.iter().map(|r| r.iter().map(|s| s.1).sum()).collect());
    line += &format!(" total {:.2} ms", total.as_secs_f64() * 1e3);
    eprintln!("{line}");
}

fn bench(c: &mut Criterion) {
    let synthetic = SyntheticScene::d435_tabletop();
    let frame = synthetic.render();
    let depth = frame.uint16_millimetres();
    let image = synthetic.depth_image(&depth, DepthEncoding::Uint16 { depth_scale: 0.001 });
    let pose = synthetic.world_from_camera;
    let params = PerceptionParams::default();
    let workspace = Aabb::from_corners(Point3::new(-0.3, -0.3, -0.05), Point3::new(0.3, 0.3, 0.3));
    let Ok(cloud) = deproject_depth(&image) else {
        return;
    };
    let xyz: Vec<u8> = cloud
        .points_in_camera
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .flat_map(f32::to_le_bytes)
        .collect();
    if let Ok(scene) = perceive(cloud, &pose, None, &params) {
        eprintln!("counts: {:?}", scene.counts());
    }

    stage_medians("depth image, full frame", || {
        deproject_depth(&image)
            .and_then(|cloud| perceive(cloud, &pose, None, &params))
            .map(|s| s.timings().to_vec())
            .unwrap_or_default()
    });
    stage_medians("depth image, 60 cm workspace", || {
        deproject_depth(&image)
            .and_then(|cloud| perceive(cloud, &pose, Some(&workspace), &params))
            .map(|s| s.timings().to_vec())
            .unwrap_or_default()
    });
    stage_medians("float32 cloud, full frame", || {
        decode_point_cloud(&xyz, &[])
            .and_then(|cloud| perceive(cloud, &pose, None, &params))
            .map(|s| s.timings().to_vec())
            .unwrap_or_default()
    });

    let mut group = c.benchmark_group("perception");
    group.sample_size(30);
    group.bench_function("decode_depth_640x480", |b| {
        b.iter(|| deproject_depth(black_box(&image)).map(|c| c.len()))
    });
    group.bench_function("depth_640x480_decode_perceive", |b| {
        b.iter(|| {
            deproject_depth(black_box(&image))
                .and_then(|cloud| perceive(cloud, &pose, None, &params))
                .map(|s| s.points().len())
        })
    });
    group.bench_function("cloud_307k_decode_perceive", |b| {
        b.iter(|| {
            decode_point_cloud(black_box(&xyz), &[])
                .and_then(|cloud| perceive(cloud, &pose, None, &params))
                .map(|s| s.points().len())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
