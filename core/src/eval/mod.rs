//! Evaluation (paper §Experiments, DESIGN.md §7): multi-modality at junctions, the
//! branch-following share (`../shared/notes/feasibility.md`), the intention metrics (IoU,
//! cover_rate, Δyaw) and the motion metrics (accuracy per resolution and tolerance, local error
//! rate). `deepgoal eval` (app) composes them into the report.

pub mod branches;
pub mod intention;
pub mod motion;
