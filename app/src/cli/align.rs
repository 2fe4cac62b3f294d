//! `deepgoal align` (being written).

use clap::Args;

/// Arguments of `deepgoal align`.
#[derive(Debug, Args)]
pub struct AlignArgs {}

/// Runs `deepgoal align`.
pub fn run(_args: &AlignArgs) -> anyhow::Result<()> {
    anyhow::bail!("deepgoal align is not written yet")
}
