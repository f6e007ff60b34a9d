//! The robots a server knows: the built-ins loaded from the robots folder at start, plus chains
//! registered at run time, and the look-up by name that every robot-taking call shares.
//!
//! Without a [`RobotStore`] registrations live in this process's memory only. With one, the
//! store is the truth: a registration is written there before it is used, a look-up that misses
//! (or finds that the stored file changed since it was loaded) reads through to it, so a robot
//! registered through any server sharing the folder resolves on every one of them, and after
//! they all restart.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, RwLock};

use graspd_kinematics::{Chain, ModelError};

use crate::store::{RobotSource, RobotStore, Stamp, StoreError};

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
    /// The caller went away (cancelled, or its deadline passed) before the change was made.
    #[error("the call was cancelled or its deadline passed before the robot was registered")]
    Abandoned,
    /// The shared store could not take the registration (nothing was registered).
    #[error("{0}")]
    Store(String),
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

/// A known robot and, when it came from the store, the stamp of the file it was built from.
#[derive(Debug, Clone)]
struct Entry {
    robot: Arc<Robot>,
    stamp: Option<Stamp>,
}

/// The registry, shared by every handler.
#[derive(Debug, Default)]
pub struct RobotRegistry {
    robots: RwLock<BTreeMap<String, Entry>>,
    store: Option<RobotStore>,
}

impl RobotRegistry {
    /// Loads the built-ins listed in `dir/robots.toml`.
    pub fn with_builtins(dir: &Path) -> Result<Self, ModelError> {
        let robots = graspd_kinematics::load_builtin_robots(dir)?
            .into_iter()
            .map(|robot| {
                let entry = Entry {
                    robot: Arc::new(Robot {
                        name: robot.name.clone(),
                        chain: robot.chain,
                        builtin: true,
                    }),
                    stamp: None,
                };
                (robot.name, entry)
            })
            .collect();
        Ok(Self {
            robots: RwLock::new(robots),
            store: None,
        })
    }

    /// The registry keeping registrations in `store` (shared with other servers).
    #[must_use]
    pub fn with_store(mut self, store: RobotStore) -> Self {
        self.store = Some(store);
        self
    }

    /// The shared store, if any.
    #[must_use]
    pub fn store(&self) -> Option<&RobotStore> {
        self.store.as_ref()
    }

    /// The robot of this name: a built-in, or a registered one (with a store: as stored now).
    pub fn get(&self, name: &str) -> Option<Arc<Robot>> {
        let cached = self.read().get(name).cloned();
        let Some(store) = &self.store else {
            return cached.map(|entry| entry.robot);
        };
        match cached {
            Some(entry) if entry.robot.builtin => Some(entry.robot),
            cached => {
                let now = store.stamp(name)?;
                match cached {
                    Some(entry) if entry.stamp == Some(now) => Some(entry.robot),
                    _ => self.read_through(store, name),
                }
            }
        }
    }

    /// Loads `name` from the store into the cache. A stored file that cannot make a chain is
    /// logged to stderr once per version and treated as absent.
    fn read_through(&self, store: &RobotStore, name: &str) -> Option<Arc<Robot>> {
        let built = store.load(name).and_then(|loaded| {
            loaded
                .map(|(source, stamp)| {
                    source
                        .chain()
                        .map(|chain| (chain, stamp))
                        .map_err(|err| StoreError::Corrupt {
                            path: store.dir().join(format!("{name}.toml")),
                            problem: err.to_string(),
                        })
                })
                .transpose()
        });
        match built {
            Ok(Some((chain, stamp))) => {
                let robot = Arc::new(Robot {
                    name: name.to_owned(),
                    chain,
                    builtin: false,
                });
                self.write().insert(
                    name.to_owned(),
                    Entry {
                        robot: Arc::clone(&robot),
                        stamp: Some(stamp),
                    },
                );
                Some(robot)
            }
            Ok(None) => None,
            Err(err) => {
                eprintln!("graspd: robot `{name}` in the store is unusable: {err}");
                None
            }
        }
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

    /// Every robot, by name (with a store: every stored one too).
    pub fn all(&self) -> Vec<Arc<Robot>> {
        self.names()
            .iter()
            .filter_map(|name| self.get(name))
            .collect()
    }

    /// The names, for "unknown robot" messages.
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = match &self.store {
            None => self.read().keys().cloned().collect(),
            Some(store) => {
                let mut names = store.names();
                names.extend(
                    self.read()
                        .values()
                        .filter(|entry| entry.robot.builtin)
                        .map(|entry| entry.robot.name.clone()),
                );
                names
            }
        };
        names.sort();
        names.dedup();
        names
    }

    /// Adds (or, with `replace`, overwrites) a registered robot made from `source`. With a
    /// store, the robot is stored first and registered only if that succeeded: a refused
    /// registration changes nothing, here or in the store.
    pub fn register(
        &self,
        name: &str,
        chain: Chain,
        source: &RobotSource,
        replace: bool,
    ) -> Result<Arc<Robot>, RegistryError> {
        self.register_unless(name, chain, source, replace, &|| false)
    }

    /// As [`register`](Self::register), unless `abandoned()` says the caller has gone by the
    /// time the registry is locked for the change: then nothing is stored or registered.
    pub fn register_unless(
        &self,
        name: &str,
        chain: Chain,
        source: &RobotSource,
        replace: bool,
        abandoned: &dyn Fn() -> bool,
    ) -> Result<Arc<Robot>, RegistryError> {
        let valid = (1..=64).contains(&name.len())
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !valid {
            return Err(RegistryError::BadName(name.to_owned()));
        }
        let mut robots = self.write();
        match robots.get(name) {
            Some(existing) if existing.robot.builtin => {
                return Err(RegistryError::Builtin(name.to_owned()));
            }
            Some(_) if !replace && self.store.is_none() => {
                return Err(RegistryError::Exists(name.to_owned()));
            }
            _ => {}
        }
        if abandoned() {
            return Err(RegistryError::Abandoned);
        }
        let stamp = match &self.store {
            None => None,
            Some(store) => {
                store.save(name, source, replace).map_err(|err| match err {
                    StoreError::Exists(name) => RegistryError::Exists(name),
                    err => RegistryError::Store(err.to_string()),
                })?;
                store.stamp(name)
            }
        };
        let robot = Arc::new(Robot {
            name: name.to_owned(),
            chain,
            builtin: false,
        });
        robots.insert(
            name.to_owned(),
            Entry {
                robot: Arc::clone(&robot),
                stamp,
            },
        );
        Ok(robot)
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Entry>> {
        // A panic while holding the lock cannot leave the map half-written (inserts are atomic).
        self.robots
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, BTreeMap<String, Entry>> {
        self.robots
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// The UR5e's URDF between its base and its flange, as a registration sends it.
    fn ur5e_source(tcp_z: f64) -> RobotSource {
        let urdf = std::fs::read_to_string(robots_dir().join("ur5e.urdf")).unwrap();
        RobotSource::new(
            &urdf,
            "base_link",
            "tool0",
            Some(&nalgebra::Isometry3::translation(0.0, 0.0, tcp_z)),
        )
    }

    #[test]
    fn registration_rules() {
        let registry = RobotRegistry::with_builtins(&robots_dir()).unwrap();
        let source = ur5e_source(0.1);
        let chain = source.chain().unwrap();
        let register =
            |name: &str, replace| registry.register(name, chain.clone(), &source, replace);
        assert!(register("my-arm", false).is_ok());
        assert_eq!(
            register("my-arm", false).unwrap_err(),
            RegistryError::Exists("my-arm".into())
        );
        assert!(register("my-arm", true).is_ok());
        assert_eq!(
            register("ur5e", true).unwrap_err(),
            RegistryError::Builtin("ur5e".into())
        );
        assert!(matches!(
            register("bad name", false),
            Err(RegistryError::BadName(_))
        ));
        assert!(matches!(
            register("", false),
            Err(RegistryError::BadName(_))
        ));
        assert!(!registry.get("my-arm").unwrap().builtin);
    }

    #[test]
    fn an_abandoned_registration_changes_nothing() {
        let dir = store_dir("abandoned");
        let registry = replica(&dir);
        let source = ur5e_source(0.1);
        let err = registry
            .register_unless("late", source.chain().unwrap(), &source, false, &|| true)
            .unwrap_err();
        assert_eq!(err, RegistryError::Abandoned);
        assert!(registry.get("late").is_none());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn store_dir(tag: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("graspd-registry-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn replica(dir: &Path) -> RobotRegistry {
        RobotRegistry::with_builtins(&robots_dir())
            .unwrap()
            .with_store(RobotStore::open(dir).unwrap())
    }

    fn tcp_z(robot: &Robot) -> f64 {
        robot.chain.tip_from_tcp().translation.vector.z
    }

    #[test]
    fn replicas_sharing_a_store_see_each_others_robots_at_once_and_after_a_restart() {
        let dir = store_dir("replicas");
        let (a, b) = (replica(&dir), replica(&dir));
        assert!(b.get("cell-arm").is_none());
        let source = ur5e_source(0.1);
        a.register("cell-arm", source.chain().unwrap(), &source, false)
            .unwrap();
        // Registered through A, solved through B: the same chain.
        let on_b = b.get("cell-arm").expect("read through");
        assert_eq!(on_b.chain.dof(), 6);
        assert!((tcp_z(&on_b) - 0.1).abs() < 1e-12);
        assert!(b.names().iter().any(|n| n == "cell-arm"));
        assert!(b.all().iter().any(|r| r.name == "cell-arm"));
        // B cannot claim the name again; a replacement through B reaches A.
        let other = ur5e_source(0.2);
        let chain = other.chain().unwrap();
        assert_eq!(
            b.register("cell-arm", chain.clone(), &other, false)
                .unwrap_err(),
            RegistryError::Exists("cell-arm".into())
        );
        assert!((tcp_z(&a.get("cell-arm").unwrap()) - 0.1).abs() < 1e-12);
        b.register("cell-arm", chain, &other, true).unwrap();
        assert!((tcp_z(&a.get("cell-arm").unwrap()) - 0.2).abs() < 1e-12);
        // Every replica restarted: still there.
        drop((a, b));
        let restarted = replica(&dir);
        assert!((tcp_z(&restarted.get("cell-arm").unwrap()) - 0.2).abs() < 1e-12);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_refused_registration_leaves_the_store_as_it_was() {
        let dir = store_dir("refused");
        let registry = replica(&dir);
        let source = ur5e_source(0.1);
        let chain = source.chain().unwrap();
        for name in ["ur5e", "bad name"] {
            assert!(
                registry
                    .register(name, chain.clone(), &source, true)
                    .is_err()
            );
        }
        assert!(RobotStore::open(&dir).unwrap().names().is_empty());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        // A stored file that no longer makes a chain is not served.
        std::fs::write(
            dir.join("broken.toml"),
            "name = \"broken\"\nurdf = \"<robot/>\"\nbase_link = \"a\"\ntip_link = \"b\"\n",
        )
        .unwrap();
        assert!(registry.get("broken").is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
