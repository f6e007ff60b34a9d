//! A folder of registered robots that several servers share (one volume mounted by every
//! replica) and that outlives them: one TOML file a robot with what registered it — the URDF
//! text, the base and tip links and the TCP — so any server can rebuild its chain.
//!
//! A file is written whole or not at all: to a temporary name first, then moved into place. A
//! new name is claimed with a hard link, which fails if another server claimed it first, so two
//! registrations of one name cannot both win; a replacement is a rename over the old file.
//! Readers tell a file that changed from the one they loaded by its [`Stamp`].

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use graspd_kinematics::{Chain, ModelError};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// What a robot was registered from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotSource {
    /// The URDF text.
    pub urdf: String,
    /// The chain's base link.
    pub base_link: String,
    /// The chain's tip link.
    pub tip_link: String,
    /// The TCP in the tip link's frame: translation (x, y, z) metres and rotation (w, x, y, z);
    /// `None`: the tip link's origin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_from_tcp: Option<[f64; 7]>,
}

impl RobotSource {
    /// The source of a chain from `urdf` between two links, with an optional TCP.
    #[must_use]
    pub fn new(
        urdf: &str,
        base_link: &str,
        tip_link: &str,
        tip_from_tcp: Option<&Isometry3<f64>>,
    ) -> Self {
        Self {
            urdf: urdf.to_owned(),
            base_link: base_link.to_owned(),
            tip_link: tip_link.to_owned(),
            tip_from_tcp: tip_from_tcp.map(|t| {
                let (v, q) = (t.translation.vector, t.rotation.quaternion());
                [v.x, v.y, v.z, q.w, q.i, q.j, q.k]
            }),
        }
    }

    /// The TCP as an isometry.
    #[must_use]
    pub fn tcp(&self) -> Option<Isometry3<f64>> {
        self.tip_from_tcp.map(|[x, y, z, w, i, j, k]| {
            Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_quaternion(Quaternion::new(w, i, j, k)),
            )
        })
    }

    /// The chain it describes.
    ///
    /// # Errors
    /// The URDF or the TCP cannot make a chain.
    pub fn chain(&self) -> Result<Chain, ModelError> {
        let chain = Chain::from_urdf(&self.urdf, &self.base_link, &self.tip_link)?;
        match self.tcp() {
            Some(tcp) => chain.with_tip_from_tcp(tcp),
            None => Ok(chain),
        }
    }
}

/// One stored file: the robot's name and source.
#[derive(Debug, Serialize, Deserialize)]
struct StoredRobot {
    name: String,
    #[serde(flatten)]
    source: RobotSource,
}

/// Which version of a file a server loaded: a new file (a rename or a link) has a new inode,
/// and its size and time change with what was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    inode: u64,
    len: u64,
    modified: Option<SystemTime>,
}

impl Stamp {
    fn of(metadata: &std::fs::Metadata) -> Self {
        #[cfg(unix)]
        let inode = std::os::unix::fs::MetadataExt::ino(metadata);
        #[cfg(not(unix))]
        let inode = 0;
        Self {
            inode,
            len: metadata.len(),
            modified: metadata.modified().ok(),
        }
    }
}

/// Why the store could not do what was asked.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    /// Another registration holds the name.
    #[error("a robot named `{0}` is stored; set replace to overwrite it")]
    Exists(String),
    /// The folder or a file could not be read or written.
    #[error("robot store {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A stored file is not a robot (edited by hand, or written by another version).
    #[error("robot store {path}: {problem}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
}

/// The shared folder.
#[derive(Debug, Clone)]
pub struct RobotStore {
    dir: PathBuf,
}

impl RobotStore {
    /// The store in `dir`, created if missing; refused unless this server can write there.
    ///
    /// # Errors
    /// [`StoreError::Io`] when the folder cannot be made or written.
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        let io = |source| StoreError::Io {
            path: dir.to_owned(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let probe = dir.join(format!(".probe.{}", std::process::id()));
        std::fs::write(&probe, b"").map_err(io)?;
        std::fs::remove_file(&probe).map_err(io)?;
        Ok(Self {
            dir: dir.to_owned(),
        })
    }

    /// The folder.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{name}.toml"))
    }

    /// The stamp of the stored file of `name`, `None` when there is none.
    #[must_use]
    pub fn stamp(&self, name: &str) -> Option<Stamp> {
        std::fs::metadata(self.path(name))
            .ok()
            .map(|m| Stamp::of(&m))
    }

    /// The stored source of `name` with the stamp of the file read; `None` when there is none.
    ///
    /// # Errors
    /// The file cannot be read, or is not a stored robot of that name.
    pub fn load(&self, name: &str) -> Result<Option<(RobotSource, Stamp)>, StoreError> {
        let path = self.path(name);
        let file = match std::fs::File::open(&path) {
            Ok(file) => file,
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(StoreError::Io { path, source }),
        };
        let io = |source| StoreError::Io {
            path: path.clone(),
            source,
        };
        // The stamp of the file opened (a rename after the open does not change what is read).
        let stamp = Stamp::of(&file.metadata().map_err(io)?);
        let text = std::io::read_to_string(file).map_err(io)?;
        let stored: StoredRobot = toml::from_str(&text).map_err(|err| StoreError::Corrupt {
            path: path.clone(),
            problem: err.to_string(),
        })?;
        if stored.name != name {
            return Err(StoreError::Corrupt {
                path,
                problem: format!("holds robot `{}`", stored.name),
            });
        }
        Ok(Some((stored.source, stamp)))
    }

    /// Stores `source` as `name`: a new name only if no file holds it (unless `replace`).
    ///
    /// # Errors
    /// [`StoreError::Exists`] for a name taken without `replace`; [`StoreError::Io`] when the
    /// file cannot be written (nothing is left behind).
    pub fn save(&self, name: &str, source: &RobotSource, replace: bool) -> Result<(), StoreError> {
        let text = toml::to_string(&StoredRobot {
            name: name.to_owned(),
            source: source.clone(),
        })
        .map_err(|err| StoreError::Corrupt {
            path: self.path(name),
            problem: err.to_string(),
        })?;
        let path = self.path(name);
        let temporary = self
            .dir
            .join(format!(".{name}.{}.{}.tmp", std::process::id(), unique()));
        let io = |path: &Path, source| StoreError::Io {
            path: path.to_owned(),
            source,
        };
        let written = write_synced(&temporary, text.as_bytes());
        let placed = written.and_then(|()| {
            if replace {
                std::fs::rename(&temporary, &path)
            } else {
                std::fs::hard_link(&temporary, &path)
            }
        });
        let result = match placed {
            Ok(()) => Ok(()),
            Err(err) if err.kind() == std::io::ErrorKind::AlreadyExists => {
                Err(StoreError::Exists(name.to_owned()))
            }
            Err(err) => Err(io(&path, err)),
        };
        // After a link (or a failure) the temporary name is left; it goes either way.
        let _ = std::fs::remove_file(&temporary);
        result
    }

    /// The names stored, sorted.
    #[must_use]
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.dir)
            .into_iter()
            .flatten()
            .filter_map(Result::ok)
            .filter_map(|entry| {
                let name = entry.file_name().into_string().ok()?;
                let stem = name.strip_suffix(".toml")?;
                (!stem.starts_with('.')).then(|| stem.to_owned())
            })
            .collect();
        names.sort();
        names
    }
}

/// A number unique in this process, for temporary names.
fn unique() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// Writes a whole file and flushes it to the disk before it is moved into place.
fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut file = std::fs::File::create(path)?;
    file.write_all(bytes)?;
    file.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("graspd-store-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn source(tip: &str) -> RobotSource {
        RobotSource::new(
            "<robot name=\"r\"/>",
            "base",
            tip,
            Some(&Isometry3::translation(0.0, 0.0, 0.1)),
        )
    }

    #[test]
    fn a_stored_robot_reads_back_and_a_name_is_claimed_once() {
        let dir = folder("claim");
        let store = RobotStore::open(&dir).unwrap();
        assert!(store.load("arm").unwrap().is_none());
        store.save("arm", &source("tool0"), false).unwrap();
        let (read, stamp) = store.load("arm").unwrap().unwrap();
        assert_eq!(read, source("tool0"));
        assert_eq!(read.tcp().unwrap().translation.vector.z, 0.1);
        assert_eq!(store.stamp("arm"), Some(stamp));
        // A second claim of the name fails and leaves the first.
        assert!(matches!(
            store.save("arm", &source("other"), false),
            Err(StoreError::Exists(_))
        ));
        assert_eq!(store.load("arm").unwrap().unwrap().0, source("tool0"));
        // A replacement is a new file, with a new stamp.
        store.save("arm", &source("flange"), true).unwrap();
        let (read, replaced) = store.load("arm").unwrap().unwrap();
        assert_eq!(read.tip_link, "flange");
        assert_ne!(replaced, stamp);
        assert_eq!(store.names(), ["arm"]);
        // No temporary file is left behind.
        let files: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(files.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_file_that_is_not_a_robot_is_refused_by_path() {
        let dir = folder("corrupt");
        let store = RobotStore::open(&dir).unwrap();
        std::fs::write(dir.join("x.toml"), "name = 3").unwrap();
        let err = store.load("x").unwrap_err();
        assert!(matches!(err, StoreError::Corrupt { .. }), "{err}");
        assert!(err.to_string().contains("x.toml"));
        store.save("y", &source("t"), false).unwrap();
        std::fs::rename(dir.join("y.toml"), dir.join("z.toml")).unwrap();
        assert!(
            store
                .load("z")
                .unwrap_err()
                .to_string()
                .contains("holds robot `y`")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_unwritable_folder_is_refused_at_open() {
        let file = folder("file");
        std::fs::write(&file, b"").unwrap();
        assert!(matches!(
            RobotStore::open(&file),
            Err(StoreError::Io { .. })
        ));
        std::fs::remove_file(&file).unwrap();
    }
}
