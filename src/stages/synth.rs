//! `kind = "synth"`: simulated expert demonstrations as recordings plus `map.toml` in the one
//! out directory, as `lfdpipe synth`. Params: `world`, `episodes`, `seed`, `format`.

use super::params::Params;
use lfdpipe_formats::WriteFormat as Format;
use lfdpipe_pipeline::StageResultExt;
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_sim::synth::{self, SynthOptions};

pub struct Synth;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("world", T::Text, D::Required, "the world to simulate (`lfdpipe synth --list` lists them)"),
    ParamDecl::new("episodes", T::Int, D::Value("12"), "episodes, a recording each: 1 to 100000"),
    ParamDecl::new("seed", T::Int, D::Value("0"), "seeds the random streams (episode k depends only on the world, the seed and k)"),
    ParamDecl::new("format", T::Text, D::Value("\"mcap\""), "the recordings' format: mcap, ros1, ros2-db3 or ros2-mcap"),
];

#[derive(Debug)]
pub(super) struct SynthConfig {
    options: SynthOptions,
}

impl SynthConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        Params::new(params, "synth", PARAMS)?;
        let worlds = || synth::worlds().iter().map(|w| w.name()).collect::<Vec<_>>().join(", ");
        let formats = || Format::ALL.iter().map(|f| f.name()).collect::<Vec<_>>().join(", ");
        let mut opts = SynthOptions {
            world: String::new(),
            episodes: 12,
            seed: 0,
            format: Format::Mcap,
        };
        for (k, v) in params {
            match (k.as_str(), v) {
                ("world", toml::Value::String(s)) => opts.world = s.clone(),
                ("world", _) => return Err(format!("param `world` must be a world's name: one of {}", worlds()).into()),
                ("episodes", toml::Value::Integer(n)) if *n >= 1 && *n as u64 <= synth::MAX_EPISODES => {
                    opts.episodes = *n as u64
                }
                ("episodes", _) => {
                    return Err(format!(
                        "param `episodes` must be a whole number from 1 to {}",
                        synth::MAX_EPISODES
                    )
                    .into())
                }
                ("seed", toml::Value::Integer(n)) if *n >= 0 => opts.seed = *n as u64,
                ("seed", _) => return Err("param `seed` must be a whole number ≥ 0".into()),
                ("format", toml::Value::String(s)) => {
                    opts.format = Format::parse(s).map_err(|e| format!("param `format`: {e}"))?
                }
                ("format", _) => return Err(format!("param `format` must be one of {}", formats()).into()),
                // No other param gets past `Params::new`.
                _ => {}
            }
        }
        if opts.world.is_empty() {
            return Err(format!("param `world` is needed: one of {}", worlds()).into());
        }
        synth::check(&opts).map_err(|e| format!("param `world`: {e}"))?;
        Ok(SynthConfig { options: opts })
    }
}

impl Stage for Synth {
    fn kind(&self) -> &'static str {
        "synth"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "simulated expert demonstrations (params world, episodes, seed, format) → one recording per episode + map.toml in the out directory"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "none: the output depends only on the params",
            outs: "one directory: a recording per episode + map.toml (for `ingest` with `map`)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        SynthConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory the recordings and map.toml are written to".into());
        }
        if !spec.deps.is_empty() {
            return Err("takes no deps: its output depends only on its params".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let opts = SynthConfig::from_params(ctx.params)?.options;
        ctx.progress.set_total(opts.episodes);
        synth::synthesize(&opts, &ctx.outs[0], &|_, _| ctx.progress.advance(1)).stage_err()?;
        Ok(())
    }
}
