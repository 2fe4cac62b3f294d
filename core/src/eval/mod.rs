//! Evaluation (paper §Experiments, DESIGN.md §7). So far: multi-modality at junctions, the
//! branch-following share (`../shared/notes/feasibility.md`), and the intention metrics (IoU,
//! cover_rate, Δyaw).

pub mod branches;
pub mod intention;
