//! `deepgoal prepare` (being written).

use clap::Args;

/// Arguments of `deepgoal prepare`.
#[derive(Debug, Args)]
pub struct PrepareArgs {}

/// Runs `deepgoal prepare`.
pub fn run(_args: &PrepareArgs) -> anyhow::Result<()> {
    anyhow::bail!("deepgoal prepare is not written yet")
}
