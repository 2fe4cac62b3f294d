//! `deepgoal train` end to end on a tiny config (feature `train`): simulate → prepare → train
//! every model for two batches, resume, repeat, fine-tune lstm from basic, predict.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use std::path::{Path, PathBuf};

use common::{fails, ok, simulate_two_drives};

use deepgoal_core::net::{ModelKind, Weights};

const TINY: &str = "input_height = 64\ninput_width = 128\nbase_width = 4\nmax_width = 16\ndepth = 6\n\
dropout = 0.5\nencoder_dropout_from = 4\ndecoder_dropout_blocks = 3\nlstm_hidden = 16\nlstm_kernel = 5\nframes = 4\n";

struct Fixture {
    _tmp: tempfile::TempDir,
    root: PathBuf,
}

impl Fixture {
    fn new() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().to_path_buf();
        let drives = root.join("drives");
        let s = |p: &Path| p.to_str().unwrap().to_string();
        simulate_two_drives(&root);
        ok(&[
            "prepare",
            "--drives",
            &s(&drives),
            "--map",
            "builtin:grid",
            "--out",
            &s(&root.join("ds")),
            "--test-drives",
            "drive_01",
            "--input-size",
            "64,128",
        ]);
        std::fs::write(root.join("tiny.toml"), TINY).unwrap();
        Self { _tmp: tmp, root }
    }

    fn path(&self, name: &str) -> String {
        self.root.join(name).to_str().unwrap().to_string()
    }

    fn train(&self, model: &str, out: &str, extra: &[&str]) -> String {
        let (ds, config, out) = (self.path("ds"), self.path("tiny.toml"), self.path(out));
        let mut args = vec!["train", "--model", model, "--dataset", &ds, "--config", &config, "--out", &out];
        args.extend_from_slice(&["--batch-size", "2", "--max-batches", "2", "--threads", "1"]);
        args.extend_from_slice(extra);
        ok(&args)
    }
}

fn weights(dir: &str) -> Weights {
    Weights::read(&Path::new(dir).join("weights.safetensors")).unwrap()
}

fn same_tensors(a: &Weights, b: &Weights) -> bool {
    let (a, b) = (a.sorted(), b.sorted());
    a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| x.name == y.name && x.values == y.values)
}

#[test]
fn every_model_trains_resumes_repeats_and_predicts() {
    let fx = Fixture::new();
    let log = fx.train("basic", "a", &["--epochs", "1"]);
    assert!(log.contains("epoch 1:"), "{log}");
    for file in
        ["weights.safetensors", "checkpoint.safetensors", "steps.csv", "log.csv", "losses.png", "samples/epoch_001.png"]
    {
        assert!(fx.root.join("a").join(file).exists(), "{file} written");
    }
    let first = weights(&fx.path("a"));
    assert_eq!((first.kind, first.config.base_width), (ModelKind::Basic, 4));

    // Resume for a second epoch = training two epochs in one go, bit for bit.
    let log = ok(&["train", "--resume", "--epochs", "2", "--dataset", &fx.path("ds"), "--out", &fx.path("a")]);
    assert!(log.contains("resuming") && log.contains("epoch 2:"), "{log}");
    fx.train("basic", "b", &["--epochs", "2"]);
    let (resumed, straight) = (weights(&fx.path("a")), weights(&fx.path("b")));
    assert!(!same_tensors(&first, &resumed), "the second epoch changed the weights");
    assert!(same_tensors(&resumed, &straight), "resume reproduces an uninterrupted run");
    let steps = std::fs::read_to_string(fx.root.join("a/steps.csv")).unwrap();
    assert_eq!(steps.lines().count(), 1 + 4, "two batches per epoch, two epochs");

    // A run on part of the dataset resumes on the same part: --limit lives in the checkpoint.
    let samples =
        |log: &str| log.split(" training samples").next().and_then(|s| s.rsplit(' ').next()).map(String::from);
    let first_log = fx.train("basic", "part", &["--epochs", "1", "--limit", "10"]);
    let log = ok(&["train", "--resume", "--epochs", "2", "--dataset", &fx.path("ds"), "--out", &fx.path("part")]);
    assert_eq!(samples(&log), samples(&first_log), "{first_log}\n{log}");
    assert!(samples(&log).and_then(|n| n.parse::<usize>().ok()).is_some_and(|n| n <= 10), "{log}");
    fx.train("basic", "part_straight", &["--epochs", "2", "--limit", "10"]);
    assert!(same_tensors(&weights(&fx.path("part")), &weights(&fx.path("part_straight"))), "resume keeps --limit");

    // cgan_lstm from the basic checkpoint: the encoder stays frozen, the rest moves.
    let init = fx.path("a/checkpoint.safetensors");
    fx.train("lstm", "lstm", &["--epochs", "1", "--init", &init]);
    let lstm = weights(&fx.path("lstm"));
    let get = |w: &Weights, name: &str| w.sorted().into_iter().find(|t| t.name == name).unwrap().values.clone();
    assert_eq!(get(&lstm, "g.enc.0.weight"), get(&resumed, "g.enc.0.weight"), "encoder frozen");
    assert_ne!(get(&lstm, "g.dec.0.weight"), get(&resumed, "g.dec.0.weight"), "decoder trained");
    assert!(lstm.has("g.lstm.weight"));

    // Mirrored batches: same seed and data, other weights.
    fx.train("basic", "mirrored", &["--epochs", "1", "--mirror"]);
    assert!(!same_tensors(&first, &weights(&fx.path("mirrored"))), "--mirror changes what is learned");
    // The lstm continued on another basic's encoder (--encoder), which stays frozen in turn.
    let (other, init) = (weights(&fx.path("mirrored")), fx.path("lstm/checkpoint.safetensors"));
    let encoder = fx.path("mirrored/weights.safetensors");
    fx.train("lstm", "lstm_on", &["--epochs", "1", "--init", &init, "--encoder", &encoder]);
    let moved = weights(&fx.path("lstm_on"));
    let encoder_of = |w: &Weights| -> Vec<(String, Vec<f32>)> {
        let tensors = w.sorted().into_iter().filter(|t| t.name.starts_with("g.enc."));
        tensors.map(|t| (t.name.clone(), t.values.clone())).collect()
    };
    assert!(encoder_of(&moved) == encoder_of(&other), "encoder taken from --encoder");
    assert!(encoder_of(&moved) != encoder_of(&lstm), "not --init's");

    fx.train("pix2pix", "p2p", &["--epochs", "1"]);
    assert_eq!(weights(&fx.path("p2p")).kind, ModelKind::Pix2pix);
    fx.train("e2e", "e2e", &["--epochs", "1"]);

    // The portable engine runs what the trainer wrote.
    let drive = fx.path("drives/drive_00");
    ok(&["predict", "--drive", &drive, "--weights", &fx.path("lstm/weights.safetensors"), "--out", &fx.path("masks")]);
    assert_eq!(std::fs::read_dir(fx.root.join("masks")).unwrap().count(), 40, "a mask per frame");
    let mask = image::open(fx.root.join("masks/000039.png")).unwrap().to_luma8();
    assert!(mask.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255), "masks are binary");
    ok(&["predict", "--drive", &drive, "--weights", &fx.path("e2e/weights.safetensors"), "--out", &fx.path("cmd")]);
    let csv = std::fs::read_to_string(fx.root.join("cmd/commands.csv")).unwrap();
    assert_eq!(csv.lines().count(), 41, "a command per frame");
}

#[test]
fn training_refuses_bad_runs_with_the_reason() {
    let fx = Fixture::new();
    let err = fails(&["train", "--resume", "--dataset", &fx.path("ds"), "--out", &fx.path("none")]);
    assert!(err.contains("checkpoint"), "{err}");
    let err = fails(&[
        "train",
        "--model",
        "lstm",
        "--dataset",
        &fx.path("ds"),
        "--config",
        &fx.path("tiny.toml"),
        "--out",
        &fx.path("l"),
    ]);
    assert!(err.contains("--init"), "{err}");
    fx.train("basic", "a", &["--epochs", "1"]);
    let err = fails(&[
        "train",
        "--model",
        "basic",
        "--dataset",
        &fx.path("ds"),
        "--config",
        &fx.path("tiny.toml"),
        "--out",
        &fx.path("a"),
    ]);
    assert!(err.contains("--resume"), "{err}");
    let err = fails(&["train", "--model", "basic", "--dataset", &fx.path("drives"), "--out", &fx.path("x")]);
    assert!(err.contains("dataset.toml"), "{err}");
    let err = fails(&["train", "--model", "e2e", "--mirror", "--dataset", &fx.path("ds"), "--out", &fx.path("m")]);
    assert!(err.contains("mirror"), "{err}");
    let encoder = fx.path("a/weights.safetensors");
    let (ds, out) = (fx.path("ds"), fx.path("e"));
    let err = fails(&[
        "train",
        "--model",
        "basic",
        "--init",
        &encoder,
        "--encoder",
        &encoder,
        "--dataset",
        &ds,
        "--config",
        &fx.path("tiny.toml"),
        "--out",
        &out,
    ]);
    assert!(err.contains("cgan_lstm") && err.contains("weights.safetensors"), "{err}");
    assert!(!fx.root.join("e").exists(), "a refused run leaves no run folder");
    // The fixture's dataset has no branch samples, so no junction frame to train on.
    let err = fails(&["train", "--model", "basic", "--junctions", "--dataset", &fx.path("ds"), "--out", &fx.path("j")]);
    assert!(err.contains("--junctions") && err.contains("--branches") && err.contains("ds"), "{err}");
    assert!(!fx.root.join("j").exists(), "a refused run leaves no run folder");
    // A share of the junction frames too, and a share out of (0, 1] is refused by name.
    let with_share = |share: &str| {
        fails(&["train", "--model", "basic", "--junctions", share, "--dataset", &fx.path("ds"), "--out", &fx.path("j")])
    };
    let err = with_share("0.5");
    assert!(err.contains("--junctions") && err.contains("--branches"), "{err}");
    let err = with_share("1.5");
    assert!(err.contains("junction share 1.5"), "{err}");
    assert!(!fx.root.join("j").exists(), "a refused run leaves no run folder");
    // A resumed run keeps its settings: one given beside --resume is refused, not ignored.
    let err = fails(&["train", "--resume", "--lr", "0.1", "--dataset", &fx.path("ds"), "--out", &fx.path("a")]);
    assert!(err.contains("--resume") && err.contains("--lr"), "{err}");
}

#[test]
fn mirroring_flips_input_and_target_of_the_same_samples_and_only_along_the_width() {
    use deepgoal_core::net::torch::train::mirror_half;
    tch::manual_seed(3);
    // Every value distinct (arange), so any other reordering than a flip along x would show.
    let (b, t, c, h, w) = (16i64, 2, 6, 3, 5);
    let input = tch::Tensor::arange(b * t * c * h * w, (tch::Kind::Float, tch::Device::Cpu)).view([b, t, c, h, w]);
    let target = tch::Tensor::arange(b * t * h * w, (tch::Kind::Float, tch::Device::Cpu)).view([b, t, 1, h, w]);
    let (mi, mt) = mirror_half(&input, &target);
    let mut flipped = 0;
    for s in 0..b {
        let same = |a: &tch::Tensor, b: &tch::Tensor| a.equal(b);
        let (i, ti, m, tm) = (input.get(s), target.get(s), mi.get(s), mt.get(s));
        if same(&m, &i) {
            assert!(same(&tm, &ti), "sample {s}: input kept, so its target is kept");
        } else {
            assert!(same(&m, &i.flip([3])) && same(&tm, &ti.flip([3])), "sample {s}: both mirrored along x only");
            flipped += 1;
        }
    }
    assert!((3..=13).contains(&flipped), "about half of 16 mirrored, got {flipped}");
}

#[test]
fn training_killed_at_random_points_resumes_to_the_weights_of_an_uninterrupted_run() {
    // SIGKILL mid-run (mid-epoch or mid-checkpoint), resume from the last checkpoint,
    // and end bit-identical to a run never interrupted; one thread (--threads 1) so libtorch's
    // reductions run in one order.
    use rand::{Rng, SeedableRng};
    let fx = Fixture::new();
    let run = |out: &str| -> Vec<String> {
        let (ds, config, out) = (fx.path("ds"), fx.path("tiny.toml"), fx.path(out));
        ["train", "--model", "basic", "--dataset", &ds, "--config", &config, "--out", &out]
            .into_iter()
            .map(String::from)
            .chain(["--batch-size", "2", "--max-batches", "6", "--threads", "1", "--epochs", "4"].map(String::from))
            .collect()
    };
    let started = std::time::Instant::now();
    ok(&run("straight").iter().map(String::as_str).collect::<Vec<_>>());
    let wall_ms = started.elapsed().as_millis() as u64;
    let straight = weights(&fx.path("straight"));

    let checkpoint = fx.root.join("killed/checkpoint.safetensors");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let mut kills = 0;
    for attempt in 0..4 {
        let mut args = run("killed");
        if attempt > 0 && checkpoint.exists() {
            // Later attempts resume (the model and config come from the checkpoint).
            args = vec!["train".into(), "--resume".into(), "--dataset".into(), fx.path("ds"), "--out".into()];
            args.extend([fx.path("killed"), "--threads".into(), "1".into(), "--epochs".into(), "4".into()]);
        }
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_deepgoal"))
            .args(&args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Somewhere between 30 % and 95 % of an uninterrupted run's time: past loading, in an
        // epoch or writing its files.
        std::thread::sleep(std::time::Duration::from_millis(rng.random_range(wall_ms * 3 / 10..wall_ms * 95 / 100)));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
        if checkpoint.exists() {
            // Whatever the moment of the kill, the checkpoint on disk is a whole one.
            Weights::read(&checkpoint).unwrap_or_else(|e| panic!("attempt {attempt}: {e}"));
        }
    }
    let log = ok(&["train", "--resume", "--dataset", &fx.path("ds"), "--out", &fx.path("killed"), "--threads", "1"]);
    assert!(log.contains("resuming"), "{log}");
    assert!(kills >= 1, "no attempt was killed");
    let resumed = weights(&fx.path("killed"));
    assert!(same_tensors(&resumed, &straight), "resumed after {kills} kills ≠ the uninterrupted run");
}

/// A trainer keeps the memory libtorch frees for its next tensors: once
/// `keep_freed_memory` ran, a block larger than glibc's largest automatic mmap threshold
/// (32 MB) comes from the heap, not from a mapping of its own that the kernel zeroes again.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[test]
fn a_trainer_gives_large_blocks_no_mapping_of_their_own() {
    deepgoal_core::net::torch::keep_freed_memory();
    // SAFETY: mallinfo2 only reads malloc's statistics.
    let mapped = || unsafe { libc::mallinfo2() }.hblks;
    let before = mapped();
    let block = std::hint::black_box(vec![1u8; 40 << 20]);
    let during = mapped();
    drop(block);
    assert_eq!(during, before, "a 40 MB block was mapped on its own");
}
