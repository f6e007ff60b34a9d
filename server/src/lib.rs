//! graspd: a grasp-planning service for robot cells. Inverse kinematics, 6-DoF parallel-jaw
//! grasp planning from point clouds, and policy serving, over gRPC (`graspd.v1`).
//!
//! Layering: `rpc` converts protobuf to domain types and calls the domain modules
//! (`graspd_kinematics`, `learned`); nothing in the domain knows of gRPC.

pub mod config;
pub mod cpu_latency;
pub mod inspect;
pub mod learned;
pub mod planning;
pub mod robots;
pub mod rpc;
pub mod server;
