//! DeepGoal pipeline library: every stage of the pipeline (docs/design.md#2-the-pipeline) as
//! plain functions over plain data. The GUI and the CLI (crate `deepgoal-app`) call into it;
//! it never calls back.
//!
//! The stages, in pipeline order, with what each takes and gives:
//!
//! | module | takes | gives |
//! |---|---|---|
//! | [`geometry`] | poses, calibration | projection to and from the image, the ground, the laser's rays; polylines |
//! | [`map`] | an OSM extract or a generated layout ([`map::MapSpec`]) | a [`map::RoadMap`]: road graph, junctions, routes |
//! | [`driver`] | a road map and a route | lane paths and the control law a simulated human drives by |
//! | [`drive`] | a drive folder, a KITTI raw folder or a zip | a validated [`drive::Drive`]; [`drive::DriveWriter`] writes one |
//! | [`sim`] | a road map and a scenario | simulated drive folders (camera, laser, poses, GPS, route) |
//! | [`route`] | a drive and its planned route | the DTW alignment, heading-up route images, fake routes at junctions |
//! | [`label`] | a drive's future poses and laser | intention / obstacle / unknown labels; branch labels at junctions |
//! | [`dataset`] | drives | frame classes, k-frame samples, split; [`dataset::DatasetWriter`] writes a dataset folder |
//! | [`net`] | weights and a camera frame with its route image | the intention probability (the portable engine; `train`: tch) |
//! | [`motion`] | an intention mask and a laser scan | the navigation score map, candidate curves and the chosen curve |
//! | [`eval`] | predictions against demonstrations | intention and motion metrics, branch-following, the report |
//! | [`pipeline`] | a drive, its map and the models | one frame of all the above as the GUI shows it, cached across frames |
//! | [`recipe`] | a training recipe (TOML) | every stage above in a run folder, resumable (`train`: the training too) |
//!
//! Support: [`fsio`] (atomic writes), [`progress`] (how long stages report progress),
//! [`parallel`] (items on every core, or one after another in the web build).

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
pub mod pipeline;
pub mod progress;
pub mod recipe;
pub mod route;
pub mod sim;
