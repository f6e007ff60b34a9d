//! graspd: a grasp-planning service for robot cells. Inverse kinematics, 6-DoF parallel-jaw
//! grasp planning from point clouds, and policy serving, over gRPC (`graspd.v1`).
//!
//! This crate is the service: configuration, the gRPC layer (`rpc`: parse → domain → wire,
//! every error mapped in `rpc::status`), the learned models (`learned`, the only module that
//! touches libtorch), inspection (`inspect`, rerun, an observer of the pipeline), the low-latency
//! CPU request, transport security (`tls`: TLS and mutual TLS; `auth`: bearer tokens), and
//! serving. The domain lives in its own crates, which know nothing of gRPC:
//! `graspd-pipeline` (one PlanGrasps call and the robots registry) over `graspd-perception`,
//! `graspd-grasp` and `graspd-kinematics`.

pub mod auth;
pub mod config;
pub mod cpu_latency;
pub mod heap;
pub mod inspect;
pub mod learned;
pub mod limits;
pub mod rpc;
pub mod server;
pub mod tls;
