//! The `urdf` target: text (and the two link names) into the chain builders, URDF and DH
//! TOML, and every chain they accept through forward kinematics, link poses, the Jacobian,
//! limits and the TCP offset.
//!
//! Input: the document, then optionally `\0` base link `\0` tip link (lossy UTF-8). Without
//! link names the chain runs from the first `<link name=…>` of the text to the last one.

use graspd_kinematics::{Chain, DhTable};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::Reached;

/// Longest document read (a URDF of a real arm is about 12 KiB).
pub const MAX_TEXT: usize = 128 * 1024;

/// One `urdf` input.
pub fn run(data: &[u8]) -> Reached {
    let data = data.get(..MAX_TEXT).unwrap_or(data);
    let mut parts = data.splitn(3, |&b| b == 0);
    let text = String::from_utf8_lossy(parts.next().unwrap_or_default());
    let names = (parts.next(), parts.next());
    let (base, tip) = match names {
        (Some(base), Some(tip)) => (
            String::from_utf8_lossy(base).into_owned(),
            String::from_utf8_lossy(tip).into_owned(),
        ),
        _ => {
            let links = link_names(&text);
            (
                links.first().copied().unwrap_or_default().to_owned(),
                links.last().copied().unwrap_or_default().to_owned(),
            )
        }
    };
    let mut reached = Reached::at("refused", 0);
    if let Ok(chain) = Chain::from_urdf(&text, &base, &tip) {
        assert_eq!(
            chain.base_link(),
            base,
            "the chain starts at the base link asked for"
        );
        assert_eq!(
            chain.tip_link(),
            tip,
            "the chain ends at the tip link asked for"
        );
        exercise(&chain);
        reached = Reached::at("urdf chain", chain.dof());
    }
    if let Ok(table) = DhTable::from_toml(&text)
        && let Ok(chain) = Chain::from_dh(&table)
    {
        assert_eq!(chain.dof(), table.joints.len(), "one joint a DH row");
        exercise(&chain);
        reached = Reached::at("dh chain", chain.dof());
    }
    reached
}

/// The names of the `<link name="…">` elements, in document order (a plain scan, not XML).
fn link_names(text: &str) -> Vec<&str> {
    text.match_indices("<link")
        .filter_map(|(at, _)| {
            let rest = text.get(at..)?;
            let start = rest.find("name=\"")? + "name=\"".len();
            let len = rest.get(start..)?.find('"')?;
            rest.get(start..start + len)
        })
        .collect()
}

/// A built chain through everything that reads it.
pub(crate) fn exercise(chain: &Chain) {
    let dof = chain.dof();
    assert!(dof > 0, "a chain has a joint");
    assert_eq!(chain.joints().len(), dof);
    assert_eq!(chain.joint_names().len(), dof);
    assert_eq!(chain.limits().len(), dof);
    let mut rng = ChaCha8Rng::seed_from_u64(dof as u64);
    let mid = chain.mid_configuration();
    let random = chain.random_configuration(&mut rng);
    assert_eq!(random.len(), dof);
    for q in [&mid, &random] {
        let _ = chain.fk(q);
        let poses = chain.link_poses(q);
        assert_eq!(poses.len(), chain.link_names().len(), "a pose a link");
        let jacobian = chain.jacobian(q);
        assert_eq!(jacobian.shape(), (6, dof), "6 × DoF");
        let _ = chain.check_limits(q);
    }
    if random.as_slice().iter().all(|v| v.is_finite()) {
        assert!(
            chain.check_limits(&random).is_ok(),
            "a random configuration is within the limits: {:?}",
            random.as_slice()
        );
    }
    let _ = chain.joint_vector(vec![0.0; dof]);
    let _ = chain.joint_vector(vec![f64::NAN; dof]);
    let _ = chain.joint_vector(vec![0.0; dof + 1]);
    let tcp = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.1),
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
    );
    if let Ok(with_tcp) = chain.clone().with_tip_from_tcp(tcp) {
        let _ = with_tcp.fk(&mid);
        let _ = with_tcp.is_ur_like();
    }
    let _ = chain.ur_geometry();
}
