//! PROTOCOLS.md §1, inverse kinematics: targets from FK of uniform joint vectors (fixed seed, one
//! in ten with joints set to 0, ±π/2, π), our analytic and numerical solvers and the peers
//! (`ik-geo` on the UR5e, `k` on the Panda) on the same targets in the same run; a human table,
//! then one JSON line per row.
//!
//! `cargo bench -p graspd-kinematics --features peers --bench ik_protocol -- --targets 1000`
//! (default 10,000 targets per robot; `IK_TARGETS` works too). `ik-geo` builds `nlopt` with
//! cmake; with CMake 4 set `CMAKE_POLICY_VERSION_MINIMUM=3.5`. The analytic rows count a target
//! as singular when its generating configuration's smallest Jacobian singular value is below
//! 1e-4, and "generating configuration among the solutions" allows 1e-5 rad per joint.

#![allow(
    clippy::expect_used,
    clippy::print_stdout,
    clippy::indexing_slicing,
    reason = "a bench binary: a failed setup stops the run loudly, and the report goes to stdout"
)]

use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::time::{Duration, Instant};

use graspd_kinematics::{
    Chain, IkMode, IkRequest, IkSolution, JointVector, Tolerance, load_builtin_robots, pose_error,
};
use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BUDGET: Duration = Duration::from_millis(5);
const TOL: f64 = 1e-6;
/// A target whose generating configuration has a Jacobian singular value below this counts as
/// singular (its generating configuration is one of a continuum, or ill-conditioned).
const SINGULAR_SIGMA: f64 = 1e-4;
/// Joint-space tolerance (rad) for "the generating configuration is among the solutions": the
/// URDF model is UR-like only to ~4e-10 (its rounded π/2 constants), which near-singular poses
/// amplify to ~1e-6 rad in joint space.
const GENERATING_TOL: f64 = 1e-5;

struct Row {
    robot: &'static str,
    solver: &'static str,
    seed: &'static str,
    times_us: Vec<f64>,
    /// Best residual (max of m and rad) of a returned in-limits solution per target.
    best: Vec<f64>,
}

impl Row {
    fn stats(&self) -> (f64, f64, f64, f64, f64) {
        let n = self.times_us.len().max(1) as f64;
        let mut sorted = self.times_us.clone();
        sorted.sort_by(f64::total_cmp);
        let pick = |f: f64| {
            sorted
                .get(((sorted.len() as f64 - 1.0) * f).round() as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        let mean = self.times_us.iter().sum::<f64>() / n;
        let ok6 = self.best.iter().filter(|r| **r <= TOL).count() as f64 / n;
        let ok3 = self.best.iter().filter(|r| **r <= 1e-3).count() as f64 / n;
        (ok6, ok3, mean, pick(0.5), pick(0.99))
    }
}

fn targets(chain: &Chain, count: usize, seed: u64) -> Vec<JointVector> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|i| {
            let mut q = chain.random_configuration(&mut rng).into_vec();
            if i % 10 == 0 {
                for _ in 0..rng.random_range(1..=3) {
                    let j = rng.random_range(0..q.len());
                    let value = [0.0, FRAC_PI_2, -FRAC_PI_2, PI][rng.random_range(0..4)];
                    if chain.joints()[j].limits.contains(value) {
                        q[j] = value;
                    }
                }
            }
            chain.joint_vector(q).expect("finite, right length")
        })
        .collect()
}

fn residual(chain: &Chain, q: &[f64], target: &Isometry3<f64>) -> f64 {
    let Ok(q) = chain.joint_vector(q.to_vec()) else {
        return f64::INFINITY;
    };
    if chain.check_limits(&q).is_err() {
        return f64::INFINITY;
    }
    let (dp, dr) = pose_error(&chain.fk(&q), target);
    dp.max(dr)
}

fn same_modulo_2pi(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| {
        let d = (x - y).rem_euclid(TAU);
        d.min(TAU - d) < GENERATING_TOL
    })
}

/// The analytic rows' extra statistics over their targets.
#[derive(Default)]
struct AnalyticStats {
    /// How many targets got each number of solutions (index = count).
    counts: [usize; 9],
    /// Worst FK residual of any returned solution.
    worst: f64,
    /// Targets whose generating configuration is among the solutions.
    generating: usize,
    /// Targets whose generating configuration is not singular.
    non_singular: usize,
    /// Non-singular targets whose generating configuration is among the solutions.
    generating_ns: usize,
}

impl AnalyticStats {
    /// Takes in the `solutions` for `target`, the FK of `q`; with `IK_DEBUG` set, prints the
    /// targets that lost their generating configuration.
    fn record(
        &mut self,
        chain: &Chain,
        q: &JointVector,
        target: &Isometry3<f64>,
        solutions: &[IkSolution],
    ) {
        if let Some(c) = self.counts.get_mut(solutions.len()) {
            *c += 1;
        }
        for s in solutions {
            self.worst = self.worst.max(residual(chain, s.joints.as_slice(), target));
        }
        let found = solutions
            .iter()
            .any(|s| same_modulo_2pi(s.joints.as_slice(), q.as_slice()));
        self.generating += usize::from(found);
        let singular = chain.jacobian(q).svd(false, false).singular_values.min() < SINGULAR_SIGMA;
        if !singular {
            self.non_singular += 1;
            self.generating_ns += usize::from(found);
        }
        if std::env::var("IK_DEBUG").is_ok() && (solutions.is_empty() || (!singular && !found)) {
            let sv = chain.jacobian(q).svd(false, false).singular_values.min();
            println!(
                "debug: q {:?} min σ {sv:e} solutions {}: {:?}",
                q.as_slice(),
                solutions.len(),
                solutions
                    .iter()
                    .map(|s| (s.joints.as_slice().to_vec(), s.position_error_m))
                    .collect::<Vec<_>>()
            );
        }
    }

    /// Prints the statistics of `robot` over `targets` targets: a human line, then a JSON line.
    fn report(&self, robot: &str, targets: usize) {
        let Self {
            counts,
            worst,
            generating,
            non_singular,
            generating_ns,
        } = *self;
        println!(
            "{robot} analytic: worst FK residual of any returned solution {worst:.2e}; solution counts {counts:?} (index = count); generating configuration among solutions {:.4} (non-singular targets: {:.4} of {non_singular})",
            generating as f64 / targets as f64,
            generating_ns as f64 / non_singular.max(1) as f64,
        );
        println!(
            "{{\"protocol\":\"ik\",\"robot\":\"{robot}\",\"solver\":\"graspd-analytic\",\"extra\":\"analytic\",\"worst_residual\":{worst:e},\"solution_counts\":{counts:?},\"generating_rate\":{:.5},\"generating_rate_nonsingular\":{:.5}}}",
            generating as f64 / targets as f64,
            generating_ns as f64 / non_singular.max(1) as f64
        );
    }
}

/// Our solver in `mode` on every target, seeded from mid-limits or (`seed == "random"`) a random
/// configuration; the analytic rows also report [`AnalyticStats`].
fn run_ours(
    chain: &Chain,
    robot: &'static str,
    qs: &[JointVector],
    mode: IkMode,
    seed: &'static str,
) -> Row {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut row = Row {
        robot,
        solver: if mode == IkMode::Analytic {
            "graspd-analytic"
        } else {
            "graspd-numerical"
        },
        seed,
        times_us: vec![],
        best: vec![],
    };
    let mut stats = AnalyticStats::default();
    for q in qs {
        let target = chain.fk(q);
        let start_seed = if seed == "random" {
            Some(chain.random_configuration(&mut rng))
        } else {
            None
        };
        let request = IkRequest {
            mode,
            seed: start_seed,
            time_budget: BUDGET,
            tolerance: Tolerance {
                position_m: TOL,
                orientation_rad: TOL,
            },
            ..IkRequest::default()
        };
        let t = Instant::now();
        let result = graspd_kinematics::solve(chain, &target, &request);
        row.times_us.push(t.elapsed().as_secs_f64() * 1e6);
        let solutions = result.map(|o| o.solutions).unwrap_or_default();
        let best = solutions
            .iter()
            .map(|s| residual(chain, s.joints.as_slice(), &target))
            .fold(f64::INFINITY, f64::min);
        row.best.push(best);
        if mode == IkMode::Analytic {
            stats.record(chain, q, &target, &solutions);
        }
    }
    if mode == IkMode::Analytic {
        stats.report(robot, qs.len());
    }
    row
}

/// ik-geo's three-parallel-two-intersecting solver for the chain's zero-pose axes, and the TCP
/// pose at zero (ik-geo's end-effector rotation is relative to it).
fn ik_geo_robot(chain: &Chain) -> (ik_geo::robot::Robot, Isometry3<f64>) {
    use ik_geo::nalgebra as na;
    let zeros = chain.joint_vector(vec![0.0; 6]).expect("6 joints");
    // Axes and points at q = 0 from the Jacobian at zero: ω column = axis; a point from FK.
    let tcp0 = chain.fk(&zeros);
    let mut h = na::Matrix3x6::<f64>::zeros();
    let mut p = ik_geo::inverse_kinematics::auxiliary::Matrix3x7::<f64>::zeros();
    let mut previous = na::Vector3::<f64>::zeros();
    let jac = chain.jacobian(&zeros);
    // v = ω × (tcp − o)  ⇒  tcp + ω × v is a point on the axis (ω unit).
    let axis_line = |j: usize| {
        let w = nalgebra::Vector3::new(jac[(3, j)], jac[(4, j)], jac[(5, j)]);
        let v = nalgebra::Vector3::new(jac[(0, j)], jac[(1, j)], jac[(2, j)]);
        (w, tcp0.translation.vector + w.cross(&v))
    };
    // ik-geo wants p56 = 0: joints 5 and 6 share the point where their axes meet.
    let ((w5, o5), (w6, o6)) = (axis_line(4), axis_line(5));
    let b = w5.dot(&w6);
    let d = o5 - o6;
    let s5 = (b * w6.dot(&d) - w5.dot(&d)) / (1.0 - b * b);
    let wrist = o5 + w5 * s5;
    for j in 0..6 {
        let (w, o) = axis_line(j);
        let o = if j >= 4 { wrist } else { o };
        let axis = na::Vector3::new(w.x, w.y, w.z);
        let o = na::Vector3::new(o.x, o.y, o.z);
        h.set_column(j, &axis);
        p.set_column(j, &(o - previous));
        previous = o;
    }
    let t = tcp0.translation.vector;
    p.set_column(6, &(na::Vector3::new(t.x, t.y, t.z) - previous));
    let mut kin = ik_geo::inverse_kinematics::auxiliary::Kinematics::<6, 7>::new();
    kin.h = h;
    kin.p = p;
    (
        ik_geo::robot::Robot::three_parallel_two_intersecting(kin),
        tcp0,
    )
}

/// ik-geo's three-parallel-two-intersecting solver, fed the chain's zero-pose axes.
fn run_ik_geo(chain: &Chain, robot: &'static str, qs: &[JointVector]) -> Row {
    use ik_geo::nalgebra as na;
    use ik_geo::robot::IKSolver;
    let (solver, tcp0) = ik_geo_robot(chain);
    let r0 = tcp0.rotation.to_rotation_matrix();
    let mut row = Row {
        robot,
        solver: "ik-geo",
        seed: "mid",
        times_us: vec![],
        best: vec![],
    };
    for q in qs {
        let target = chain.fk(q);
        // ik-geo's end-effector rotation is relative to the zero pose.
        let r = (target.rotation.to_rotation_matrix() * r0.inverse()).into_inner();
        let rot = na::Matrix3::from_iterator(r.iter().copied());
        let pos = na::Vector3::new(
            target.translation.x,
            target.translation.y,
            target.translation.z,
        );
        let t = Instant::now();
        let solutions = solver.ik(rot, pos);
        row.times_us.push(t.elapsed().as_secs_f64() * 1e6);
        let best = solutions
            .iter()
            .map(|(s, _)| {
                // Wrap into the limits (ik-geo returns angles in (−π, π]).
                let wrapped: Vec<f64> = s
                    .iter()
                    .zip(chain.joints())
                    .map(|(v, j)| {
                        if j.limits.contains(*v) {
                            *v
                        } else {
                            v - TAU * (v / TAU).round()
                        }
                    })
                    .collect();
                residual(chain, &wrapped, &target)
            })
            .fold(f64::INFINITY, f64::min);
        row.best.push(best);
    }
    row
}

/// k's Jacobian solver, restarted from random seeds until converged or the budget is spent.
fn run_k(
    chain: &Chain,
    urdf_path: &str,
    tip: &str,
    robot: &'static str,
    qs: &[JointVector],
    seed: &'static str,
) -> Row {
    use k::InverseKinematicsSolver as _;
    let kchain = k::Chain::<f64>::from_urdf_file(urdf_path).expect("panda urdf");
    let end = kchain.find_link(tip).expect("tip link");
    let arm = k::SerialChain::from_end(end);
    let solver = k::JacobianIkSolver::new(TOL, TOL, 0.5, 100);
    let tcp_inv = chain.tip_from_tcp().inverse();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mid = chain.mid_configuration();
    let mut row = Row {
        robot,
        solver: "k",
        seed,
        times_us: vec![],
        best: vec![],
    };
    for q in qs {
        let target = chain.fk(q);
        let hand = target * tcp_inv;
        let goal = k::nalgebra::Isometry3::from_parts(
            k::nalgebra::Translation3::new(
                hand.translation.x,
                hand.translation.y,
                hand.translation.z,
            ),
            k::nalgebra::UnitQuaternion::from_quaternion(k::nalgebra::Quaternion::new(
                hand.rotation.w,
                hand.rotation.i,
                hand.rotation.j,
                hand.rotation.k,
            )),
        );
        let first = if seed == "random" {
            chain.random_configuration(&mut rng)
        } else {
            mid.clone()
        };
        let t = Instant::now();
        arm.set_joint_positions_clamped(first.as_slice());
        let mut ok = solver.solve(&arm, &goal).is_ok();
        while !ok && t.elapsed() < BUDGET {
            arm.set_joint_positions_clamped(chain.random_configuration(&mut rng).as_slice());
            ok = solver.solve(&arm, &goal).is_ok();
        }
        row.times_us.push(t.elapsed().as_secs_f64() * 1e6);
        row.best.push(if ok {
            residual(chain, &arm.joint_positions(), &target)
        } else {
            f64::INFINITY
        });
    }
    row
}

/// Writes, one line per target, the generating configuration and the `panda_hand` pose (x y z
/// qx qy qz qw, base frame, TCP offset removed) for the PyBullet peer (`graspd.bench_ik_pybullet`).
fn dump_hand_targets(chain: &Chain, targets: &[JointVector], path: &str) {
    use std::io::Write as _;
    let tcp_inverse = chain.tip_from_tcp().inverse();
    let mut out = String::new();
    for q in targets {
        let hand = chain.fk(q) * tcp_inverse;
        let (t, r) = (hand.translation.vector, hand.rotation.coords);
        let values: Vec<String> = q
            .as_slice()
            .iter()
            .chain([t.x, t.y, t.z, r.x, r.y, r.z, r.w].iter())
            .map(|v| format!("{v:.17e}"))
            .collect();
        out.push_str(&values.join(" "));
        out.push('\n');
    }
    let written = std::fs::File::create(path).and_then(|mut f| f.write_all(out.as_bytes()));
    if let Err(err) = written {
        eprintln!("cannot write {path}: {err}");
    }
}

/// The target count: `--targets N`, else `IK_TARGETS`, else 10,000.
fn target_count() -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == "--targets")
        .and_then(|i| args.get(i + 1))
        .cloned()
        .or_else(|| std::env::var("IK_TARGETS").ok())
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000usize)
}

/// Prints the rows as a human table.
fn print_table(rows: &[Row]) {
    println!(
        "\n{:<6} {:<17} {:<7} {:>8} {:>9} {:>9} {:>9} {:>10} {:>9}",
        "robot",
        "solver",
        "seed",
        "targets",
        "ok@1e-6",
        "ok@1e-3",
        "mean_us",
        "median_us",
        "p99_us"
    );
    for r in rows {
        let (ok6, ok3, mean, median, p99) = r.stats();
        println!(
            "{:<6} {:<17} {:<7} {:>8} {:>9.5} {:>9.5} {:>9.2} {:>10.2} {:>9.2}",
            r.robot,
            r.solver,
            r.seed,
            r.times_us.len(),
            ok6,
            ok3,
            mean,
            median,
            p99
        );
    }
}

/// Prints one JSON line per row.
fn print_json(rows: &[Row]) {
    for r in rows {
        let (ok6, ok3, mean, median, p99) = r.stats();
        println!(
            "{{\"protocol\":\"ik\",\"robot\":\"{}\",\"solver\":\"{}\",\"seed\":\"{}\",\"targets\":{},\"tol\":1e-6,\"success\":{ok6:.5},\"success_1e-3\":{ok3:.5},\"mean_us\":{mean:.3},\"median_us\":{median:.3},\"p99_us\":{p99:.3}}}",
            r.robot,
            r.solver,
            r.seed,
            r.times_us.len()
        );
    }
}

fn main() {
    let count = target_count();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots");
    let robots = load_builtin_robots(dir).expect("built-in robots");
    let find = |name: &str| {
        robots
            .iter()
            .find(|r| r.name == name)
            .map(|r| r.chain.clone())
            .expect("robot")
    };
    let ur5e = find("ur5e");
    let panda = find("panda");
    let mut rows = Vec::new();
    let ur_targets = targets(&ur5e, count, 2024);
    rows.push(run_ours(
        &ur5e,
        "ur5e",
        &ur_targets,
        IkMode::Analytic,
        "mid",
    ));
    rows.push(run_ik_geo(&ur5e, "ur5e", &ur_targets));
    rows.push(run_ours(
        &ur5e,
        "ur5e",
        &ur_targets,
        IkMode::Numerical,
        "mid",
    ));
    rows.push(run_ours(
        &ur5e,
        "ur5e",
        &ur_targets,
        IkMode::Numerical,
        "random",
    ));
    let panda_targets = targets(&panda, count, 2025);
    if let Ok(path) = std::env::var("IK_DUMP_PANDA") {
        dump_hand_targets(&panda, &panda_targets, &path);
    }
    for seed in ["mid", "random"] {
        rows.push(run_ours(
            &panda,
            "panda",
            &panda_targets,
            IkMode::Numerical,
            seed,
        ));
        rows.push(run_k(
            &panda,
            &format!("{dir}/panda.urdf"),
            "panda_hand",
            "panda",
            &panda_targets,
            seed,
        ));
    }
    print_table(&rows);
    print_json(&rows);
}
