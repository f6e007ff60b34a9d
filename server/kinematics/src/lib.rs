//! Serial-chain kinematics: robot models from URDF or DH tables, forward kinematics, geometric
//! Jacobians, and inverse kinematics (analytic for the UR family, numerical for any chain).
//!
//! Units are metres and radians; poses are `base_from_*` isometries.
//!
//! Modules, lowest layer first (each uses only those before it):
//! - [`error`]: model and joint-input errors;
//! - [`ur_geometry`]: the UR-family geometry, recognised from joint axes and FK;
//! - [`chain`]: the serial-chain model, FK and Jacobian (caching its UR geometry, if any);
//! - [`dh`], [`urdf`], [`builtin`]: building chains from DH tables, URDF, the shipped robots;
//! - [`ik`]: inverse kinematics on a chain (shared types, [`solve`]; the [`ik::analytic`] and
//!   [`ik::numeric`] solvers).
//!
//! ```
//! use graspd_kinematics::{solve, Chain, DhTable, IkRequest};
//! let chain = Chain::from_dh(&DhTable::ur5e())?;
//! let q = chain.joint_vector(vec![0.3, -1.0, 1.4, -0.9, 1.2, 0.5])?;
//! let base_from_tcp = chain.fk(&q);
//! let outcome = solve(&chain, &base_from_tcp, &IkRequest::default())?;
//! for solution in &outcome.solutions {
//!     assert!(solution.position_error_m < 1e-6);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod builtin;
pub mod chain;
pub mod dh;
pub mod error;
pub mod ik;
pub mod ur_geometry;
pub mod urdf;

pub use builtin::{BuiltinRobot, load_builtin_robots};
pub use chain::{Chain, Joint, JointKind, JointLimits, JointVector, pose_error};
pub use dh::{DhConvention, DhJointKind, DhRow, DhTable};
pub use error::{JointError, ModelError};
pub use ik::{
    AnalyticSolver, IkError, IkMode, IkOutcome, IkRequest, IkSolution, InverseKinematicsSolver,
    NumericalSolver, PseudoInverse, SolutionSet, SolverKind, Tolerance, Unreachable,
    UnreachableReason, solve,
};
