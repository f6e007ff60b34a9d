//! Parallel-jaw gripper geometry as data, with the built-in Franka Hand and Robotiq 2F-85, and
//! the boxes (fingers, palm, closing region) it occupies in the grasp frame.

use nalgebra::Vector3;

/// A parallel-jaw gripper. Lengths in metres; see the grasp frame in the crate docs. The hand
/// is described at an opening; fingers extend along +x from the palm and close along y.
#[derive(Debug, Clone, PartialEq)]
pub struct Gripper {
    /// Name for reports.
    pub name: String,
    /// Largest opening between the inner finger faces (the stroke).
    pub max_width: f32,
    /// Smallest opening that still grips.
    pub min_width: f32,
    /// Finger extent along the approach (x).
    pub finger_length: f32,
    /// Finger extent along z.
    pub finger_width: f32,
    /// Finger extent along the closing axis (y).
    pub finger_thickness: f32,
    /// Palm extent along x (behind the fingers).
    pub palm_depth: f32,
    /// Palm extent along z.
    pub palm_width: f32,
    /// Palm extent along the closing axis (y).
    pub palm_length: f32,
    /// Flange to TCP distance along the approach.
    pub flange_to_tcp: f32,
    /// TCP to fingertip end along the approach (the TCP sits between the finger pads).
    pub tcp_to_fingertip: f32,
}

/// A gripper description that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("gripper_geometry.{field}: {problem}")]
pub struct GripperError {
    /// The offending field.
    pub field: &'static str,
    /// What is wrong.
    pub problem: String,
}

impl Gripper {
    /// The Franka Emika Hand (datasheet: 80 mm stroke, TCP 103.4 mm from the flange). How far
    /// the fingertips reach past the TCP (10.8 mm) and how wide the palm is across the fingers'
    /// width (68 mm) are measured on the hand's collision meshes in `franka_panda/panda.urdf`:
    /// the lowest height at which the hand, straight down or sideways, keeps off a table.
    pub fn franka_hand() -> Self {
        Self {
            name: "franka_hand".to_owned(),
            max_width: 0.08,
            min_width: 0.0,
            finger_length: 0.045,
            finger_width: 0.02,
            finger_thickness: 0.01,
            palm_depth: 0.06,
            palm_width: 0.068,
            palm_length: 0.204,
            flange_to_tcp: 0.1034,
            tcp_to_fingertip: 0.0108,
        }
    }

    /// The Robotiq 2F-85 (85 mm stroke, TCP about 150 mm from the flange with its coupling).
    pub fn robotiq_2f85() -> Self {
        Self {
            name: "robotiq_2f85".to_owned(),
            max_width: 0.085,
            min_width: 0.0,
            finger_length: 0.04,
            finger_width: 0.022,
            finger_thickness: 0.012,
            palm_depth: 0.09,
            palm_width: 0.075,
            palm_length: 0.15,
            flange_to_tcp: 0.15,
            tcp_to_fingertip: 0.01,
        }
    }

    /// A built-in gripper by name.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "franka_hand" | "franka" | "panda_hand" => Some(Self::franka_hand()),
            "robotiq_2f85" | "robotiq_2f_85" => Some(Self::robotiq_2f85()),
            _ => None,
        }
    }

    /// The names [`Gripper::builtin`] knows.
    pub const BUILTIN_NAMES: [&'static str; 2] = ["franka_hand", "robotiq_2f85"];

    /// Checks every length is finite and positive and the widths are ordered.
    pub fn validate(&self) -> Result<(), GripperError> {
        let fields = [
            ("max_width", self.max_width),
            ("finger_length", self.finger_length),
            ("finger_width", self.finger_width),
            ("finger_thickness", self.finger_thickness),
            ("palm_depth", self.palm_depth),
            ("palm_width", self.palm_width),
            ("palm_length", self.palm_length),
        ];
        for (field, value) in fields {
            if !(value.is_finite() && value > 0.0 && value < 1.0) {
                return Err(GripperError {
                    field,
                    problem: format!("{value} m is not a length in (0, 1) m"),
                });
            }
        }
        for (field, value) in [
            ("min_width", self.min_width),
            ("flange_to_tcp", self.flange_to_tcp),
            ("tcp_to_fingertip", self.tcp_to_fingertip),
        ] {
            if !(value.is_finite() && (0.0..1.0).contains(&value)) {
                return Err(GripperError {
                    field,
                    problem: format!("{value} m is not a length in [0, 1) m"),
                });
            }
        }
        if self.min_width >= self.max_width {
            return Err(GripperError {
                field: "min_width",
                problem: format!(
                    "{} m is not below max_width {} m",
                    self.min_width, self.max_width
                ),
            });
        }
        if self.tcp_to_fingertip > self.finger_length {
            return Err(GripperError {
                field: "tcp_to_fingertip",
                problem: format!(
                    "{} m is longer than the finger ({} m)",
                    self.tcp_to_fingertip, self.finger_length
                ),
            });
        }
        Ok(())
    }

    /// The hand's boxes in the grasp frame for fingertips at `x = tip` and the fingers opened to
    /// `opening`, with the hand shifted by `shift` along y: (centre, half extents) each.
    pub fn boxes(&self, tip: f32, opening: f32, shift: f32) -> HandBoxes {
        let finger_x = tip - self.finger_length / 2.0;
        let finger_y = opening / 2.0 + self.finger_thickness / 2.0;
        let finger_half = Vector3::new(
            self.finger_length / 2.0,
            self.finger_thickness / 2.0,
            self.finger_width / 2.0,
        );
        let palm_half = Vector3::new(
            self.palm_depth / 2.0,
            self.palm_length / 2.0,
            self.palm_width / 2.0,
        );
        HandBoxes {
            fingers: [
                (Vector3::new(finger_x, shift - finger_y, 0.0), finger_half),
                (Vector3::new(finger_x, shift + finger_y, 0.0), finger_half),
            ],
            palm: (
                Vector3::new(tip - self.finger_length - self.palm_depth / 2.0, shift, 0.0),
                palm_half,
            ),
            closing: (
                Vector3::new(finger_x, shift, 0.0),
                Vector3::new(
                    self.finger_length / 2.0,
                    opening / 2.0,
                    self.finger_width / 2.0,
                ),
            ),
        }
    }
}

/// Boxes of the hand in the grasp frame: (centre, half extents).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandBoxes {
    /// The two fingers (−y, +y).
    pub fingers: [(Vector3<f32>, Vector3<f32>); 2],
    /// The palm behind the fingers, spanning the closing axis.
    pub palm: (Vector3<f32>, Vector3<f32>),
    /// The closing region between the fingers.
    pub closing: (Vector3<f32>, Vector3<f32>),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_are_valid() {
        for name in Gripper::BUILTIN_NAMES {
            Gripper::builtin(name).unwrap().validate().unwrap();
        }
        assert!(Gripper::builtin("spoon").is_none());
    }

    #[test]
    fn validation_names_the_field() {
        let mut g = Gripper::franka_hand();
        g.finger_length = -1.0;
        assert_eq!(g.validate().unwrap_err().field, "finger_length");
        let mut g = Gripper::franka_hand();
        g.min_width = 0.09;
        let err = g.validate().unwrap_err();
        assert_eq!(err.field, "min_width");
        assert!(err.to_string().starts_with("gripper_geometry.min_width:"));
    }

    #[test]
    fn boxes_lie_where_the_frame_says() {
        let g = Gripper::franka_hand();
        let boxes = g.boxes(0.01, 0.08, 0.0);
        // Fingers on either side of the closing region, tips at x = 0.01.
        let (c, h) = boxes.fingers[1];
        assert!((c.x + h.x - 0.01).abs() < 1e-6);
        assert!((c.y - h.y - 0.04).abs() < 1e-6);
        let (p, ph) = boxes.palm;
        assert!((p.x + ph.x - (0.01 - g.finger_length)).abs() < 1e-6);
    }
}
