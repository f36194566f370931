//! Fitting a behaviour-cloning regressor and the fitted [`Model`]: its standardiser and its
//! network or boosters, saved as a JSON header plus files (SafeTensors weights, or forust's
//! JSON per action element) and loaded back. Prediction has one path, [`Model::predict`],
//! which is deterministic: the same model and rows give the same bits.

use std::ops::ControlFlow;

use burn::module::Module;
use serde_json::{json, Value};

use super::lstm::LstmNet;
use super::standardize::Standardizer;
use crate::gbr::{Features, GbrParams, Regressor};
use crate::nn::dbsoc::stream::predict_sequences;
use crate::nn::dbsoc::train::{train_recurrent, Sequences};
use crate::nn::dbsoc::TrainConfig as BpttConfig;
use crate::nn::mlp::{Mlp, MlpConfig};
use crate::nn::store::{load_safetensors, to_safetensors};
use crate::nn::Nonlinearity;
use crate::{AlgoError, Result};

/// The regressor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// Gradient-boosted trees (forust), one ensemble per action element.
    Gbr,
    /// A multilayer perceptron on each frame's input row.
    Mlp,
    /// LSTM layers along each episode, trained with truncated BPTT.
    Lstm,
}

impl ModelKind {
    pub fn parse(name: &str) -> Result<ModelKind> {
        match name {
            "gbr" => Ok(ModelKind::Gbr),
            "mlp" => Ok(ModelKind::Mlp),
            "lstm" => Ok(ModelKind::Lstm),
            other => Err(AlgoError::config(format!(
                "param `model` must be \"gbr\", \"mlp\" or \"lstm\", got {other:?}"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Gbr => "gbr",
            ModelKind::Mlp => "mlp",
            ModelKind::Lstm => "lstm",
        }
    }
}

/// Every setting of a fit; the fields a model kind does not use are ignored.
#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    pub kind: ModelKind,
    /// The boosting settings (gbr).
    pub gbr: GbrParams,
    /// Hidden layer sizes (mlp: dense layers; lstm: LSTM layers).
    pub hidden: Vec<usize>,
    /// The MLP's nonlinearity.
    pub activation: Nonlinearity,
    pub epochs: usize,
    /// Rows per gradient step (mlp) or episodes side by side (lstm).
    pub batch_size: usize,
    /// Adam's learning rate (mlp, lstm).
    pub learning_rate: f64,
    /// Decoupled weight decay; > 0 trains with AdamW (mlp, lstm).
    pub weight_decay: f64,
    /// Steps per chunk of truncated BPTT (lstm).
    pub bptt: usize,
    /// Seeds the initial weights and the shuffles (mlp, lstm).
    pub seed: u64,
    /// Epochs (or boosting iterations) without a better validation loss before training stops,
    /// keeping the best-validation weights; 0 trains to the end and keeps the last.
    pub patience: usize,
}

impl FitConfig {
    pub fn validate(&self) -> Result<()> {
        match self.kind {
            ModelKind::Gbr => self.gbr.validate(),
            ModelKind::Mlp | ModelKind::Lstm => {
                if self.hidden.contains(&0) || (self.kind == ModelKind::Lstm && self.hidden.is_empty()) {
                    return Err(AlgoError::config(format!(
                        "param `hidden` must list positive layer sizes{}, got {:?}",
                        if self.kind == ModelKind::Lstm {
                            " (at least one)"
                        } else {
                            ""
                        },
                        self.hidden
                    )));
                }
                self.bptt_config().validate().map_err(named_param)
            }
        }
    }

    fn bptt_config(&self) -> BpttConfig {
        BpttConfig {
            epochs: self.epochs,
            batch_size: self.batch_size,
            chunk: self.bptt,
            learning_rate: self.learning_rate,
            weight_decay: self.weight_decay,
            seed: self.seed,
        }
    }
}

/// The training loop's messages name a setting bare (`epochs must be positive`): as the
/// stage's param (`param `epochs` must be positive`; its `chunk` is our `bptt`).
fn named_param(e: AlgoError) -> AlgoError {
    match e {
        AlgoError::Config(m) => {
            let (name, rest) = m.split_once(' ').unwrap_or((m.as_str(), ""));
            let name = if name == "chunk" { "bptt" } else { name };
            AlgoError::config(format!("param `{name}` {rest}"))
        }
        other => other,
    }
}

/// Rows of episodes laid end to end: `x` is `Σ lengths × width` (the windowed, un-normalised
/// inputs), `y` `Σ lengths × outputs` (empty to predict only).
#[derive(Debug, Clone, Copy)]
pub struct Rows<'a> {
    pub x: &'a [f32],
    pub width: usize,
    pub y: &'a [f32],
    pub outputs: usize,
    pub lengths: &'a [usize],
}

impl Rows<'_> {
    pub fn len(&self) -> usize {
        self.lengths.iter().sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn check(&self, with_targets: bool) -> Result<()> {
        let n = self.len();
        if self.width == 0 || self.x.len() != n * self.width {
            return Err(AlgoError::input(format!(
                "{} input values are not Σ lengths × width = {n} × {}",
                self.x.len(),
                self.width
            )));
        }
        if let Some(i) = self.x.iter().position(|v| !v.is_finite()) {
            return Err(AlgoError::input(format!(
                "input row {}, element {} is {}, not a finite number",
                i / self.width,
                i % self.width,
                self.x[i]
            )));
        }
        if with_targets {
            if self.outputs == 0 || self.y.len() != n * self.outputs {
                return Err(AlgoError::input(format!(
                    "{} target values are not Σ lengths × outputs = {n} × {}",
                    self.y.len(),
                    self.outputs
                )));
            }
            if let Some(i) = self.y.iter().position(|v| !v.is_finite()) {
                return Err(AlgoError::input(format!(
                    "target row {}, element {} is {}, not a finite number",
                    i / self.outputs,
                    i % self.outputs,
                    self.y[i]
                )));
            }
        }
        Ok(())
    }
}

/// One point of the learning curve: after `epoch` epochs (or boosting iterations), from 1, the
/// mean squared error over all rows and action elements of the training and validation rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    pub epoch: usize,
    pub train_loss: f64,
    pub validation_loss: Option<f64>,
}

/// A fitted model, its learning curve, and the epoch (or iteration) whose weights it keeps.
#[derive(Debug)]
pub struct Fitted {
    pub model: Model,
    pub curve: Vec<CurvePoint>,
    pub kept: usize,
}

/// The fitted network or boosters.
enum Net {
    Gbr(Vec<Regressor>),
    Mlp {
        net: Box<Mlp>,
        hidden: Vec<usize>,
        activation: Nonlinearity,
    },
    Lstm {
        net: Box<LstmNet>,
        hidden: Vec<usize>,
    },
}

/// A fitted behaviour-cloning model: inputs standardised with the training rows' statistics,
/// then the regressor.
pub struct Model {
    standardizer: Standardizer,
    outputs: usize,
    net: Net,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Model({}, {} → {})", self.kind().name(), self.width(), self.outputs)
    }
}

fn mse(pred: &[f32], y: &[f32]) -> f64 {
    let n = y.len().max(1) as f64;
    pred.iter()
        .zip(y)
        .map(|(&p, &t)| (f64::from(p) - f64::from(t)).powi(2))
        .sum::<f64>()
        / n
}

/// Early stopping's bookkeeping: the best validation loss so far and when.
struct Best {
    patience: usize,
    best: Option<(usize, f64)>,
}

impl Best {
    /// Records epoch `epoch` (0-based); `Break` once `patience` epochs passed without a better one.
    fn record(&mut self, epoch: usize, validation: Option<f64>) -> (bool, ControlFlow<()>) {
        let Some(v) = validation.filter(|_| self.patience > 0) else {
            return (false, ControlFlow::Continue(()));
        };
        let improved = self.best.is_none_or(|(_, b)| v < b);
        if improved {
            self.best = Some((epoch, v));
        }
        let stale = self.best.map_or(0, |(e, _)| epoch - e);
        let flow = if stale >= self.patience {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        };
        (improved, flow)
    }
}

/// Fits `config.kind` on `train`, scoring `validation` (if any) after every epoch or iteration;
/// `progress` sees each point of the curve as it is made.
pub fn fit(
    train: &Rows,
    validation: Option<&Rows>,
    config: &FitConfig,
    progress: &mut dyn FnMut(&CurvePoint),
) -> Result<Fitted> {
    config.validate()?;
    train.check(true)?;
    if train.is_empty() {
        return Err(AlgoError::input("no training rows"));
    }
    let validation = validation.filter(|v| !v.is_empty());
    if let Some(v) = validation {
        v.check(true)?;
        if v.width != train.width || v.outputs != train.outputs {
            return Err(AlgoError::input(
                "validation rows differ in width from the training rows",
            ));
        }
    }
    if config.patience > 0 && validation.is_none() {
        return Err(AlgoError::config(
            "param `early_stopping_patience` needs validation episodes: set validation_fraction > 0 or \
             validation_episodes",
        ));
    }
    let standardizer = Standardizer::fit(train.x, train.width)?;
    let z_train = standardizer.apply(train.x)?;
    let z_val = validation.map(|v| standardizer.apply(v.x)).transpose()?;
    let fit_kind = match config.kind {
        ModelKind::Gbr => fit_gbr,
        ModelKind::Mlp => fit_mlp,
        ModelKind::Lstm => fit_lstm,
    };
    fit_kind(
        train,
        &z_train,
        validation.zip(z_val.as_deref()),
        config,
        standardizer,
        progress,
    )
}

/// Σ (p − t)² with each prediction rounded to f32 first, as [`Model::predict`] returns it.
fn sse(pred: &[f64], truth: &[f64]) -> f64 {
    pred.iter()
        .zip(truth)
        .map(|(&p, &t)| (f64::from(p as f32) - t).powi(2))
        .sum()
}

fn features(z: &[f32], width: usize) -> Result<Features> {
    let rows: Vec<&[f32]> = z.chunks(width).collect();
    Features::from_rows(&rows)
}

fn fit_gbr(
    train: &Rows,
    z_train: &[f32],
    validation: Option<(&Rows, &[f32])>,
    config: &FitConfig,
    standardizer: Standardizer,
    progress: &mut dyn FnMut(&CurvePoint),
) -> Result<Fitted> {
    let m = train.outputs;
    let x = features(z_train, train.width)?;
    let xv = validation.map(|(v, z)| features(z, v.width)).transpose()?;
    let iterations = config.gbr.iterations;
    let (mut sse_train, mut sse_val) = (vec![0.0f64; iterations], vec![0.0f64; iterations]);
    let column = |y: &[f32], j: usize| -> Vec<f64> { y.iter().skip(j).step_by(m).map(|&v| f64::from(v)).collect() };
    let mut boosters = Vec::with_capacity(m);
    for j in 0..m {
        let y = column(train.y, j);
        let booster = Regressor::fit(&x, &y, &config.gbr)?;
        // Learning curves as the ensemble grew: f32 predictions, as the model gives them.
        booster.for_each_stage(&x, |i, p| sse_train[i] += sse(p, &y));
        if let (Some((v, _)), Some(xv)) = (validation, &xv) {
            let yv = column(v.y, j);
            booster.for_each_stage(xv, |i, p| sse_val[i] += sse(p, &yv));
        }
        boosters.push(booster);
    }
    let n_val = validation.map_or(0, |(v, _)| v.len() * m);
    let mut best = Best {
        patience: config.patience,
        best: None,
    };
    let mut curve = Vec::new();
    for i in 0..iterations {
        let point = CurvePoint {
            epoch: i + 1,
            train_loss: sse_train[i] / (train.len() * m) as f64,
            validation_loss: (n_val > 0).then(|| sse_val[i] / n_val as f64),
        };
        progress(&point);
        curve.push(point);
        if best.record(i, point.validation_loss).1.is_break() {
            break;
        }
    }
    let kept = best.best.map_or(curve.len(), |(e, _)| e + 1);
    for b in &mut boosters {
        b.truncate(kept);
    }
    Ok(Fitted {
        model: Model {
            standardizer,
            outputs: m,
            net: Net::Gbr(boosters),
        },
        curve,
        kept,
    })
}

fn fit_mlp(
    train: &Rows,
    z_train: &[f32],
    validation: Option<(&Rows, &[f32])>,
    config: &FitConfig,
    standardizer: Standardizer,
    progress: &mut dyn FnMut(&CurvePoint),
) -> Result<Fitted> {
    let device = crate::nn::cpu_autodiff();
    let shape = MlpConfig {
        input: train.width,
        hidden: config.hidden.clone(),
        output: train.outputs,
        nonlinearity: config.activation,
        dropout: 0.0,
    };
    let t = super::mlp::MlpTraining {
        x: z_train,
        input: train.width,
        y: train.y,
        output: train.outputs,
        epochs: config.epochs,
        batch_size: config.batch_size,
        learning_rate: config.learning_rate,
        weight_decay: config.weight_decay,
        seed: config.seed,
    };
    let mut curve = Vec::new();
    let mut best = Best {
        patience: config.patience,
        best: None,
    };
    let mut kept_net: Option<Mlp> = None;
    let last = crate::nn::seeded(&device, config.seed, || -> Result<Mlp> {
        let model = shape.init(&device)?;
        super::mlp::train(model, &t, &device, &mut |epoch, model| {
            let inner = model.valid();
            let loss = |x: &[f32], y: &[f32]| mse(&super::mlp::predict(&inner, x, train.width), y);
            let point = CurvePoint {
                epoch: epoch + 1,
                train_loss: loss(z_train, train.y),
                validation_loss: validation.map(|(v, z)| loss(z, v.y)),
            };
            progress(&point);
            curve.push(point);
            let (improved, flow) = best.record(epoch, point.validation_loss);
            if improved {
                kept_net = Some(inner);
            }
            flow
        })
    })?;
    let kept = best.best.map_or(curve.len(), |(e, _)| e + 1);
    let net = kept_net.unwrap_or_else(|| last.valid());
    Ok(Fitted {
        model: Model {
            standardizer,
            outputs: train.outputs,
            net: Net::Mlp {
                net: Box::new(net),
                hidden: config.hidden.clone(),
                activation: config.activation,
            },
        },
        curve,
        kept,
    })
}

fn fit_lstm(
    train: &Rows,
    z_train: &[f32],
    validation: Option<(&Rows, &[f32])>,
    config: &FitConfig,
    standardizer: Standardizer,
    progress: &mut dyn FnMut(&CurvePoint),
) -> Result<Fitted> {
    let device = crate::nn::cpu_autodiff();
    let train_seq = Sequences {
        inputs: z_train,
        input_len: train.width,
        targets: train.y,
        target_len: train.outputs,
        lengths: train.lengths,
    };
    let val_seq = validation.map(|(v, z)| Sequences {
        inputs: z,
        input_len: v.width,
        targets: v.y,
        target_len: v.outputs,
        lengths: v.lengths,
    });
    let mut curve = Vec::new();
    let mut best = Best {
        patience: config.patience,
        best: None,
    };
    let mut kept_net: Option<LstmNet> = None;
    let mut failed: Option<AlgoError> = None;
    let model = crate::nn::seeded(&device, config.seed, || {
        LstmNet::new(train.width, &config.hidden, train.outputs, &device)
    })?;
    let (last, _) = train_recurrent(
        model,
        &train_seq,
        &config.bptt_config(),
        &device,
        &mut |epoch, _, model| {
            let inner = model.valid();
            let mut loss = |s: &Sequences| match predict_sequences(&inner, s) {
                Ok(p) => mse(&p, s.targets),
                Err(e) => {
                    failed.get_or_insert(e);
                    f64::NAN
                }
            };
            let point = CurvePoint {
                epoch: epoch + 1,
                train_loss: loss(&train_seq),
                validation_loss: val_seq.as_ref().map(&mut loss),
            };
            progress(&point);
            curve.push(point);
            let (improved, flow) = best.record(epoch, point.validation_loss);
            if improved {
                kept_net = Some(inner);
            }
            flow
        },
    )?;
    if let Some(e) = failed {
        return Err(e);
    }
    let kept = best.best.map_or(curve.len(), |(e, _)| e + 1);
    let net = kept_net.unwrap_or_else(|| last.valid());
    Ok(Fitted {
        model: Model {
            standardizer,
            outputs: train.outputs,
            net: Net::Lstm {
                net: Box::new(net),
                hidden: config.hidden.clone(),
            },
        },
        curve,
        kept,
    })
}

fn activation_name(a: Nonlinearity) -> &'static str {
    match a {
        Nonlinearity::Relu => "relu",
        Nonlinearity::Tanh => "tanh",
    }
}

/// Named files of a saved model: (file name, bytes).
pub type Files = Vec<(String, Vec<u8>)>;

/// The name of the weights file of the networks.
pub const WEIGHTS_FILE: &str = "weights.safetensors";

/// The name of the forust model of action element `j`.
pub fn gbr_file(j: usize) -> String {
    format!("gbr_{j}.json")
}

impl Model {
    pub fn kind(&self) -> ModelKind {
        match self.net {
            Net::Gbr(_) => ModelKind::Gbr,
            Net::Mlp { .. } => ModelKind::Mlp,
            Net::Lstm { .. } => ModelKind::Lstm,
        }
    }

    /// Input values per row (the windowed width).
    pub fn width(&self) -> usize {
        self.standardizer.width()
    }

    pub fn outputs(&self) -> usize {
        self.outputs
    }

    pub fn standardizer(&self) -> &Standardizer {
        &self.standardizer
    }

    /// The action for every row of `rows` (`rows.y` is ignored), `Σ lengths × outputs`. The LSTM
    /// carries its state from each episode's first row to its last.
    pub fn predict(&self, rows: &Rows) -> Result<Vec<f32>> {
        rows.check(false)?;
        if rows.width != self.width() {
            return Err(AlgoError::input(format!(
                "rows have {} input values, the model takes {}",
                rows.width,
                self.width()
            )));
        }
        let z = self.standardizer.apply(rows.x)?;
        match &self.net {
            Net::Gbr(boosters) => {
                let x = features(&z, rows.width)?;
                let per: Vec<Vec<f64>> = boosters.iter().map(|b| b.predict(&x)).collect();
                Ok((0..x.rows())
                    .flat_map(|i| per.iter().map(move |p| p[i] as f32))
                    .collect())
            }
            Net::Mlp { net, .. } => Ok(super::mlp::predict(net, &z, rows.width)),
            Net::Lstm { net, .. } => predict_sequences(
                net.as_ref(),
                &Sequences {
                    inputs: &z,
                    input_len: rows.width,
                    targets: &[],
                    target_len: self.outputs,
                    lengths: rows.lengths,
                },
            ),
        }
    }

    /// The model as a JSON header and named files (bytes): `weights.safetensors` for the
    /// networks, `gbr_<j>.json` (forust's format) per action element for GBR. The header holds
    /// the kind, the shape, the normalisation and the file names.
    pub fn to_parts(&self) -> Result<(Value, Files)> {
        let mut header = json!({
            "kind": self.kind().name(),
            "inputs": self.width(),
            "outputs": self.outputs,
            "normalisation": { "mean": self.standardizer.mean, "std": self.standardizer.std },
        });
        let meta = |k: &str| vec![("lfdpipe.method".to_string(), format!("bc-{k}"))];
        let files = match &self.net {
            Net::Gbr(boosters) => {
                header["trees"] = json!(boosters.iter().map(Regressor::trees).collect::<Vec<_>>());
                boosters
                    .iter()
                    .enumerate()
                    .map(|(j, b)| Ok((gbr_file(j), b.to_json()?.into_bytes())))
                    .collect::<Result<Vec<_>>>()?
            }
            Net::Mlp {
                net,
                hidden,
                activation,
            } => {
                header["hidden"] = json!(hidden);
                header["activation"] = json!(activation_name(*activation));
                vec![(WEIGHTS_FILE.to_string(), to_safetensors(net.as_ref(), &meta("mlp"))?)]
            }
            Net::Lstm { net, hidden } => {
                header["hidden"] = json!(hidden);
                vec![(WEIGHTS_FILE.to_string(), to_safetensors(net.as_ref(), &meta("lstm"))?)]
            }
        };
        header["files"] = json!(files.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>());
        Ok((header, files))
    }

    /// The model [`Model::to_parts`] saved: `read(name)` gives a file's bytes.
    pub fn from_parts(header: &Value, read: &mut dyn FnMut(&str) -> Result<Vec<u8>>) -> Result<Model> {
        let bad = |what: &str| AlgoError::weights(format!("the model's header: {what}"));
        let kind = ModelKind::parse(header["kind"].as_str().ok_or_else(|| bad("no `kind`"))?)?;
        let size = |k: &str| -> Result<usize> {
            header[k]
                .as_u64()
                .map(|v| v as usize)
                .filter(|v| *v > 0)
                .ok_or_else(|| bad(&format!("`{k}` is not a positive integer")))
        };
        let (inputs, outputs) = (size("inputs")?, size("outputs")?);
        let floats = |k: &str| -> Result<Vec<f32>> {
            header["normalisation"][k]
                .as_array()
                .and_then(|a| {
                    a.iter()
                        .map(|v| v.as_f64().map(|f| f as f32))
                        .collect::<Option<Vec<_>>>()
                })
                .ok_or_else(|| bad(&format!("`normalisation.{k}` is not a list of numbers")))
        };
        let standardizer = Standardizer {
            mean: floats("mean")?,
            std: floats("std")?,
        };
        standardizer.validate()?;
        if standardizer.width() != inputs {
            return Err(bad("the normalisation's length is not `inputs`"));
        }
        let hidden = || -> Result<Vec<usize>> {
            header["hidden"]
                .as_array()
                .and_then(|a| {
                    a.iter()
                        .map(|v| v.as_u64().map(|h| h as usize))
                        .collect::<Option<Vec<_>>>()
                })
                .ok_or_else(|| bad("`hidden` is not a list of sizes"))
        };
        let device = crate::nn::cpu();
        let net = match kind {
            ModelKind::Gbr => {
                let boosters = (0..outputs)
                    .map(|j| {
                        let bytes = read(&gbr_file(j))?;
                        let text = String::from_utf8(bytes).map_err(|_| bad("a forust model is not UTF-8"))?;
                        Regressor::from_json(&text)
                    })
                    .collect::<Result<Vec<_>>>()?;
                Net::Gbr(boosters)
            }
            ModelKind::Mlp => {
                let activation = match header["activation"].as_str() {
                    Some("relu") => Nonlinearity::Relu,
                    Some("tanh") => Nonlinearity::Tanh,
                    _ => return Err(bad("`activation` is not \"relu\" or \"tanh\"")),
                };
                let hidden = hidden()?;
                let shape = MlpConfig {
                    input: inputs,
                    hidden: hidden.clone(),
                    output: outputs,
                    nonlinearity: activation,
                    dropout: 0.0,
                };
                // Drawing the (overwritten) initial weights takes its turn on the random stream.
                let mut net = crate::nn::seeded(&device, 0, || shape.init(&device))?;
                load_safetensors(&mut net, read(WEIGHTS_FILE)?)?;
                Net::Mlp {
                    net: Box::new(net),
                    hidden,
                    activation,
                }
            }
            ModelKind::Lstm => {
                let hidden = hidden()?;
                let mut net = crate::nn::seeded(&device, 0, || LstmNet::new(inputs, &hidden, outputs, &device))?;
                load_safetensors(&mut net, read(WEIGHTS_FILE)?)?;
                Net::Lstm {
                    net: Box::new(net),
                    hidden,
                }
            }
        };
        Ok(Model {
            standardizer,
            outputs,
            net,
        })
    }
}
