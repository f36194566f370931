//! `kind = "dbsoc"`: behavioural cloning of the pilot's (v, ω) from the tracked people (thesis
//! §5.3–5.4) with DBSoC or an ablation (`variant = "dbsoc" | "lstm" | "conv"`).
//! Dep: one social trajectory dataset (frames with an `observation.people` list column and a
//! 2-element action, what `synth social-group | social-follow` + `ingest --map` write). The
//! episodes are split 80/20 by episode (`test_fraction`, `split_seed`: the gbr stage's split, see
//! [`crate::experiments::social_split`]); the network trains on the training episodes
//! and predicts every step of every episode, carrying its state from each episode's start.
//! Writes into the one out directory: `model.safetensors` (the weights; the shape in its
//! metadata), `predictions.parquet` (split, episode_index, frame_index, v, w, v_pred, w_pred),
//! `metrics.parquet` (task, method, split, mse, mse_v, mse_w: one row per split) and
//! `training.parquet` (per epoch: the training MSE, and the test episodes' MSE — reported, never used
//! to choose anything).

use std::sync::Arc;

use arrow::array::{ArrayRef, Float32Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};

use super::params::Params;
use crate::data::social as social_data;
use crate::experiments::dbsoc::{run, Data, Mse};
use crate::experiments::social_split::test_episodes;
use lfdpipe_algo::nn::dbsoc::TrainConfig;
use lfdpipe_algo::nn::dbsoc::{DbsocConfig as NetConfig, Variant};
use lfdpipe_algo::social::Episode;
use lfdpipe_algo::social::{ImageSpec, Renderer};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::Metrics;

pub struct Dbsoc;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("variant", T::Text, D::Value("\"dbsoc\""), "the network: \"dbsoc\" (image → CNN → LSTM), \"lstm\" (the eq 5.1 people vector → LSTM) or \"conv\" (image → CNN, no memory)"),
    ParamDecl::new("task", T::Text, D::Required, "the task's name, written into the metrics and the model's metadata (e.g. \"group\")"),
    ParamDecl::new("seed", T::Int, D::Value("1"), "seeds the network's initial weights and the training's shuffles"),
    ParamDecl::new("split_seed", T::Int, D::Value("0"), "seeds the 80/20 split by episode (the gbr stage's param: the same value gives the same split)"),
    ParamDecl::new("test_fraction", T::Number, D::Value("0.2"), "share of the episodes held out for testing, in (0, 1)"),
    ParamDecl::new("epochs", T::Int, D::Value("30"), "training epochs"),
    ParamDecl::new("batch", T::Int, D::Value("32"), "episodes trained side by side (lanes of a gradient step)"),
    ParamDecl::new("chunk", T::Int, D::Value("20"), "T: steps per chunk of truncated back-propagation through time"),
    ParamDecl::new("learning_rate", T::Number, D::Value("0.001"), "Adam's learning rate"),
    ParamDecl::new("weight_decay", T::Number, D::Value("0"), "weight decay; > 0 trains with AdamW instead of Adam"),
    ParamDecl::new("hidden", T::Ints, D::Value("[200, 100]"), "the LSTM layers' sizes (ignored by the conv variant)"),
    ParamDecl::new("filters", T::Int, D::Value("10"), "filters per convolutional layer (3 layers of 3×3, ReLU, max-pool 2)"),
    ParamDecl::new("x_min", T::Number, D::Value("-1"), "the image's near edge, m ahead of the robot (negative: behind it)"),
    ParamDecl::new("x_max", T::Number, D::Value("5"), "the image's far edge, m ahead of the robot"),
    ParamDecl::new("y_max", T::Number, D::Value("3"), "the image's half width, m to each side"),
    ParamDecl::new("cell", T::Number, D::Value("0.2"), "the image's cell side, m (the range must be whole cells)"),
    ParamDecl::new("people", T::Int, D::Value("4"), "K: the closest people in the eq 5.1 vector (lstm variant), at least 1"),
];

#[derive(Debug)]
pub(super) struct DbsocConfig {
    task: String,
    /// Seeds the 80/20 split by episode; the gbr stage's param of the same name and default
    /// gives the same split, so Table 5.1's rows compare like with like.
    split_seed: u64,
    test_fraction: f64,
    net: NetConfig,
    train: TrainConfig,
    image: Renderer,
    /// K: the closest people in the eq 5.1 vector (the LSTM variant).
    people: usize,
}

impl DbsocConfig {
    /// Defaults: the thesis' network (10 filters, LSTM 200 + 100, T = 20) and Adam's usual
    /// learning rate 1e-3 without weight decay (`weight_decay` > 0 trains with AdamW); batch 32 and the image ([`ImageSpec::default`]'s range; 20 cm cells,
    /// 30 × 30) are ours (the thesis gives neither).
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "dbsoc", PARAMS)?;
        let variant =
            Variant::parse(&p.string("variant", Some("dbsoc"))?).map_err(|e| format!("param `variant`: {e}"))?;
        let seed = p.u64("seed", 1)?;
        let people = p.usize("people", 4)?;
        if people == 0 {
            return Err("param `people` (K, the people in the eq 5.1 vector) must be at least 1".into());
        }
        let d = ImageSpec::default();
        let image = Renderer::new(ImageSpec {
            x_min: p.f64("x_min", f64::from(d.x_min))? as f32,
            x_max: p.f64("x_max", f64::from(d.x_max))? as f32,
            y_max: p.f64("y_max", f64::from(d.y_max))? as f32,
            cell: p.f64("cell", 0.2)? as f32,
            ..d
        })
        .map_err(|e| format!("params `x_min`, `x_max`, `y_max`, `cell`: {e}"))?;
        let (rows, cols) = image.shape();
        let net = NetConfig {
            variant,
            image: [rows, cols],
            vector: lfdpipe_algo::social::FEATURES * people,
            conv_layers: 3,
            filters: p.usize("filters", 10)?,
            hidden: p.usizes("hidden", &[200, 100])?,
        };
        net.validate().map_err(|e| format!("params: {e}"))?;
        let train = TrainConfig {
            epochs: p.usize("epochs", 30)?,
            batch_size: p.usize("batch", 32)?,
            chunk: p.usize("chunk", 20)?,
            learning_rate: p.f64("learning_rate", 1e-3)?,
            weight_decay: p.f64("weight_decay", 0.0)?,
            seed,
        };
        train.validate().map_err(|e| format!("params: {e}"))?;
        let s = DbsocConfig {
            task: p.string("task", None)?,
            split_seed: p.u64("split_seed", 0)?,
            test_fraction: p.f64("test_fraction", 0.2)?,
            net,
            train,
            image,
            people,
        };
        if !(0.0..1.0).contains(&s.test_fraction) {
            return Err(format!("param `test_fraction` must be in [0, 1), got {}", s.test_fraction).into());
        }
        Ok(s)
    }
}

/// The network's input rows for `episodes`: the ternary image or the eq 5.1 vector per frame.
fn inputs(episodes: &[Episode], s: &DbsocConfig) -> Result<Data, String> {
    let mut data = Data {
        input_len: s.net.input_len(),
        ..Data::default()
    };
    for ep in episodes {
        for (people, action) in ep.people.iter().zip(&ep.actions) {
            if s.net.variant.uses_image() {
                data.inputs.extend(s.image.render(people));
            } else {
                data.inputs.extend(lfdpipe_algo::social::step(people, s.people));
            }
            data.targets.extend_from_slice(action);
        }
        data.lengths.push(ep.len());
    }
    Ok(data)
}

fn mse_row(m: Option<Mse>) -> [Option<f64>; 3] {
    m.map_or([None; 3], |m| [Some(m.mse), Some(m.mse_v), Some(m.mse_w)])
}

impl Stage for Dbsoc {
    fn kind(&self) -> &'static str {
        "dbsoc"
    }
    fn version(&self) -> u32 {
        // 2: training.parquet gained test_mse.
        2
    }
    fn summary(&self) -> &'static str {
        "DBSoC (image → CNN → LSTM → (v, ω)) or its LSTM-only / CONV-only ablation on social frames, 80/20 by episode → safetensors model, predictions, train/test MSE"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "one social trajectory dataset: a directory with frames.parquet (an `observation.people` list column, a 2-element action (v, ω)), or that file",
            outs: "one directory: model.safetensors, predictions.parquet, metrics.parquet (train/test MSE), training.parquet (per-epoch MSE)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        DbsocConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the model directory".into());
        }
        if spec.deps.len() != 1 {
            return Err("needs one dep: a social trajectory dataset (frames with `observation.people`)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        crate::memory::keep_freed_memory();
        let s = DbsocConfig::from_params(ctx.params)?;
        let dep = &ctx.deps[0];
        let file = social_data::frames_path(dep);
        let frames = lfdpipe_table::Frames::read(&file).stage_err()?;
        let episodes = social_data::episodes(&frames).in_file(&file)?;
        if episodes.is_empty() {
            return Err(format!("{}: no frames", file.display()).into());
        }
        let data = inputs(&episodes, &s)?;
        let index: Vec<i64> = episodes.iter().map(|e| e.episode_index).collect();
        let test = test_episodes(index.len(), s.test_fraction, s.split_seed)?;
        let variant = s.net.variant.name();
        ctx.progress.message(&format!(
            "{variant} on {} training episodes ({} steps)",
            test.iter().filter(|t| !**t).count(),
            data.targets.len() / 2
        ));
        ctx.progress.set_total(s.train.epochs as u64);
        let started = std::time::Instant::now();
        let outcome = run(&data, &test, &s.net, &s.train, &mut |epoch, loss, test_mse| {
            let held_out = test_mse.map(|m| format!(", test {m:.5}")).unwrap_or_default();
            ctx.progress
                .message(&format!("epoch {}: MSE {loss:.5}{held_out}", epoch + 1));
            ctx.progress.advance(1);
        })?;
        let train_seconds = started.elapsed().as_secs_f64();
        let out = &ctx.outs[0];
        std::fs::create_dir_all(out).in_file(out)?;

        let shape = |k: &str, v: String| (format!("lfdpipe.{k}"), v);
        let meta = vec![
            shape("method", variant.into()),
            shape("task", s.task.clone()),
            shape("image", format!("{:?}", s.image.spec())),
            shape("people", s.people.to_string()),
            shape("filters", s.net.filters.to_string()),
            shape("hidden", format!("{:?}", s.net.hidden)),
        ];
        let bytes = lfdpipe_algo::nn::to_safetensors(&outcome.model, &meta).stage_err()?;
        let path = out.join("model.safetensors");
        lfdpipe_fsx::write_atomic(&path, &bytes).in_file(&path)?;

        // Predictions, one row per frame in table order.
        let n = frames.len();
        let split: Vec<&str> = outcome
            .test_rows
            .iter()
            .map(|&t| if t { "test" } else { "train" })
            .collect();
        let col = |k: usize, of: &[f32]| Float32Array::from((0..n).map(|i| of[2 * i + k]).collect::<Vec<f32>>());
        let columns: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(split)),
            Arc::new(Int64Array::from(frames.episode_index.clone())),
            Arc::new(Int64Array::from(frames.frame_index.clone())),
            Arc::new(col(0, &data.targets)),
            Arc::new(col(1, &data.targets)),
            Arc::new(col(0, &outcome.predictions)),
            Arc::new(col(1, &outcome.predictions)),
        ];
        let names = ["split", "episode_index", "frame_index", "v", "w", "v_pred", "w_pred"];
        let schema = Arc::new(Schema::new(
            names
                .iter()
                .enumerate()
                .map(|(k, name)| {
                    let t = match k {
                        0 => DataType::Utf8,
                        1 | 2 => DataType::Int64,
                        _ => DataType::Float32,
                    };
                    Field::new(*name, t, false)
                })
                .collect::<Vec<_>>(),
        ));
        let batch = RecordBatch::try_new(schema.clone(), columns).stage_err()?;
        let table_meta = [
            ("lfdpipe.table".to_string(), "\"predictions\"".to_string()),
            ("stage".to_string(), ctx.name.to_string()),
        ];
        lfdpipe_table::write_parquet(&out.join("predictions.parquet"), schema, &[batch], &table_meta).stage_err()?;

        let [train_mse, test_mse] = [mse_row(outcome.train), mse_row(outcome.test)];
        let pick = |k: usize| vec![train_mse[k], test_mse[k]];
        Metrics::new()
            .text("task", vec![s.task.clone(); 2])
            .text("method", vec![variant.into(); 2])
            .text("split", vec!["train".into(), "test".into()])
            .float("mse", pick(0))
            .float("mse_v", pick(1))
            .float("mse_w", pick(2))
            .meta("train_seconds", format!("{train_seconds:.3}"))
            .write(&out.join("metrics.parquet"), ctx.name)
            .stage_err()?;
        let epochs = outcome.epoch_loss.len();
        Metrics::new()
            .text("method", vec![variant.into(); epochs])
            .int("epoch", (0..epochs as i64).collect())
            .float("mse", outcome.epoch_loss.iter().map(|&v| Some(v)).collect())
            .float("test_mse", outcome.epoch_test_mse.clone())
            .write(&out.join("training.parquet"), ctx.name)
            .stage_err()?;
        Ok(())
    }
}
