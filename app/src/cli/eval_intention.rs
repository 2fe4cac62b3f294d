//! `deepgoal eval-intention`: the paper's intention metrics (IoU, cover_rate, Δyaw;
//! docs/design.md#7-evaluation) of generator weights on a prepared dataset's test samples,
//! overall and per class (straight, turning), at camera resolution
//! (`core::eval::intention::score_dataset`).

use std::path::PathBuf;

use clap::Args;
use deepgoal_core::dataset::{FrameClass, Split};
use deepgoal_core::eval::intention::{IntentionScores, mean, score_dataset};
use deepgoal_core::net::data::{Subset, TrainingSet};
use deepgoal_core::net::{Generator, Weights};

/// Arguments of `deepgoal eval-intention`.
#[derive(Debug, Args)]
pub struct EvalIntentionArgs {
    /// The prepared dataset (its test split is scored).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Generator weight files to compare (basic, lstm, pix2pix).
    #[arg(long, num_args = 1.., required = true)]
    pub weights: Vec<PathBuf>,
    /// Score at most this many test samples (evenly spread).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Run the generator with dropout on, as in training (the paper's setting), seeded.
    #[arg(long)]
    pub dropout: bool,
}

/// Runs `deepgoal eval-intention`.
pub fn run(args: &EvalIntentionArgs) -> anyhow::Result<()> {
    println!("model, class, samples, IoU, cover_rate, delta_yaw_deg");
    for path in &args.weights {
        let generator = Generator::from_weights(&Weights::read(path)?)?;
        let (kind, config) = (generator.kind(), generator.config().clone());
        let data =
            TrainingSet::load(&args.dataset, &config, Split::Test, Subset::limit(args.limit), kind.is_sequential())?;
        let scored = score_dataset(&generator, &data, args.dropout, &super::Bars::default())?;
        for (name, class) in
            [("all", None), ("straight", Some(FrameClass::Straight)), ("turning", Some(FrameClass::Turning))]
        {
            let picked: Vec<IntentionScores> =
                scored.iter().filter(|(c, _)| class.is_none_or(|k| *c == k)).map(|(_, s)| *s).collect();
            let (iou, cover, dyaw) = mean(&picked);
            println!(
                "{} ({kind}), {name}, {}, {:.2} %, {:.1} %, {dyaw:.2}",
                path.display(),
                picked.len(),
                100.0 * iou,
                100.0 * cover
            );
        }
    }
    Ok(())
}
