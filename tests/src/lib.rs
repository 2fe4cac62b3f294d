//! Workspace-level end-to-end tests live in `tests/`; this library holds what they share with
//! the helper binaries in `src/bin/`.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

pub mod faults;
