//! Analytic grasp quality of two soft-finger contacts: force closure over a friction grid (as
//! GraspNet-1Billion evaluates), the Ferrari–Canny ε (radius of the largest origin-centred ball
//! inside the convex hull of the contact wrenches, linearised friction cones), computed as the
//! minimum of the hull's support function over wrench directions, and Li and Sastry's
//! wrench-space volume √det(G Gᵀ).

use nalgebra::{Point3, SVector, Vector3};

/// The friction coefficients force closure is tested at.
pub const FRICTION_GRID: [f32; 6] = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2];

/// Edges of each linearised friction cone.
const CONE_EDGES: usize = 8;
/// Torsional friction of a soft finger, as a fraction of the tangential friction, over the
/// torque scale (a contact patch of about 5 mm radius).
const TORSION_PATCH_M: f64 = 0.005;

/// Analytic quality of one grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quality {
    /// tan of the larger angle between a contact's inward normal and the closing line: the
    /// smallest friction coefficient at which the pair is in force closure.
    pub friction_needed: f32,
    /// The smallest coefficient of [`FRICTION_GRID`] at which the grasp is in force closure;
    /// `None` when at none.
    pub min_force_closure_friction: Option<f32>,
    /// Ferrari–Canny ε at the planning friction (0 when the origin is not inside the GWS).
    pub epsilon: f32,
    /// Wrench-space volume √det(G Gᵀ) of the primitive wrenches.
    pub gws_volume: f32,
}

/// Contacts closer together than this are one contact, not a pair: two points of one surface
/// seen face-on spread less than this along its normal (depth noise σ ≤ 0.5 mm at the D435's
/// 0.5–0.7 m, averaged in 4 mm voxels, and 1 mm quantisation), so the line through them points
/// wherever the noise does; and nothing a parallel-jaw gripper holds is this thin.
pub const MIN_CONTACT_SPAN: f32 = 0.002;

/// The friction a two-contact grasp needs: the contacts' outward normals against the closing
/// line (from contact a to contact b). A degenerate pair needs infinite friction, which no grid
/// coefficient reaches: contacts closer than [`MIN_CONTACT_SPAN`] (one point squeezed from two
/// sides resists no torque about the axes through it, and the noise sets their line), normals
/// that do not both face away from the other contact (parallel normals push the object along,
/// tangent ones slide), or normals that are not finite.
///
/// ```
/// use graspd_grasp::metrics::friction_needed;
/// use nalgebra::{Point3, Vector3};
/// let normals = [-Vector3::x(), Vector3::x()];
/// let across = [Point3::new(-0.02, 0.0, 0.0), Point3::new(0.02, 0.0, 0.0)];
/// assert_eq!(friction_needed(&across, &normals), 0.0);
/// // The same normals on (nearly) one point: no force closure at any friction.
/// let one_point = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.0005, 0.0, 0.0)];
/// assert_eq!(friction_needed(&one_point, &normals), f32::INFINITY);
/// // Parallel normals (both contacts on faces turned the same way).
/// assert_eq!(friction_needed(&across, &[Vector3::x(), Vector3::x()]), f32::INFINITY);
/// ```
pub fn friction_needed(contacts: &[Point3<f32>; 2], normals: &[Vector3<f32>; 2]) -> f32 {
    let line = contacts[1] - contacts[0];
    let separation = line.norm();
    if !separation.is_finite() || separation < MIN_CONTACT_SPAN {
        return f32::INFINITY;
    }
    let axis = line / separation;
    // The finger at a pushes along +axis, so a's outward normal should point along −axis.
    let cos_a = (-normals[0]).dot(&axis).clamp(-1.0, 1.0);
    let cos_b = normals[1].dot(&axis).clamp(-1.0, 1.0);
    let cos = cos_a.min(cos_b);
    if cos_a.is_nan() || cos_b.is_nan() || cos <= 0.0 {
        return f32::INFINITY;
    }
    (1.0 - cos * cos).sqrt() / cos
}

/// The smallest grid coefficient at which the grasp is in force closure.
pub fn min_force_closure(friction_needed: f32) -> Option<f32> {
    FRICTION_GRID.into_iter().find(|&mu| friction_needed <= mu)
}

/// Primitive wrenches of the two contacts (soft fingers, linearised cones) about `centre`, torques
/// divided by `torque_scale` (metres) so forces and torques are comparable.
fn wrenches(
    contacts: &[Point3<f32>; 2],
    normals: &[Vector3<f32>; 2],
    centre: &Point3<f32>,
    friction: f64,
    torque_scale: f64,
) -> Vec<[f64; 6]> {
    let mut out = Vec::with_capacity(2 * (CONE_EDGES + 2));
    for (contact, normal) in contacts.iter().zip(normals) {
        let inward: Vector3<f64> = -normal.cast::<f64>();
        let r: Vector3<f64> = (contact - centre).cast::<f64>() / torque_scale;
        let helper = if inward.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let t1 = inward.cross(&helper).normalize();
        let t2 = inward.cross(&t1);
        for k in 0..CONE_EDGES {
            let phi = std::f64::consts::TAU * k as f64 / CONE_EDGES as f64;
            let force = inward + (t1 * phi.cos() + t2 * phi.sin()) * friction;
            let torque = r.cross(&force);
            out.push([force.x, force.y, force.z, torque.x, torque.y, torque.z]);
        }
        let torsion = inward * (friction * TORSION_PATCH_M / torque_scale);
        for sign in [1.0, -1.0] {
            let t = torsion * sign;
            out.push([0.0, 0.0, 0.0, t.x, t.y, t.z]);
        }
    }
    out
}

/// Unit directions in wrench space where the search for ε starts: the 12 axis directions and
/// a fixed spread of others (deterministic).
fn start_directions() -> &'static [SVector<f64, 6>] {
    static DIRECTIONS: std::sync::OnceLock<Vec<SVector<f64, 6>>> = std::sync::OnceLock::new();
    DIRECTIONS.get_or_init(|| {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let mut out = Vec::with_capacity(12 + START_DIRECTIONS);
        for axis in 0..6 {
            for sign in [1.0, -1.0] {
                let mut u = SVector::<f64, 6>::zeros();
                if let Some(c) = u.get_mut(axis) {
                    *c = sign;
                }
                out.push(u);
            }
        }
        while out.len() < 12 + START_DIRECTIONS {
            let u = SVector::<f64, 6>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            if let Some(u) = u.try_normalize(1e-6) {
                out.push(u);
            }
        }
        out
    })
}

/// Directions tried before refinement.
const START_DIRECTIONS: usize = 244;
/// Refinement steps from the best starts.
const REFINE_STARTS: usize = 6;
const REFINE_STEPS: usize = 40;

/// The support function h(u) = max_i wᵢ·u and the wrench attaining it.
fn support(wrenches: &[SVector<f64, 6>], u: &SVector<f64, 6>) -> (f64, SVector<f64, 6>) {
    let mut best = (f64::NEG_INFINITY, SVector::<f64, 6>::zeros());
    for w in wrenches {
        let h = w.dot(u);
        if h > best.0 {
            best = (h, *w);
        }
    }
    best
}

/// Ferrari–Canny ε: the radius of the largest origin-centred ball inside conv(W), which is the
/// minimum over unit directions of the support function. Found from fixed starts refined by
/// projected subgradient descent on the sphere; 0 when the origin is outside (h < 0 somewhere).
fn epsilon(wrenches: &[SVector<f64, 6>]) -> f64 {
    let mut starts: Vec<(f64, SVector<f64, 6>)> = start_directions()
        .iter()
        .map(|u| (support(wrenches, u).0, *u))
        .collect();
    starts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best = starts.first().map_or(0.0, |s| s.0);
    for (h0, u0) in starts.into_iter().take(REFINE_STARTS) {
        let (mut u, mut h, mut step) = (u0, h0, 0.2);
        for _ in 0..REFINE_STEPS {
            let (_, w) = support(wrenches, &u);
            let tangent = w - u * w.dot(&u);
            let Some(next) = (u - tangent * step).try_normalize(1e-12) else {
                break;
            };
            let (hn, _) = support(wrenches, &next);
            if hn < h {
                (u, h) = (next, hn);
            } else {
                step *= 0.5;
            }
        }
        best = best.min(h);
    }
    best.max(0.0)
}

/// Li and Sastry's wrench-space volume: √det(G Gᵀ) of the primitive wrenches G (6 × m).
fn wrench_volume(wrenches: &[SVector<f64, 6>]) -> f64 {
    let mut gram = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    for w in wrenches {
        gram += w * w.transpose();
    }
    gram.determinant().max(0.0).sqrt()
}

/// Full analytic quality at `friction` about the object's centre.
pub fn quality(
    contacts: &[Point3<f32>; 2],
    normals: &[Vector3<f32>; 2],
    object_centre: &Point3<f32>,
    friction: f32,
    torque_scale: f32,
) -> Quality {
    let needed = friction_needed(contacts, normals);
    let w: Vec<SVector<f64, 6>> = wrenches(
        contacts,
        normals,
        object_centre,
        f64::from(friction),
        f64::from(torque_scale.max(1e-3)),
    )
    .iter()
    .map(|w| SVector::<f64, 6>::from_row_slice(w))
    .collect();
    let (epsilon, gws_volume) = (epsilon(&w), wrench_volume(&w));
    Quality {
        friction_needed: needed,
        min_force_closure_friction: min_force_closure(needed),
        epsilon: epsilon as f32,
        gws_volume: gws_volume as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(angle: f32) -> ([Point3<f32>; 2], [Vector3<f32>; 2]) {
        // Contacts on ±x of the origin; normals tilted by `angle` from the closing line.
        let (s, c) = angle.sin_cos();
        (
            [Point3::new(-0.02, 0.0, 0.0), Point3::new(0.02, 0.0, 0.0)],
            [Vector3::new(-c, s, 0.0), Vector3::new(c, s, 0.0)],
        )
    }

    #[test]
    fn friction_needed_is_the_tangent_of_the_tilt() {
        let (p, n) = pair(0.3);
        assert!((friction_needed(&p, &n) - 0.3_f32.tan()).abs() < 1e-5);
        assert_eq!(min_force_closure(0.3_f32.tan()), Some(0.4));
        let (p, n) = pair(0.0);
        assert_eq!(min_force_closure(friction_needed(&p, &n)), Some(0.2));
        // Normals pointing the wrong way: never in force closure.
        assert_eq!(friction_needed(&p, &[n[1], n[0]]), f32::INFINITY);
        assert_eq!(min_force_closure(f32::INFINITY), None);
    }

    #[test]
    fn degenerate_pairs_are_never_in_force_closure() {
        let (p, n) = pair(0.0);
        // Coincident, nearly coincident (the noise's line), parallel and tangent normals.
        let point = [p[0]; 2];
        let nearly = [p[0], p[0] + Vector3::new(0.0015, 0.0, 0.0)];
        let just_apart = [p[0], p[0] + Vector3::new(MIN_CONTACT_SPAN, 0.0, 0.0)];
        let tangent = [Vector3::y(), Vector3::y()];
        for (contacts, normals) in [
            (point, n),
            (nearly, n),
            (p, [n[1], n[1]]),
            (p, [n[0], n[0]]),
            (p, tangent),
            (p, [Vector3::new(f32::NAN, 0.0, 0.0), n[1]]),
        ] {
            let needed = friction_needed(&contacts, &normals);
            assert_eq!(needed, f32::INFINITY, "{contacts:?} {normals:?}");
            let q = quality(&contacts, &normals, &Point3::origin(), 0.5, 0.04);
            assert_eq!(q.min_force_closure_friction, None);
        }
        assert_eq!(friction_needed(&just_apart, &n), 0.0);
    }

    #[test]
    fn epsilon_falls_as_the_contacts_tilt_and_rises_with_friction() {
        let centre = Point3::origin();
        let (p, n) = pair(0.0);
        let straight = quality(&p, &n, &centre, 0.5, 0.04);
        let (p2, n2) = pair(0.35);
        let tilted = quality(&p2, &n2, &centre, 0.5, 0.04);
        assert!(
            straight.epsilon > 0.0 && straight.gws_volume > 0.0,
            "{straight:?}"
        );
        assert!(
            tilted.epsilon < straight.epsilon,
            "{tilted:?} vs {straight:?}"
        );
        let grippy = quality(&p, &n, &centre, 1.0, 0.04);
        assert!(grippy.epsilon > straight.epsilon);
        assert!(grippy.gws_volume > straight.gws_volume);
        // Past the friction cone the origin leaves the hull.
        let (p3, n3) = pair(0.7);
        assert_eq!(quality(&p3, &n3, &centre, 0.5, 0.04).epsilon, 0.0);
    }
}
