//! `deepgoal eval-intention`: the paper's intention metrics (IoU, cover_rate, Δyaw; DESIGN.md
//! §7) of generator weights on a prepared dataset's test samples, overall and per class
//! (straight, turning), at camera resolution.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepgoal_core::dataset::{FrameClass, Split, layout};
use deepgoal_core::eval::intention::{IntentionScores, mean, score};
use deepgoal_core::label::{Class, LabelMap};
use deepgoal_core::net::data::{Subset, TrainingSet};
use deepgoal_core::net::input::intention_mask;
use deepgoal_core::net::{Generator, Weights};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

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
        let scored: Vec<(FrameClass, IntentionScores)> = data
            .samples
            .par_iter()
            .map(|s| -> anyhow::Result<_> {
                let frames = if kind.is_sequential() { &s.frames[..] } else { &s.frames[s.frames.len() - 1..] };
                let inputs: Vec<_> =
                    frames.iter().map(|&f| data.frame(s, f).generator_input(kind, data.height, data.width)).collect();
                let mut rng = ChaCha8Rng::seed_from_u64((s.drive as u64) << 32 | s.frame as u64);
                let probability = generator.predict(&inputs, args.dropout.then_some(&mut rng));
                let label_path = args.dataset.join(layout::label(s.drive, s.frame));
                let ids = image::open(&label_path).with_context(|| format!("reading {}", label_path.display()))?;
                let label = LabelMap::from_ids(ids.to_luma8()).with_context(|| label_path.display().to_string())?;
                let demonstrated = label.mask(Class::Intention);
                let predicted = intention_mask(&probability, demonstrated.width(), demonstrated.height());
                Ok((s.class, score(&predicted, &demonstrated)))
            })
            .collect::<anyhow::Result<_>>()?;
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
