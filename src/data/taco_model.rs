//! A trained TACO model on disk: `manifest.json` (method, sub-task names, shapes, training
//! settings) next to `policies.safetensors` (one sub-policy per sub-task, tensors named
//! `subtasks.K.{action,stop}.layers.I.{weight,bias}`, K indexing `subtasks` in the manifest)
//! and, for CTC-BC, `aligner.safetensors`. Files are written temp + rename.

use crate::experiments::taco::{Fitted, Method};
use lfdpipe_algo::nn::Nonlinearity;
use lfdpipe_algo::nn::{load_policies, to_safetensors, PolicySet};
use lfdpipe_algo::nn::{ActionSpace, SubPolicy, SubPolicyConfig};
use lfdpipe_pipeline::StageError;
use lfdpipe_pipeline::StageResultExt;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const MANIFEST: &str = "manifest.json";
pub const POLICIES: &str = "policies.safetensors";
pub const ALIGNER: &str = "aligner.safetensors";

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub format: String,
    pub method: String,
    pub subtasks: Vec<String>,
    pub state_names: Vec<String>,
    pub action_names: Vec<String>,
    pub action_hidden: Vec<usize>,
    pub stop_hidden: Vec<usize>,
    pub nonlinearity: String,
    /// σ of the Gaussian action model.
    pub action_scale: f64,
    pub episodes: usize,
    pub epochs: usize,
    pub batch: usize,
    pub learning_rate: f64,
    pub stop_dropout: f64,
    pub seed: u64,
    /// CTC-BC's aligner: "mlp" or "bigru", its hidden size, and its epochs.
    pub aligner: Option<(String, usize, usize)>,
    pub train_seconds: f64,
    pub final_nll: f64,
    /// How the taco stage read its segments.parquet off the alignment: "filtered" or "viterbi"
    /// (`lfdpipe predict` decodes new demonstrations the same way). Models written before
    /// the field existed used the default, "filtered".
    #[serde(default = "filtered")]
    pub decode: String,
}

fn filtered() -> String {
    "filtered".into()
}

pub const FORMAT: &str = "lfdpipe.taco/1";

pub fn nonlinearity(name: &str) -> Result<Nonlinearity, String> {
    match name {
        "relu" => Ok(Nonlinearity::Relu),
        "tanh" => Ok(Nonlinearity::Tanh),
        other => Err(format!("nonlinearity `{other}`: use \"relu\" or \"tanh\"")),
    }
}

impl Manifest {
    pub fn policy_config(&self) -> Result<SubPolicyConfig, String> {
        Ok(SubPolicyConfig {
            state_dim: self.state_names.len(),
            action: ActionSpace::Continuous {
                dim: self.action_names.len(),
                scale: self.action_scale,
            },
            action_hidden: self.action_hidden.clone(),
            stop_hidden: self.stop_hidden.clone(),
            nonlinearity: nonlinearity(&self.nonlinearity)?,
            stop_dropout: 0.0,
        })
    }
}

/// Write the manifest and the weights into `dir` (which exists).
pub fn write(
    dir: &Path,
    manifest: &Manifest,
    policies: &[SubPolicy],
    aligner: Option<Vec<u8>>,
) -> Result<(), StageError> {
    use burn::module::Module;
    let set = PolicySet {
        subtasks: policies.iter().map(|p| p.valid()).collect(),
    };
    let meta = vec![
        ("lfdpipe.format".to_string(), FORMAT.to_string()),
        ("lfdpipe.method".to_string(), manifest.method.clone()),
        (
            "lfdpipe.subtasks".to_string(),
            serde_json::to_string(&manifest.subtasks).unwrap_or_default(),
        ),
    ];
    let bytes = to_safetensors(&set, &meta).stage_err()?;
    let path = dir.join(POLICIES);
    lfdpipe_fsx::write_atomic(&path, &bytes).in_file(&path)?;
    if let Some(bytes) = aligner {
        let path = dir.join(ALIGNER);
        lfdpipe_fsx::write_atomic(&path, &bytes).in_file(&path)?;
    }
    let json = serde_json::to_vec_pretty(manifest).stage_err()?;
    let path = dir.join(MANIFEST);
    lfdpipe_fsx::write_atomic(&path, &json).in_file(&path)
}

/// Read a model directory: the manifest and its sub-policies.
pub fn read(dir: &Path) -> Result<(Manifest, Vec<SubPolicy>), StageError> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read(&path).map_err(|e| {
        format!(
            "{}: {e}; the dep must be a `taco` stage's out directory",
            path.display()
        )
    })?;
    let manifest: Manifest = serde_json::from_slice(&text).map_err(|e| {
        StageError::caused_by(e)
            .context("not a TACO model manifest")
            .with_file(&path)
    })?;
    if manifest.format != FORMAT {
        return Err(format!("{}: format `{}`, expected `{FORMAT}`", path.display(), manifest.format).into());
    }
    let weights = dir.join(POLICIES);
    let bytes = std::fs::read(&weights).in_file(&weights)?;
    let policies = load_policies(bytes, &manifest.policy_config()?, manifest.subtasks.len()).in_file(&weights)?;
    Ok((manifest, policies))
}

/// A model directory read back as the trained method (sub-policies, and CTC-BC's aligner). A
/// directory that is not a TACO model, or whose files do not read, is a refusal: the dep or
/// MODEL_DIR names the wrong directory.
pub fn read_fitted(dir: &Path) -> Result<(Manifest, Fitted), StageError> {
    let (manifest, policies) = read(dir).map_err(StageError::refusal)?;
    let method = Method::parse(&manifest.method)
        .map_err(|e| StageError::new(format!("{}: {e}", dir.join(MANIFEST).display())).refusal())?;
    let fitted = Fitted {
        method,
        policies,
        aligner: read_aligner(dir, &manifest).map_err(StageError::refusal)?,
        state_dim: manifest.state_names.len(),
        epoch_nll: Vec::new(),
    };
    Ok((manifest, fitted))
}

/// CTC-BC's aligner, when the model has one.
pub fn read_aligner(dir: &Path, manifest: &Manifest) -> Result<Option<lfdpipe_algo::taco::Ctc>, StageError> {
    use lfdpipe_algo::nn::{Encoder, SequenceClassifierConfig};
    let Some((kind, hidden, _)) = &manifest.aligner else {
        return Ok(None);
    };
    let encoder = match kind.as_str() {
        "mlp" => Encoder::Mlp {
            hidden: vec![*hidden],
            nonlinearity: nonlinearity(&manifest.nonlinearity)?,
        },
        "bigru" => Encoder::BiGru { hidden: *hidden },
        other => return Err(format!("{}: unknown aligner `{other}`", dir.join(MANIFEST).display()).into()),
    };
    let aligner = SequenceClassifierConfig {
        input: manifest.state_names.len() + manifest.action_names.len(),
        classes: manifest.subtasks.len().max(2),
        encoder,
    };
    // Initial weights (overwritten below) take their turn on the one random stream.
    let device = lfdpipe_algo::nn::cpu();
    let mut net = lfdpipe_algo::nn::seeded(&device, 0, || aligner.init(&device)).stage_err()?;
    let path = dir.join(ALIGNER);
    let bytes = std::fs::read(&path).in_file(&path)?;
    lfdpipe_algo::nn::load_safetensors(&mut net, bytes).in_file(&path)?;
    Ok(Some(lfdpipe_algo::taco::Ctc {
        net,
        state_dim: manifest.state_names.len(),
        epoch_nll: Vec::new(),
    }))
}
