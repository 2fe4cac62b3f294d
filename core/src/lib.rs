//! DeepGoal pipeline library: every stage of the pipeline (docs/design.md#2-the-pipeline) as plain functions over plain data.
//! The GUI and the CLI (crate `deepgoal-app`) call into it; it never calls back.

pub mod dataset;
pub mod drive;
pub mod driver;
pub mod eval;
pub mod fsio;
pub mod geometry;
pub mod label;
pub mod map;
pub mod motion;
pub mod net;
pub mod parallel;
pub mod progress;
pub mod route;
pub mod sim;
