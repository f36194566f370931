//! `kind = "demos"`: successful and failed demonstrations of a tabular world's scenario,
//! sampled from the maximum causal entropy experts for w^D* and w^F*, written as trajectory
//! tables (frames.parquet: the state variables and the action index; episodes.parquet: label
//! success or failure) in the one out directory.

use super::params::Params;
use crate::data::tabular::{scenario, world};
use lfdpipe_algo::mdp::{sample_trajectory, soft_value_iteration};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_sim::tabular::mdp_of;
use lfdpipe_table::{write_episodes, Episode, Frames, Label};
use rand::Rng;

pub struct Demos;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("world", T::Text, D::Required, "the tabular world: irlf-gridworld or factory"),
    ParamDecl::new("scenario", T::Text, D::Required, "the world's scenario, whose experts demonstrate: contrasting, overlapping, complementary (irlf-gridworld) or factory"),
    ParamDecl::new("success", T::Int, D::Value("20"), "successful demonstrations, by the maximum causal entropy expert for w^D*"),
    ParamDecl::new("failure", T::Int, D::Value("20"), "failed demonstrations, by the expert for w^F*"),
    ParamDecl::new("horizon", T::Int, D::Value("15"), "the experts' horizon: steps per demonstration (at least 1)"),
    ParamDecl::new("discount", T::Number, D::Value("0.9"), "the experts' discount factor"),
    ParamDecl::new("seed", T::Int, D::Value("0"), "seeds the start states and the sampled actions (one stream per label)"),
];

#[derive(Debug)]
pub(super) struct DemosConfig {
    world: String,
    scenario: String,
    success: usize,
    failure: usize,
    horizon: usize,
    discount: f64,
    seed: u64,
}

impl DemosConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "demos", PARAMS)?;
        let s = DemosConfig {
            world: p.string("world", None)?,
            scenario: p.string("scenario", None)?,
            success: p.usize("success", 20)?,
            failure: p.usize("failure", 20)?,
            horizon: p.usize("horizon", 15)?,
            discount: p.f64("discount", 0.9)?,
            seed: p.u64("seed", 0)?,
        };
        world(&s.world)?;
        scenario(&s.world, &s.scenario)?;
        if s.success + s.failure == 0 || s.horizon == 0 {
            return Err("params `success` + `failure` and `horizon` must be at least 1".into());
        }
        Ok(s)
    }
}

impl Stage for Demos {
    fn kind(&self) -> &'static str {
        "demos"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "demonstrations of a tabular world (irlf-gridworld, factory) by its scenario's experts → frames.parquet + episodes.parquet (labels success/failure)"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "none: the demonstrations come from the world's model",
            outs: "one directory: frames.parquet (the state variables, the action index) and episodes.parquet (label success or failure)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        DemosConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory for frames.parquet and episodes.parquet".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = DemosConfig::from_params(ctx.params)?;
        let w = world(&s.world)?;
        let sc = scenario(&s.world, &s.scenario)?;
        let mdp = mdp_of(&w).stage_err()?;
        let mut frames = Frames {
            fps: 1.0,
            state_names: w.state_vars.iter().map(|(n, _)| n.to_string()).collect(),
            action_names: vec!["action".into()],
            ..Default::default()
        };
        let mut episodes = Vec::new();
        let source = format!("{}:{}", s.world, s.scenario);
        for (label, weights, count) in [
            (Label::Success, &sc.w_success, s.success),
            (Label::Failure, &sc.w_failure, s.failure),
        ] {
            let expert =
                soft_value_iteration(&mdp, &mdp.reward(weights).stage_err()?, s.horizon, s.discount).stage_err()?;
            // One stream per label, so adding failures never changes the successes.
            let mut rng = lfdpipe_sim::episode_rng(s.seed, label as u64);
            for _ in 0..count {
                let s0 = rng.random_range(0..w.n_states);
                let trajectory = sample_trajectory(&mdp, &expert, s0, &mut rng).stage_err()?;
                let index = episodes.len() as i64;
                let from = frames.len() as i64;
                for (t, &(state, action)) in trajectory.iter().enumerate() {
                    let vars: Vec<f32> = w.decode(state).iter().map(|&v| v as f32).collect();
                    frames.push(index, t as i64, t as i64 * 1_000_000_000, &vars, &[action as f32]);
                }
                episodes.push(Episode {
                    episode_index: index,
                    source: source.clone(),
                    source_blake3: String::new(),
                    label,
                    sketch: Vec::new(),
                    length: trajectory.len() as i64,
                    dataset_from_index: from,
                    dataset_to_index: frames.len() as i64,
                    t_start_ns: 0,
                    t_end_ns: (trajectory.len() as i64 - 1) * 1_000_000_000,
                });
            }
        }
        let out = &ctx.outs[0];
        std::fs::create_dir_all(out).in_file(out)?;
        frames.write(&out.join("frames.parquet")).stage_err()?;
        write_episodes(&out.join("episodes.parquet"), &episodes).stage_err()?;
        Ok(())
    }
}
