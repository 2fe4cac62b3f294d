//! Weight files: f32 safetensors whose metadata carries the model kind and its `NetConfig`, the
//! one format the trainer writes and every engine reads (docs/design.md#5-the-network). f16 and bf16 files are
//! read too (widened to f32): the web demo ships its weights as f16 to halve the download.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::SafeTensors;
use safetensors::tensor::{Dtype, TensorView};

use super::{ModelKind, NetConfig, NetError};

/// Metadata key of the model kind.
pub const KIND_KEY: &str = "deepgoal.model";
/// Metadata key of the network configuration (TOML text).
pub const CONFIG_KEY: &str = "deepgoal.net_config";

/// One named tensor: shape and f32 values.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    /// Parameter name, e.g. `g.enc.0.weight`.
    pub name: String,
    /// Dimensions.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub values: Vec<f32>,
}

/// How a weight file stores its tensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoredDtype {
    /// 32-bit floats: what the trainer writes and the shipped weights are.
    F32,
    /// 16-bit floats: half the size; values rounded (relative error ≤ 2⁻¹¹).
    F16,
}

/// The contents of a weight file, validated: known kind, valid config, f32 tensors.
#[derive(Debug, Clone)]
pub struct Weights {
    /// Where the weights came from (a path, or a name for embedded bytes), for errors.
    pub origin: String,
    /// The network the tensors belong to.
    pub kind: ModelKind,
    /// Its configuration.
    pub config: NetConfig,
    /// Every other metadata entry (training command, dataset seed, commit…).
    pub extra: BTreeMap<String, String>,
    tensors: HashMap<String, NamedTensor>,
}

impl Weights {
    /// Weights from tensors (what the trainer exports).
    pub fn new(kind: ModelKind, config: NetConfig, tensors: Vec<NamedTensor>, extra: BTreeMap<String, String>) -> Self {
        let tensors = tensors.into_iter().map(|t| (t.name.clone(), t)).collect();
        Self { origin: "memory".into(), kind, config, extra, tensors }
    }

    /// Random weights of `kind` at `config` (N(0, 0.02), as the trainer's init): benchmarks and
    /// tests of the portable engine without a trained file.
    #[allow(clippy::expect_used, reason = "a valid normal")]
    pub fn random(kind: ModelKind, config: &NetConfig, seed: u64) -> Self {
        use rand::SeedableRng;
        use rand_distr::Distribution;
        let shapes = match kind {
            ModelKind::E2e => super::e2e::parameter_shapes(config),
            _ => super::generator::parameter_shapes(kind, config),
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let normal = rand_distr::Normal::new(0.0f32, 0.02).expect("a valid normal");
        let tensors = shapes
            .into_iter()
            .map(|(name, shape)| {
                let values = (0..shape.iter().product::<usize>()).map(|_| normal.sample(&mut rng)).collect();
                NamedTensor { name, shape, values }
            })
            .collect();
        Self::new(kind, config.clone(), tensors, BTreeMap::new())
    }

    /// Reads a weight file.
    pub fn read(path: &Path) -> Result<Self, NetError> {
        let bytes = std::fs::read(path)
            .map_err(|e| NetError::Weights { origin: path.display().to_string(), message: e.to_string() })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Parses the bytes of a weight file; `origin` names it in errors.
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Self, NetError> {
        let fail = |message: String| NetError::Weights { origin: origin.to_string(), message };
        let file = SafeTensors::deserialize(bytes).map_err(|e| fail(format!("not a safetensors file ({e})")))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| fail(e.to_string()))?;
        let mut meta: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        let kind_name = meta.remove(KIND_KEY).ok_or_else(|| fail(format!("no '{KIND_KEY}' in the metadata")))?;
        let kind: ModelKind = kind_name.parse().map_err(|e: NetError| fail(e.to_string()))?;
        let config_text = meta.remove(CONFIG_KEY).ok_or_else(|| fail(format!("no '{CONFIG_KEY}' in the metadata")))?;
        let config = NetConfig::from_toml(&config_text).map_err(|e| fail(e.to_string()))?;
        let mut tensors = HashMap::new();
        for (name, view) in file.tensors() {
            let data = view.data();
            let values = match view.dtype() {
                Dtype::F32 => data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect(),
                Dtype::F16 => data.chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
                Dtype::BF16 => data.chunks_exact(2).map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
                other => return Err(fail(format!("tensor {name} is {other:?}, expected F32 (or F16/BF16)"))),
            };
            tensors.insert(name.clone(), NamedTensor { name, shape: view.shape().to_vec(), values });
        }
        Ok(Self { origin: origin.to_string(), kind, config, extra: meta, tensors })
    }

    /// The serialized file (f32 tensors).
    pub fn to_bytes(&self) -> Result<Vec<u8>, NetError> {
        self.to_bytes_as(StoredDtype::F32)
    }

    /// The serialized file with its tensors stored as `dtype` (f16 rounds every value to the
    /// nearest half-precision number: half the size, for downloads).
    pub fn to_bytes_as(&self, dtype: StoredDtype) -> Result<Vec<u8>, NetError> {
        let fail = |message: String| NetError::Weights { origin: self.origin.clone(), message };
        let mut meta: HashMap<String, String> = self.extra.clone().into_iter().collect();
        meta.insert(KIND_KEY.into(), self.kind.name().into());
        meta.insert(CONFIG_KEY.into(), self.config.to_toml());
        let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = self
            .sorted()
            .into_iter()
            .map(|t| {
                let data = match dtype {
                    StoredDtype::F32 => t.values.iter().flat_map(|v| v.to_le_bytes()).collect(),
                    StoredDtype::F16 => t.values.iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()).collect(),
                };
                (t.name.clone(), data, t.shape.clone())
            })
            .collect();
        let stored = match dtype {
            StoredDtype::F32 => Dtype::F32,
            StoredDtype::F16 => Dtype::F16,
        };
        let views = bytes
            .iter()
            .map(|(name, data, shape)| {
                TensorView::new(stored, shape.clone(), data).map(|v| (name.clone(), v)).map_err(|e| fail(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        safetensors::serialize(views, Some(meta)).map_err(|e| fail(e.to_string()))
    }

    /// Writes the file atomically (a crash leaves the old file or none, never half of one).
    pub fn write(&self, path: &Path) -> Result<(), NetError> {
        let bytes = self.to_bytes()?;
        crate::fsio::write_atomic(path, &bytes)
            .map_err(|e| NetError::Weights { origin: path.display().to_string(), message: e.to_string() })
    }

    /// The tensors, sorted by name.
    pub fn sorted(&self) -> Vec<&NamedTensor> {
        let mut all: Vec<&NamedTensor> = self.tensors.values().collect();
        all.sort_by(|a, b| a.name.cmp(&b.name));
        all
    }

    /// Parameter count.
    pub fn parameter_count(&self) -> usize {
        self.tensors.values().map(|t| t.values.len()).sum()
    }

    /// The values of tensor `name`, which must have shape `shape`.
    pub fn get(&self, name: &str, shape: &[usize]) -> Result<&[f32], NetError> {
        let tensor = self.tensors.get(name).ok_or_else(|| NetError::Weights {
            origin: self.origin.clone(),
            message: format!("no tensor '{name}' (a {} network expects it)", self.kind),
        })?;
        if tensor.shape != shape {
            return Err(NetError::Weights {
                origin: self.origin.clone(),
                message: format!("tensor '{name}' has shape {:?}, the config needs {shape:?}", tensor.shape),
            });
        }
        Ok(&tensor.values)
    }

    /// Whether the file holds a tensor named `name`.
    pub fn has(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }

    /// Fails unless the file holds a network of one of `kinds`.
    pub fn expect_kind(&self, kinds: &[ModelKind]) -> Result<(), NetError> {
        if kinds.contains(&self.kind) {
            return Ok(());
        }
        let wanted: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
        Err(NetError::Weights {
            origin: self.origin.clone(),
            message: format!("holds a {} network, expected {}", self.kind, wanted.join(" or ")),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Weights {
        let tensors = vec![
            NamedTensor { name: "b".into(), shape: vec![2], values: vec![1.5, -2.0] },
            NamedTensor { name: "a".into(), shape: vec![1, 3], values: vec![0.0, 1.0, 2.0] },
        ];
        let extra = BTreeMap::from([("deepgoal.command".to_string(), "train".to_string())]);
        Weights::new(ModelKind::Basic, NetConfig::demo(), tensors, extra)
    }

    #[test]
    fn weights_round_trip_with_their_config_and_metadata() {
        let bytes = sample().to_bytes().unwrap();
        let back = Weights::from_bytes(&bytes, "t").unwrap();
        assert_eq!(back.kind, ModelKind::Basic);
        assert_eq!(back.config, NetConfig::demo());
        assert_eq!(back.extra["deepgoal.command"], "train");
        assert_eq!(back.get("a", &[1, 3]).unwrap(), [0.0, 1.0, 2.0]);
        assert_eq!(back.parameter_count(), 5);
    }

    #[test]
    fn wrong_shapes_missing_tensors_and_bad_files_name_the_problem() {
        let back = Weights::from_bytes(&sample().to_bytes().unwrap(), "w.safetensors").unwrap();
        let err = back.get("a", &[3]).unwrap_err().to_string();
        assert!(err.contains("w.safetensors") && err.contains("shape [1, 3]"), "{err}");
        assert!(back.get("zzz", &[1]).unwrap_err().to_string().contains("no tensor 'zzz'"));
        assert!(back.expect_kind(&[ModelKind::E2e]).unwrap_err().to_string().contains("holds a basic network"));
        let err = Weights::from_bytes(b"not weights", "x.safetensors").unwrap_err().to_string();
        assert!(err.contains("x.safetensors") && err.contains("not a safetensors file"), "{err}");
    }

    #[test]
    fn a_file_without_the_config_is_rejected() {
        let view = TensorView::new(Dtype::F32, vec![1], &[0, 0, 0, 0]).unwrap();
        let meta = HashMap::from([(KIND_KEY.to_string(), "basic".to_string())]);
        let bytes = safetensors::serialize([("a", view)], Some(meta)).unwrap();
        assert!(Weights::from_bytes(&bytes, "f").unwrap_err().to_string().contains(CONFIG_KEY));
    }

    #[test]
    fn f16_files_round_trip_to_within_half_precision_and_are_half_the_size() {
        let w = sample();
        let f32_bytes = w.to_bytes().unwrap();
        let f16_bytes = w.to_bytes_as(StoredDtype::F16).unwrap();
        let back = Weights::from_bytes(&f16_bytes, "h").unwrap();
        assert_eq!(back.config, NetConfig::demo());
        assert_eq!(back.get("b", &[2]).unwrap(), [1.5, -2.0], "exact in f16");
        let big = Weights::random(ModelKind::Basic, &NetConfig::demo(), 3);
        let (full, halved) = (big.to_bytes().unwrap(), big.to_bytes_as(StoredDtype::F16).unwrap());
        assert!(halved.len() * 10 < full.len() * 6, "{} vs {} bytes", halved.len(), full.len());
        let back = Weights::from_bytes(&halved, "h").unwrap();
        for (a, b) in big.sorted().iter().zip(back.sorted()) {
            for (x, y) in a.values.iter().zip(&b.values) {
                assert!((x - y).abs() <= x.abs() / 1024.0 + 1e-7, "{}: {x} vs {y}", a.name);
            }
        }
        assert!(f32_bytes.len() > f16_bytes.len());
    }

    #[test]
    fn a_tensor_of_another_dtype_or_a_truncated_file_is_rejected_by_name() {
        let view = TensorView::new(Dtype::I32, vec![1], &[0, 0, 0, 0]).unwrap();
        let meta = HashMap::from([
            (KIND_KEY.to_string(), "basic".to_string()),
            (CONFIG_KEY.to_string(), NetConfig::demo().to_toml()),
        ]);
        let bytes = safetensors::serialize([("g.enc.0.weight", view)], Some(meta)).unwrap();
        let err = Weights::from_bytes(&bytes, "int.safetensors").unwrap_err().to_string();
        assert!(err.contains("int.safetensors") && err.contains("g.enc.0.weight is I32"), "{err}");
        let full = sample().to_bytes().unwrap();
        for cut in [full.len() - 1, full.len() / 2, 9, 3] {
            let err = Weights::from_bytes(&full[..cut], "cut.safetensors").unwrap_err().to_string();
            assert!(err.contains("cut.safetensors") && err.contains("not a safetensors file"), "cut at {cut}: {err}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]
        #[test]
        fn damaged_weight_files_never_panic(
            flips in proptest::collection::vec((0usize..4096, proptest::prelude::any::<u8>()), 0..6),
            cut in 0usize..4096,
            noise in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..256),
        ) {
            let mut bytes = sample().to_bytes().unwrap();
            for (at, value) in flips {
                let at = at % bytes.len();
                bytes[at] = value;
            }
            bytes.truncate(bytes.len() - cut % bytes.len());
            let _ = Weights::from_bytes(&bytes, "fuzz.safetensors");
            let _ = Weights::from_bytes(&noise, "noise.safetensors");
        }
    }
}
