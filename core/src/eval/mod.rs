//! Evaluation (paper §Experiments, DESIGN.md §7). So far: multi-modality at junctions, the
//! branch-following share (`../shared/notes/feasibility.md`).

pub mod branches;
