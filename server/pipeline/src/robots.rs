//! The robots a server knows: the built-ins loaded from the robots folder at start, plus chains
//! registered at run time (kept in memory; a restarted server has only the built-ins), and the
//! look-up by name that every robot-taking call shares.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, RwLock};

use graspd_kinematics::{Chain, ModelError};

/// One robot: its name and kinematic chain.
#[derive(Debug)]
pub struct Robot {
    /// The name requests use.
    pub name: String,
    /// The chain from base to tip, with its TCP.
    pub chain: Chain,
    /// Shipped with the server (cannot be replaced) or registered.
    pub builtin: bool,
}

/// Why a registration was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum RegistryError {
    /// The name breaks the naming rule.
    #[error("`{0}` is not a valid robot name: use 1 to 64 letters, digits, '-', '_' or '.'")]
    BadName(String),
    /// The name is taken and `replace` was not asked for.
    #[error("a robot named `{0}` exists; set replace to overwrite it")]
    Exists(String),
    /// Built-ins are read-only.
    #[error("`{0}` is a built-in robot and cannot be replaced")]
    Builtin(String),
}

/// A robot name that names no robot.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum RobotError {
    /// No name was given.
    #[error("missing: name a robot (see ListRobots)")]
    Missing,
    /// The name is not known.
    #[error("robot `{name}` is not known; known robots: {}", known.join(", "))]
    Unknown {
        /// The name asked for.
        name: String,
        /// The names that are known.
        known: Vec<String>,
    },
}

/// The registry, shared by every handler.
#[derive(Debug, Default)]
pub struct RobotRegistry {
    robots: RwLock<BTreeMap<String, Arc<Robot>>>,
}

impl RobotRegistry {
    /// Loads the built-ins listed in `dir/robots.toml`.
    pub fn with_builtins(dir: &Path) -> Result<Self, ModelError> {
        let robots = graspd_kinematics::load_builtin_robots(dir)?
            .into_iter()
            .map(|robot| {
                let entry = Arc::new(Robot {
                    name: robot.name.clone(),
                    chain: robot.chain,
                    builtin: true,
                });
                (robot.name, entry)
            })
            .collect();
        Ok(Self {
            robots: RwLock::new(robots),
        })
    }

    /// The robot of this name.
    pub fn get(&self, name: &str) -> Option<Arc<Robot>> {
        self.read().get(name).cloned()
    }

    /// The robot of this name, or why there is none.
    ///
    /// # Errors
    /// [`RobotError::Missing`] for an empty name, [`RobotError::Unknown`] listing the known
    /// names otherwise.
    pub fn lookup(&self, name: &str) -> Result<Arc<Robot>, RobotError> {
        if name.is_empty() {
            return Err(RobotError::Missing);
        }
        self.get(name).ok_or_else(|| RobotError::Unknown {
            name: name.to_owned(),
            known: self.names(),
        })
    }

    /// Every robot, by name.
    pub fn all(&self) -> Vec<Arc<Robot>> {
        self.read().values().cloned().collect()
    }

    /// The names, for "unknown robot" messages.
    pub fn names(&self) -> Vec<String> {
        self.read().keys().cloned().collect()
    }

    /// Adds (or, with `replace`, overwrites) a registered robot.
    pub fn register(
        &self,
        name: &str,
        chain: Chain,
        replace: bool,
    ) -> Result<Arc<Robot>, RegistryError> {
        let valid = (1..=64).contains(&name.len())
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !valid {
            return Err(RegistryError::BadName(name.to_owned()));
        }
        let mut robots = self
            .robots
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match robots.get(name) {
            Some(existing) if existing.builtin => {
                return Err(RegistryError::Builtin(name.to_owned()));
            }
            Some(_) if !replace => return Err(RegistryError::Exists(name.to_owned())),
            _ => {}
        }
        let robot = Arc::new(Robot {
            name: name.to_owned(),
            chain,
            builtin: false,
        });
        robots.insert(name.to_owned(), Arc::clone(&robot));
        Ok(robot)
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<Robot>>> {
        // A panic while holding the lock cannot leave the map half-written (inserts are atomic).
        self.robots
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspd_kinematics::DhTable;

    fn robots_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots")
    }

    #[test]
    fn loads_the_builtins() {
        let registry = RobotRegistry::with_builtins(&robots_dir()).unwrap();
        let names = registry.names();
        for name in ["panda", "ur5", "ur5e"] {
            assert!(names.iter().any(|n| n == name), "{names:?}");
        }
        assert_eq!(registry.get("panda").unwrap().chain.dof(), 7);
        assert!(registry.get("ur5e").unwrap().chain.is_ur_like());
    }

    #[test]
    fn lookup_names_the_known_robots() {
        let registry = RobotRegistry::with_builtins(&robots_dir()).unwrap();
        assert_eq!(registry.lookup("").unwrap_err(), RobotError::Missing);
        let err = registry.lookup("nope").unwrap_err();
        assert!(
            err.to_string()
                .starts_with("robot `nope` is not known; known robots: panda"),
            "{err}"
        );
        assert_eq!(registry.lookup("ur5e").unwrap().name, "ur5e");
    }

    #[test]
    fn registration_rules() {
        let registry = RobotRegistry::with_builtins(&robots_dir()).unwrap();
        let chain = Chain::from_dh(&DhTable::ur5e()).unwrap();
        assert!(registry.register("my-arm", chain.clone(), false).is_ok());
        assert_eq!(
            registry
                .register("my-arm", chain.clone(), false)
                .unwrap_err(),
            RegistryError::Exists("my-arm".into())
        );
        assert!(registry.register("my-arm", chain.clone(), true).is_ok());
        assert_eq!(
            registry.register("ur5e", chain.clone(), true).unwrap_err(),
            RegistryError::Builtin("ur5e".into())
        );
        assert!(matches!(
            registry.register("bad name", chain.clone(), false),
            Err(RegistryError::BadName(_))
        ));
        assert!(matches!(
            registry.register("", chain, false),
            Err(RegistryError::BadName(_))
        ));
        assert!(!registry.get("my-arm").unwrap().builtin);
    }
}
