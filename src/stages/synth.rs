//! `kind = "synth"`: simulated expert demonstrations as recordings plus `map.toml` in the one
//! out directory, as `lfdpipe synth`. Params: `world`, `episodes`, `seed`, `format`.

use lfdpipe_formats::record::Format;
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_sim::synth::{self, SynthOptions};

pub struct Synth;

fn options(params: &toml::Table) -> Result<SynthOptions, String> {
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
            ("world", _) => return Err(format!("param `world` must be a world's name: one of {}", worlds())),
            ("episodes", toml::Value::Integer(n)) if *n >= 1 && *n as u64 <= synth::MAX_EPISODES => {
                opts.episodes = *n as u64
            }
            ("episodes", _) => {
                return Err(format!(
                    "param `episodes` must be a whole number from 1 to {}",
                    synth::MAX_EPISODES
                ))
            }
            ("seed", toml::Value::Integer(n)) if *n >= 0 => opts.seed = *n as u64,
            ("seed", _) => return Err("param `seed` must be a whole number ≥ 0".into()),
            ("format", toml::Value::String(s)) => {
                opts.format = Format::parse(s).map_err(|e| format!("param `format`: {e}"))?
            }
            ("format", _) => return Err(format!("param `format` must be one of {}", formats())),
            (other, _) => {
                return Err(format!(
                    "unknown param `{other}`; the synth stage takes `world`, `episodes`, `seed` and `format`"
                ))
            }
        }
    }
    if opts.world.is_empty() {
        return Err(format!("param `world` is needed: one of {}", worlds()));
    }
    synth::check(&opts).map_err(|e| format!("param `world`: {e}"))?;
    Ok(opts)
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

    fn check(&self, spec: &StageSpec) -> Result<(), String> {
        options(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory the recordings and map.toml are written to".into());
        }
        if !spec.deps.is_empty() {
            return Err("takes no deps: its output depends only on its params".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let opts = options(ctx.params)?;
        ctx.progress.set_total(opts.episodes);
        synth::synthesize(&opts, &ctx.outs[0], &|_, _| ctx.progress.advance(1))?;
        Ok(())
    }
}
