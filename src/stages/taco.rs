//! `kind = "taco"`: learn one sub-policy per sub-task from demonstrations with task sketches,
//! with TACO or a baseline (`method = "taco" | "ctc-bc-mlp" | "ctc-bc-gru" | "gt-bc"`).
//! Deps: one trajectory dataset directory (frames.parquet + episodes.parquet with sketches;
//! gt-bc also needs the frames' `subtask_index`). Writes into the one out directory: the model
//! (manifest.json, policies.safetensors, aligner.safetensors for CTC-BC), segments.parquet (the
//! method's segmentation of its training demonstrations) and training.parquet (−log p per
//! epoch, a metrics table).

use super::params::Params;
use crate::data::taco as taco_data;
use crate::data::taco_model::{self, nonlinearity, Manifest};
use crate::experiments::taco::{fit, Method, Settings};
use lfdpipe_algo::nn::Nonlinearity;
use lfdpipe_algo::nn::{ActionSpace, SubPolicyConfig};
use lfdpipe_algo::taco::{Decode, TacoConfig as TacoTrainConfig};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::Metrics;

pub struct Taco;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("method", T::Text, D::Required, "taco, ctc-bc-mlp, ctc-bc-gru or gt-bc (clones the frames' `subtask_index`)"),
    ParamDecl::new("episodes", T::Int, D::Described("all"), "train on the dataset's first this many episodes"),
    ParamDecl::new("seed", T::Int, D::Value("1"), "seeds the initial weights and the training's shuffles"),
    ParamDecl::new("decode", T::Text, D::Value("\"filtered\""), "the segmentation written: \"filtered\" (the thesis: argmax of the forward variables) or \"viterbi\""),
    ParamDecl::new("epochs", T::Int, D::Value("100"), "training epochs, at least 1"),
    ParamDecl::new("batch", T::Int, D::Value("10"), "demonstrations per gradient step, at least 1"),
    ParamDecl::new("learning_rate", T::Number, D::Value("0.005"), "the optimiser's learning rate, > 0"),
    ParamDecl::new("hidden", T::Ints, D::Value("[100]"), "the sub-policies' hidden layers (MLP)"),
    ParamDecl::new("stop_hidden", T::Ints, D::Described("`hidden`"), "the STOP networks' hidden layers"),
    ParamDecl::new("nonlinearity", T::Text, D::Value("\"relu\""), "the hidden layers' nonlinearity: relu or tanh"),
    ParamDecl::new("action_scale", T::Number, D::Value("0.05"), "σ of the Gaussian action model"),
    ParamDecl::new("stop_dropout", T::Number, D::Value("0.3"), "dropout on the STOP networks while training"),
    ParamDecl::new("ctc_hidden", T::Int, D::Value("100"), "CTC-BC's aligner: hidden size, at least 1"),
    ParamDecl::new("ctc_epochs", T::Int, D::Described("`epochs`"), "CTC-BC's aligner: training epochs, at least 1"),
];

/// The training params, validated; [`Training::settings`] adds the dataset's shapes.
#[derive(Debug)]
struct Training {
    hidden: Vec<usize>,
    epochs: usize,
    action_scale: f64,
    stop_hidden: Vec<usize>,
    nonlinearity: Nonlinearity,
    /// As given, for the manifest.
    nonlinearity_name: String,
    stop_dropout: f64,
    batch: usize,
    learning_rate: f64,
    ctc_hidden: usize,
    ctc_epochs: usize,
}

impl Training {
    /// The thesis' Nav-World settings (benchmarks.md §5) as defaults — MLP [100], lr 0.005, batch
    /// 10 — except epochs: 100, not 400. Trained 400 epochs, the STOP networks learn to fire only
    /// where the training demonstrations stop (within 0.001 of the landmark) while the mean action
    /// stalls a few millimetres short, inside the 0.03 success radius, so rollouts run out of steps
    /// (TACO zero-shot task accuracy 31 % ± 22 over 3 seeds at 400 epochs, 91 % at 100; alignment
    /// 98–99 % either way). σ = 0.05 and STOP dropout 0.3 are ours (the thesis gives none); ReLU,
    /// because tanh networks could not make the STOP decision sharp enough at all (GT-BC: 7 % task
    /// accuracy with tanh, 98 % with ReLU, same data).
    fn from_params(p: &Params) -> Result<Self, StageError> {
        let hidden = p.usizes("hidden", &[100])?;
        let epochs = p.usize("epochs", 100)?;
        let action_scale = p.f64("action_scale", 0.05)?;
        let stop_hidden = p.usizes("stop_hidden", &hidden)?;
        let nonlinearity_name = p.string("nonlinearity", Some("relu"))?;
        let t = Training {
            nonlinearity: nonlinearity(&nonlinearity_name)?,
            nonlinearity_name,
            stop_dropout: p.f64("stop_dropout", 0.3)?,
            batch: p.usize("batch", 10)?,
            learning_rate: p.f64("learning_rate", 0.005)?,
            ctc_hidden: p.usize("ctc_hidden", 100)?,
            ctc_epochs: p.usize("ctc_epochs", epochs)?,
            hidden,
            epochs,
            action_scale,
            stop_hidden,
        };
        if t.epochs == 0 || t.batch == 0 || t.ctc_epochs == 0 || t.ctc_hidden == 0 {
            return Err("params `epochs`, `batch`, `ctc_epochs` and `ctc_hidden` must be at least 1".into());
        }
        if t.learning_rate <= 0.0 || t.learning_rate.is_nan() {
            return Err("param `learning_rate` must be positive, e.g. learning_rate = 0.005".into());
        }
        Ok(t)
    }

    fn settings(&self, state_dim: usize, action_dim: usize, n_subtasks: usize, seed: u64) -> Settings {
        Settings {
            taco: TacoTrainConfig {
                n_subtasks,
                policy: SubPolicyConfig {
                    state_dim,
                    action: ActionSpace::Continuous {
                        dim: action_dim,
                        scale: self.action_scale,
                    },
                    stop_hidden: self.stop_hidden.clone(),
                    action_hidden: self.hidden.clone(),
                    nonlinearity: self.nonlinearity,
                    stop_dropout: self.stop_dropout,
                },
                epochs: self.epochs,
                batch: self.batch,
                learning_rate: self.learning_rate,
                seed,
            },
            ctc_hidden: self.ctc_hidden,
            ctc_epochs: self.ctc_epochs,
        }
    }
}

pub(super) fn decode_of(name: &str) -> Result<Decode, String> {
    match name {
        "filtered" => Ok(Decode::Filtered),
        "viterbi" => Ok(Decode::Viterbi),
        other => Err(format!(
            "param `decode` = \"{other}\": use \"filtered\" (the thesis) or \"viterbi\""
        )),
    }
}

#[derive(Debug)]
pub(super) struct TacoConfig {
    method: Method,
    episodes: Option<usize>,
    seed: u64,
    decode: Decode,
    training: Training,
}

impl TacoConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "taco", PARAMS)?;
        Ok(TacoConfig {
            method: Method::parse(&p.string("method", None)?)?,
            episodes: if p.has("episodes") {
                Some(p.usize("episodes", 0)?)
            } else {
                None
            },
            seed: p.u64("seed", 1)?,
            decode: decode_of(&p.string("decode", Some("filtered"))?)?,
            training: Training::from_params(&p)?,
        })
    }
}

/// The words for `decode` in segments.parquet's metadata.
pub(super) fn decoder_words(decode: Decode) -> &'static str {
    match decode {
        Decode::Filtered => "filtered: argmax of the forward variables",
        Decode::Viterbi => "viterbi: the most likely path; posterior = smoothed marginal",
    }
}

/// The name `decode_of` reads.
pub(super) fn decode_name(decode: Decode) -> &'static str {
    match decode {
        Decode::Filtered => "filtered",
        Decode::Viterbi => "viterbi",
    }
}

impl Stage for Taco {
    fn kind(&self) -> &'static str {
        "taco"
    }
    /// 2: the manifest records `decode` (for `lfdpipe predict`).
    fn version(&self) -> u32 {
        2
    }
    fn summary(&self) -> &'static str {
        "sub-policies from demonstrations with task sketches (TACO, CTC-BC with MLP or GRU, GT-BC) → safetensors model + manifest, segments, training curve"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "one trajectory dataset directory: frames.parquet + episodes.parquet with sketches (gt-bc: frames with `subtask_index`)",
            outs: "one directory: manifest.json, policies.safetensors (aligner.safetensors for CTC-BC), segments.parquet, training.parquet",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        TacoConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the model directory".into());
        }
        if spec.deps.len() != 1 {
            return Err("needs one dep: a trajectory dataset directory (frames.parquet + episodes.parquet)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = TacoConfig::from_params(ctx.params)?;
        let data = taco_data::load(&ctx.deps[0], None)?;
        let (demos, truth) = data.take(s.episodes, &ctx.deps[0].display().to_string())?;
        let settings = s.training.settings(
            data.state_names.len(),
            data.action_names.len(),
            data.subtasks.len(),
            s.seed,
        );
        if s.method == Method::GtBc && truth.is_none() {
            return Err("method gt-bc clones the ground-truth segmentation, but the frames have no `subtask_index` column (map it in [columns])".into());
        }
        ctx.progress
            .message(&format!("{} on {} demonstrations", s.method.name(), demos.len()));
        let started = std::time::Instant::now();
        let fitted = fit(
            s.method,
            &demos,
            truth.as_deref(),
            &settings,
            &lfdpipe_algo::nn::cpu_autodiff(),
        )?;
        let train_seconds = started.elapsed().as_secs_f64();
        let out = &ctx.outs[0];
        std::fs::create_dir_all(out).in_file(out)?;
        let t = &settings.taco;
        let manifest = Manifest {
            format: taco_model::FORMAT.into(),
            method: s.method.name().into(),
            subtasks: data.subtasks.clone(),
            state_names: data.state_names.clone(),
            action_names: data.action_names.clone(),
            action_hidden: t.policy.action_hidden.clone(),
            stop_hidden: t.policy.stop_hidden.clone(),
            nonlinearity: s.training.nonlinearity_name.clone(),
            action_scale: match t.policy.action {
                ActionSpace::Continuous { scale, .. } => scale,
                ActionSpace::Discrete { .. } => 0.0,
            },
            episodes: demos.len(),
            epochs: t.epochs,
            batch: t.batch,
            learning_rate: t.learning_rate,
            stop_dropout: t.policy.stop_dropout,
            seed: t.seed,
            aligner: match s.method {
                Method::CtcBcMlp => Some(("mlp".into(), settings.ctc_hidden, settings.ctc_epochs)),
                Method::CtcBcGru => Some(("bigru".into(), settings.ctc_hidden, settings.ctc_epochs)),
                _ => None,
            },
            train_seconds,
            final_nll: fitted.epoch_nll.last().copied().unwrap_or(f64::NAN),
            decode: decode_name(s.decode).into(),
        };
        let aligner = match &fitted.aligner {
            Some(ctc) => {
                use burn::module::Module;
                Some(lfdpipe_algo::nn::to_safetensors(&ctc.net.clone().valid(), &[]).stage_err()?)
            }
            None => None,
        };
        taco_model::write(out, &manifest, &fitted.policies, aligner)?;
        let decoded = fitted.align(&demos, s.decode)?;
        data.segments(&decoded)
            .write(&out.join("segments.parquet"), decoder_words(s.decode))
            .stage_err()?;
        let epochs = fitted.epoch_nll.len();
        Metrics::new()
            .text("method", vec![s.method.name().into(); epochs])
            .int("epoch", (0..epochs as i64).collect())
            .float("nll", fitted.epoch_nll.iter().map(|&v| Some(v)).collect())
            .meta("train_seconds", format!("{train_seconds:.3}"))
            .write(&out.join("training.parquet"), ctx.name)
            .stage_err()?;
        Ok(())
    }
}
