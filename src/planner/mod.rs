//! The Lei–Wisse planner.
pub mod config;
pub mod geom;
pub mod isolate;
