//! Scratch diagnostics.
use graspd_kinematics::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
fn main() {
    let robots = load_builtin_robots(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots")).unwrap();
    let panda = &robots.iter().find(|r| r.name == "panda").unwrap().chain;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut fails = 0; let mut its = 0usize; let mut first = 0; let mut rs = 0usize;
    let mut total_us = 0.0;
    let n = 2000;
    for i in 0..n {
        let q = panda.random_configuration(&mut rng);
        let target = panda.fk(&q);
        let request = IkRequest { mode: IkMode::Numerical, time_budget: std::time::Duration::from_millis(100), ..IkRequest::default() };
        let t = std::time::Instant::now();
        let solver = NumericalSolver { max_iterations: std::env::var("MI").ok().and_then(|v| v.parse().ok()).unwrap_or(25), null_space_gain: std::env::var("NS").ok().and_then(|v| v.parse().ok()).unwrap_or(0.0), orientation_weight: std::env::var("OW").ok().and_then(|v| v.parse().ok()).unwrap_or(0.3), max_step: std::env::var("MS").ok().and_then(|v| v.parse().ok()).unwrap_or(2.0), pseudo_inverse: if std::env::var("SVD").is_ok() { PseudoInverse::Svd } else { PseudoInverse::Cholesky }, ..NumericalSolver::default() };
        let r = solver.solve(panda, &target, &request);
        total_us += t.elapsed().as_secs_f64() * 1e6;
        match r {
            Ok(o) => { its += o.iterations; rs += o.restarts; if o.restarts == 0 { first += 1 } },
            Err(e) => { fails += 1; if fails < 5 { println!("{e} q={:?}", q) } }
        }
    }
    println!("fails {fails}/{n} mean {} us; mean iterations {} restarts {} first-attempt {}", total_us / n as f64, its as f64 / n as f64, rs as f64 / n as f64, first);
}
