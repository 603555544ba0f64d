//! graspd: fast grasp planning for unknown objects (Lei & Wisse, IROS 2014).
//!
//! - [`planner`]: the algorithm, pure and synchronous.
//! - [`cloud`]: point clouds and their file formats.
//! - [`sim`]: synthetic tabletop scenes seen by a depth camera.
pub mod cli;
pub mod cloud;
pub mod demo;
pub mod load;
pub mod planner;
pub mod robot;
pub mod service;
pub mod sim;
pub mod svg;
pub mod ur;
