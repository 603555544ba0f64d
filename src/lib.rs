//! graspd: fast grasp planning for unknown objects.
pub mod cloud;
