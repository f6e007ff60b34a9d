//! What one call may cost: the largest cloud, depth image, IK batch, per-target IK budget and
//! URDF a server takes, with their defaults. A request past a limit is refused before any work
//! with RESOURCE_EXHAUSTED, naming the request field, the limit and the setting that raises it.

use serde::Deserialize;
use tonic::Status;

/// The per-call limits (`[limits]` in the config file, or the `GRASPD_MAX_…` variables).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Points of a packed cloud (invalid ones included): a 1280 × 1080 frame fits.
    pub max_cloud_points: usize,
    /// Pixels of a depth image.
    pub max_image_pixels: usize,
    /// IK targets of one SolveIK call.
    pub max_ik_targets: usize,
    /// The largest per-target IK budget a request may ask for (`timeout_us`), microseconds.
    pub max_ik_timeout_us: u32,
    /// Bytes of a URDF document in RegisterRobot.
    pub max_urdf_bytes: usize,
    /// `<joint` elements of a URDF document in RegisterRobot (transmissions' included).
    pub max_urdf_joints: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_cloud_points: 1_400_000,
            max_image_pixels: 1_400_000,
            max_ik_targets: 4096,
            max_ik_timeout_us: 100_000,
            max_urdf_bytes: 4 * 1024 * 1024,
            max_urdf_joints: 512,
        }
    }
}

/// One limit: its setting's name in the file and in the environment.
#[derive(Debug, Clone, Copy)]
pub struct Limit {
    setting: &'static str,
    env: &'static str,
    value: usize,
}

impl Limits {
    /// The cloud point limit.
    #[must_use]
    pub fn cloud_points(&self) -> Limit {
        Limit::new(
            "max_cloud_points",
            "GRASPD_MAX_CLOUD_POINTS",
            self.max_cloud_points,
        )
    }

    /// The depth image pixel limit.
    #[must_use]
    pub fn image_pixels(&self) -> Limit {
        Limit::new(
            "max_image_pixels",
            "GRASPD_MAX_IMAGE_PIXELS",
            self.max_image_pixels,
        )
    }

    /// The IK batch limit.
    #[must_use]
    pub fn ik_targets(&self) -> Limit {
        Limit::new(
            "max_ik_targets",
            "GRASPD_MAX_IK_TARGETS",
            self.max_ik_targets,
        )
    }

    /// The per-target IK budget limit.
    #[must_use]
    pub fn ik_timeout_us(&self) -> Limit {
        Limit::new(
            "max_ik_timeout_us",
            "GRASPD_MAX_IK_TIMEOUT_US",
            self.max_ik_timeout_us as usize,
        )
    }

    /// The URDF size limit.
    #[must_use]
    pub fn urdf_bytes(&self) -> Limit {
        Limit::new(
            "max_urdf_bytes",
            "GRASPD_MAX_URDF_BYTES",
            self.max_urdf_bytes,
        )
    }

    /// The URDF joint limit.
    #[must_use]
    pub fn urdf_joints(&self) -> Limit {
        Limit::new(
            "max_urdf_joints",
            "GRASPD_MAX_URDF_JOINTS",
            self.max_urdf_joints,
        )
    }

    /// Every limit, for validation.
    fn all(&self) -> [Limit; 6] {
        [
            self.cloud_points(),
            self.image_pixels(),
            self.ik_targets(),
            self.ik_timeout_us(),
            self.urdf_bytes(),
            self.urdf_joints(),
        ]
    }

    /// The first limit that is 0 (nothing would pass), by its setting's name.
    #[must_use]
    pub fn zero(&self) -> Option<&'static str> {
        self.all()
            .into_iter()
            .find(|limit| limit.value == 0)
            .map(|limit| limit.setting)
    }
}

impl Limit {
    const fn new(setting: &'static str, env: &'static str, value: usize) -> Self {
        Self {
            setting,
            env,
            value,
        }
    }

    /// Refuses `count` `what` of request field `field` past the limit.
    ///
    /// # Errors
    /// RESOURCE_EXHAUSTED naming the field, the count, the limit and its setting.
    pub fn check(&self, field: &str, count: usize, what: &str) -> Result<(), Status> {
        if count <= self.value {
            return Ok(());
        }
        Err(Status::resource_exhausted(format!(
            "{field}: {count} {what} is more than this server's limit of {} (setting `{}`, \
             environment {})",
            self.value, self.setting, self.env
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_names_the_field_the_limit_and_the_setting() {
        let limits = Limits::default();
        assert!(
            limits
                .ik_targets()
                .check("targets_in_base", 4096, "targets")
                .is_ok()
        );
        let status = limits
            .ik_targets()
            .check("targets_in_base", 4097, "targets")
            .unwrap_err();
        assert_eq!(status.code(), tonic::Code::ResourceExhausted);
        assert_eq!(
            status.message(),
            "targets_in_base: 4097 targets is more than this server's limit of 4096 (setting \
             `max_ik_targets`, environment GRASPD_MAX_IK_TARGETS)"
        );
    }

    #[test]
    fn a_zero_limit_is_named() {
        assert_eq!(Limits::default().zero(), None);
        let limits = Limits {
            max_urdf_joints: 0,
            ..Limits::default()
        };
        assert_eq!(limits.zero(), Some("max_urdf_joints"));
    }
}
