//! Criterion benches: analytic IK on the UR5e, numerical IK on the Panda, forward kinematics and
//! the Jacobian. Run with `cargo bench -p graspd-kinematics --bench ik`.

#![allow(
    clippy::expect_used,
    clippy::print_stdout,
    clippy::indexing_slicing,
    reason = "a bench binary: a failed setup stops the run loudly, and the report goes to stdout"
)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use graspd_kinematics::{
    AnalyticSolver, Chain, IkMode, IkRequest, InverseKinematicsSolver, NumericalSolver,
    load_builtin_robots,
};
use nalgebra::Isometry3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn robot(name: &str) -> Chain {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots");
    let robots = load_builtin_robots(dir).expect("built-in robots load");
    robots
        .into_iter()
        .find(|r| r.name == name)
        .map(|r| r.chain)
        .expect("robot is built in")
}

fn targets(chain: &Chain, count: usize) -> Vec<Isometry3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..count)
        .map(|_| chain.fk(&chain.random_configuration(&mut rng)))
        .collect()
}

fn bench(c: &mut Criterion) {
    let ur5e = robot("ur5e");
    let panda = robot("panda");
    let ur_targets = targets(&ur5e, 256);
    let panda_targets = targets(&panda, 256);

    let analytic = AnalyticSolver::default();
    let request = IkRequest::default();
    let mut i = 0usize;
    c.bench_function("ik/analytic/ur5e/all", |b| {
        b.iter(|| {
            i = (i + 1) % ur_targets.len();
            let target = ur_targets
                .get(i)
                .copied()
                .unwrap_or_else(Isometry3::identity);
            black_box(analytic.solve(&ur5e, black_box(&target), &request).ok())
        })
    });

    let numerical = NumericalSolver::default();
    let request = IkRequest {
        mode: IkMode::Numerical,
        ..IkRequest::default()
    };
    let mut j = 0usize;
    c.bench_function("ik/numerical/panda/mid", |b| {
        b.iter(|| {
            j = (j + 1) % panda_targets.len();
            let target = panda_targets
                .get(j)
                .copied()
                .unwrap_or_else(Isometry3::identity);
            black_box(numerical.solve(&panda, black_box(&target), &request).ok())
        })
    });

    let q = panda.mid_configuration();
    c.bench_function("fk/panda", |b| {
        b.iter(|| black_box(panda.fk(black_box(&q))))
    });
    c.bench_function("jacobian/panda", |b| {
        b.iter(|| black_box(panda.jacobian(black_box(&q))))
    });
    c.bench_function("link_poses/panda", |b| {
        b.iter(|| black_box(panda.link_poses(black_box(&q))))
    });
    let q = ur5e.mid_configuration();
    c.bench_function("fk/ur5e", |b| b.iter(|| black_box(ur5e.fk(black_box(&q)))));
}

criterion_group!(benches, bench);
criterion_main!(benches);
