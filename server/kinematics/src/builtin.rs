//! The robots the server ships: `robots/robots.toml` lists each one (URDF or DH file, base and
//! tip link, TCP offset, source and licence), and [`load_builtin_robots`] builds them all.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Deserialize;

use crate::chain::Chain;
use crate::dh::DhTable;
use crate::error::ModelError;

/// The manifest's file name inside a robots directory.
pub const MANIFEST: &str = "robots.toml";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    robot: Vec<ManifestEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestEntry {
    name: String,
    #[serde(default)]
    urdf: Option<String>,
    #[serde(default)]
    dh: Option<String>,
    base_link: String,
    tip_link: String,
    #[serde(default)]
    tcp: Option<TcpOffset>,
    source: String,
    license: String,
}

/// `tip_from_tcp` as written in the manifest: translation (m) and roll-pitch-yaw (rad, URDF order).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TcpOffset {
    #[serde(default)]
    xyz: [f64; 3],
    #[serde(default)]
    rpy: [f64; 3],
}

/// One built-in robot.
#[derive(Debug, Clone)]
pub struct BuiltinRobot {
    /// The name requests use (`ur5e`, `panda`, …).
    pub name: String,
    /// Its chain, TCP offset applied.
    pub chain: Chain,
    /// Where the model comes from.
    pub source: String,
    /// The model file's licence.
    pub license: String,
}

/// Loads every robot listed in `dir/robots.toml`.
///
/// ```
/// let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots");
/// let robots = graspd_kinematics::load_builtin_robots(dir)?;
/// let panda = robots.iter().find(|r| r.name == "panda").expect("panda ships");
/// assert_eq!(panda.chain.dof(), 7);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn load_builtin_robots(dir: impl AsRef<Path>) -> Result<Vec<BuiltinRobot>, ModelError> {
    let dir = dir.as_ref();
    let manifest_path = dir.join(MANIFEST);
    let text = read(&manifest_path)?;
    let manifest: Manifest = toml::from_str(&text).map_err(|e| ModelError::Manifest {
        path: manifest_path.clone(),
        message: e.to_string(),
    })?;
    manifest
        .robot
        .into_iter()
        .map(|entry| {
            let name = entry.name.clone();
            build(dir, &manifest_path, entry).map_err(|source| ModelError::Robot {
                robot: name,
                source: Box::new(source),
            })
        })
        .collect()
}

fn read(path: &Path) -> Result<String, ModelError> {
    std::fs::read_to_string(path).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn build(
    dir: &Path,
    manifest_path: &Path,
    entry: ManifestEntry,
) -> Result<BuiltinRobot, ModelError> {
    let chain = match (&entry.urdf, &entry.dh) {
        (Some(urdf), None) => {
            Chain::from_urdf(&read(&dir.join(urdf))?, &entry.base_link, &entry.tip_link)?
        }
        (None, Some(dh)) => {
            let path: PathBuf = dir.join(dh);
            let table = DhTable::from_toml(&read(&path)?).map_err(|e| ModelError::Manifest {
                path: path.clone(),
                message: e.to_string(),
            })?;
            let chain = Chain::from_dh(&table)?;
            if chain.base_link() != entry.base_link || chain.tip_link() != entry.tip_link {
                return Err(ModelError::Manifest {
                    path: manifest_path.to_path_buf(),
                    message: format!(
                        "robot `{}`: a DH chain runs from `{}` to `{}`",
                        entry.name,
                        chain.base_link(),
                        chain.tip_link()
                    ),
                });
            }
            chain
        }
        _ => {
            return Err(ModelError::Manifest {
                path: manifest_path.to_path_buf(),
                message: format!("robot `{}`: give exactly one of `urdf` or `dh`", entry.name),
            });
        }
    };
    let chain = match &entry.tcp {
        Some(TcpOffset {
            xyz: [x, y, z],
            rpy: [roll, pitch, yaw],
        }) => chain.with_tip_from_tcp(Isometry3::from_parts(
            Translation3::new(*x, *y, *z),
            UnitQuaternion::from_euler_angles(*roll, *pitch, *yaw),
        ))?,
        None => chain,
    };
    Ok(BuiltinRobot {
        name: entry.name,
        chain,
        source: entry.source,
        license: entry.license,
    })
}
