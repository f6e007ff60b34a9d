//! Scratch checks.
use graspd_kinematics::*;
fn main() {
    let robots = load_builtin_robots(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots")).unwrap();
    for r in &robots { if r.chain.is_ur_like() { println!("{} ur-like", r.name); } }
    let ur = &robots.iter().find(|r| r.name == "ur5e").unwrap().chain;
    let q = ur.joint_vector(vec![0.4, -1.2, 1.1, -1.4, -1.5, 0.2]).unwrap();
    let t = ur.fk(&q);
    let o = solve(ur, &t, &IkRequest::default()).unwrap();
    let dh = &robots.iter().find(|r| r.name == "ur5e-dh").unwrap().chain;
    let od = solve(dh, &dh.fk(&q), &IkRequest::default()).unwrap();
    println!("dh count {}", od.solutions.len());
    let big = IkRequest { tolerance: Tolerance { position_m: 1.0, orientation_rad: 1.0 }, ..IkRequest::default() };
    let ob = solve(ur, &t, &big);
    println!("loose {:?}", ob.map(|o| o.solutions.len()));
    for s in &o.solutions { println!("{:?} {:e} {:e}", s.joints.as_slice(), s.position_error_m, s.orientation_error_rad); }
}
#[allow(dead_code)]
fn extra() {}
