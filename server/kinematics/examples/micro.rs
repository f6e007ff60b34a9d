//! Scratch micro timings.
use graspd_kinematics::*;
use nalgebra::{Matrix6, Matrix6xX, SymmetricEigen};
use std::hint::black_box;
use std::time::Instant;
fn main() {
    let robots = load_builtin_robots(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots")).unwrap();
    let panda = &robots.iter().find(|r| r.name == "panda").unwrap().chain;
    let q = panda.mid_configuration();
    let n = 100_000;
    let t = Instant::now();
    for _ in 0..n { black_box(panda.fk(black_box(&q))); }
    println!("fk {:.1} ns", t.elapsed().as_nanos() as f64 / n as f64);
    let t = Instant::now();
    for _ in 0..n { black_box(panda.jacobian(black_box(&q))); }
    println!("jacobian {:.1} ns", t.elapsed().as_nanos() as f64 / n as f64);
    let j: Matrix6xX<f64> = panda.jacobian(&q);
    let jjt: Matrix6<f64> = &j * j.transpose();
    let t = Instant::now();
    for _ in 0..n { black_box(SymmetricEigen::new(black_box(jjt))); }
    println!("eigen {:.1} ns", t.elapsed().as_nanos() as f64 / n as f64);
    let t = Instant::now();
    for _ in 0..n { black_box(black_box(jjt + Matrix6::identity() * 1e-3).cholesky()); }
    println!("cholesky {:.1} ns", t.elapsed().as_nanos() as f64 / n as f64);
    let t = Instant::now();
    for _ in 0..n { black_box(black_box(&j).clone().svd(true, true)); }
    println!("svd dyn {:.1} ns", t.elapsed().as_nanos() as f64 / n as f64);
    for name in ["ur5e-dh", "ur5e"] {
    let ur = &robots.iter().find(|r| r.name == name).unwrap().chain;
    let qu = ur.joint_vector(vec![0.4, -1.2, 2.1, -1.4, -1.5, 0.2]).unwrap();
    let target = ur.fk(&qu);
    let req = IkRequest::default();
    println!("{} sols", AnalyticSolver::default().solve(ur, &target, &req).unwrap().solutions.len());
    let t = Instant::now();
    for _ in 0..n { black_box(AnalyticSolver::default().solve(ur, black_box(&target), &req).ok()); }
    println!("analytic {name} {:.1} ns", t.elapsed().as_nanos() as f64 / n as f64);
    }
}
