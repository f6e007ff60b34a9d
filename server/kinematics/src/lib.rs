//! Serial-chain kinematics: robot models from URDF or DH tables, forward kinematics, geometric
//! Jacobians, and inverse kinematics (analytic for the UR family, numerical for any chain).
