//! FK∘IK round trips for every built-in, analytic/numerical agreement, failure modes.

use std::f64::consts::{FRAC_PI_2, PI};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::analytic::wrap_pi;
use super::*;
use crate::{BuiltinRobot, DhTable, load_builtin_robots};

fn builtins() -> Vec<BuiltinRobot> {
    load_builtin_robots(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots")).unwrap()
}

fn same_modulo_2pi(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| wrap_pi(x - y).abs() < tol)
}

#[test]
fn ur_builtins_are_detected_and_urdf_matches_dh() {
    let robots = builtins();
    for name in ["ur5e", "ur5e-dh", "ur5"] {
        let robot = robots.iter().find(|r| r.name == name).unwrap();
        assert!(robot.chain.is_ur_like(), "{name}");
    }
    assert!(
        !robots
            .iter()
            .find(|r| r.name == "panda")
            .unwrap()
            .chain
            .is_ur_like()
    );
    let from_urdf = robots
        .iter()
        .find(|r| r.name == "ur5e")
        .unwrap()
        .chain
        .ur_geometry()
        .unwrap()
        .clone();
    let from_dh = robots
        .iter()
        .find(|r| r.name == "ur5e-dh")
        .unwrap()
        .chain
        .ur_geometry()
        .unwrap()
        .clone();
    for (a, b) in [
        (from_urdf.d1, from_dh.d1),
        (from_urdf.a2.abs(), from_dh.a2.abs()),
        (from_urdf.a3.abs(), from_dh.a3.abs()),
        (from_urdf.d4.abs(), from_dh.d4.abs()),
        (from_urdf.d5.abs(), from_dh.d5.abs()),
        (from_urdf.d6.abs(), from_dh.d6.abs()),
    ] {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
}

#[test]
fn analytic_round_trips_contain_the_generating_configuration() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for robot in builtins().into_iter().filter(|r| r.chain.is_ur_like()) {
        let chain = robot
            .chain
            .clone()
            .with_tip_from_tcp(nalgebra::Isometry3::translation(0.01, -0.02, 0.15))
            .unwrap();
        for i in 0..500 {
            let mut values = chain.random_configuration(&mut rng).into_vec();
            if i % 10 == 0 {
                let j = rng.random_range(0..6);
                values[j] = [0.0, FRAC_PI_2, -FRAC_PI_2, PI][rng.random_range(0..4)];
            }
            let q = chain.joint_vector(values).unwrap();
            let target = chain.fk(&q);
            let outcome = AnalyticSolver::default()
                .solve(&chain, &target, &IkRequest::default())
                .unwrap();
            assert!(!outcome.solutions.is_empty() && outcome.solutions.len() <= 8);
            for s in &outcome.solutions {
                let (dp, dr) = crate::pose_error(&chain.fk(&s.joints), &target);
                assert!(dp < 1e-6 && dr < 1e-6, "{}: residual {dp} {dr}", robot.name);
                chain.check_limits(&s.joints).unwrap();
            }
            // At a singularity the generating configuration is one of infinitely many.
            let singular = chain.jacobian(&q).svd(false, false).singular_values.min() < 1e-6;
            assert!(
                singular
                    || outcome.solutions.iter().any(|s| same_modulo_2pi(
                        s.joints.as_slice(),
                        q.as_slice(),
                        1e-6
                    )),
                "{}: generating configuration {:?} not among {:?}",
                robot.name,
                q,
                outcome.solutions
            );
        }
    }
}

#[test]
fn numerical_round_trips_for_every_builtin() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for robot in builtins() {
        let chain = &robot.chain;
        let mut solved = 0;
        let total = 100;
        for _ in 0..total {
            let q = chain.random_configuration(&mut rng);
            let target = chain.fk(&q);
            let request = IkRequest {
                mode: IkMode::Numerical,
                time_budget: std::time::Duration::from_millis(200),
                ..IkRequest::default()
            };
            if let Ok(outcome) = solve(chain, &target, &request) {
                let s = &outcome.solutions[0];
                let (dp, dr) = crate::pose_error(&chain.fk(&s.joints), &target);
                assert!(dp <= 1e-6 && dr <= 1e-6);
                chain.check_limits(&s.joints).unwrap();
                solved += 1;
            }
        }
        assert!(solved >= total - 1, "{}: {solved}/{total}", robot.name);
    }
}

#[test]
fn analytic_and_numerical_agree() {
    let chain = crate::Chain::from_dh(&DhTable::ur5e()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..100 {
        let q = chain.random_configuration(&mut rng);
        let target = chain.fk(&q);
        // Start the numerical solver near one analytic solution: it lands on that solution.
        let analytic = solve(
            &chain,
            &target,
            &IkRequest {
                mode: IkMode::Analytic,
                ..IkRequest::default()
            },
        )
        .unwrap();
        for s in &analytic.solutions {
            let nudged: Vec<f64> = s.joints.as_slice().iter().map(|v| v + 0.01).collect();
            let seed = chain.joint_vector(nudged).unwrap();
            let request = IkRequest {
                mode: IkMode::Numerical,
                seed: Some(seed),
                time_budget: std::time::Duration::from_secs(1),
                ..IkRequest::default()
            };
            let numerical = solve(&chain, &target, &request).unwrap();
            let found = numerical.solutions[0].joints.as_slice();
            assert!(
                // Near singularities a pose within 1e-6 allows joint differences of ~1e-5.
                analytic.solutions.iter().any(|a| same_modulo_2pi(
                    found,
                    a.joints.as_slice(),
                    1e-3
                )),
                "numerical {found:?} not among the analytic solutions {:?} for q {q:?}",
                analytic.solutions
            );
        }
    }
}

#[test]
fn failures_are_typed() {
    let robots = builtins();
    let ur = &robots.iter().find(|r| r.name == "ur5e").unwrap().chain;
    let panda = &robots.iter().find(|r| r.name == "panda").unwrap().chain;
    let far = nalgebra::Isometry3::translation(3.0, 0.0, 0.0);
    for chain in [ur, panda] {
        let request = IkRequest {
            time_budget: std::time::Duration::from_millis(2),
            ..IkRequest::default()
        };
        match solve(chain, &far, &request) {
            Err(IkError::Unreachable(info)) => {
                assert!(
                    info.best_position_error_m > 1.0 && info.best_position_error_m.is_finite()
                        || info.solver == SolverKind::Analytic
                );
            }
            other => panic!("expected unreachable, got {other:?}"),
        }
    }
    let request = IkRequest {
        mode: IkMode::Analytic,
        ..IkRequest::default()
    };
    assert!(matches!(
        solve(panda, &far, &request),
        Err(IkError::NotAnalytic { dof: 7 })
    ));
    let seed = ur.joint_vector(vec![0.0; 6]).unwrap();
    let request = IkRequest {
        seed: Some(seed),
        ..IkRequest::default()
    };
    assert!(matches!(
        solve(panda, &far, &request),
        Err(IkError::InvalidSeed(_))
    ));
    let mut nan = nalgebra::Isometry3::identity();
    nan.translation.x = f64::NAN;
    assert_eq!(
        solve(ur, &nan, &IkRequest::default()),
        Err(IkError::InvalidTarget)
    );
}

#[test]
fn numerical_is_deterministic() {
    let robots = builtins();
    let panda = &robots.iter().find(|r| r.name == "panda").unwrap().chain;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let q = panda.random_configuration(&mut rng);
    let target = panda.fk(&q);
    let request = IkRequest {
        mode: IkMode::Numerical,
        rng_seed: 42,
        time_budget: std::time::Duration::from_secs(1),
        ..IkRequest::default()
    };
    let a = solve(panda, &target, &request).unwrap();
    let b = solve(panda, &target, &request).unwrap();
    assert_eq!(a.solutions, b.solutions);
}
