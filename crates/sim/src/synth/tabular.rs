//! IRLF demonstrations as recordings: the IRLF gridworld's three scenarios and Factory.
//! Episode k is a successful demonstration (the maximum causal entropy expert for w^D*) when
//! k is even and a failed one (the expert for w^F*) when k is odd, from a uniformly drawn
//! initial state, horizon 15, discount 0.9. One step per second, at
//! `t = 2026-01-01T00:00:00Z + k·1000 s + j s`:
//!
//! | topic | type | content |
//! | --- | --- | --- |
//! | `/irlf/state` | lfdpipe_msgs/GridState or FactoryState | `index` (the state index), `vars` (the state variables) |
//! | `/irlf/action` | lfdpipe_msgs/DiscreteAction | `index`, `name` of the action taken at step j |
//! | `/irlf/outcome` | std_msgs/String | once, at the last step: `success` or `failure` |

use super::{Episode, Stamped, TopicDecl, World};
use crate::tabular::mdp_of;
use crate::tabular::{Scenario, TabularWorld};
use crate::Result;
use crate::{factory, gridworld};
use lfdpipe_algo::mdp::{sample_trajectory, soft_value_iteration, Mdp, SoftPolicy};
use lfdpipe_formats::Value;
use rand::Rng;
use std::sync::Mutex;
use std::sync::OnceLock;

pub const HORIZON: usize = 15;
pub const DISCOUNT: f64 = 0.9;
const EPOCH_S: i64 = super::navworld::EPOCH_S;
const SPACING_S: i64 = super::navworld::EPISODE_SPACING_S;

/// A world, its MDP, and its successful and failed experts' policies.
type Experts = (TabularWorld, Mdp, SoftPolicy, SoftPolicy);

/// A tabular world with one scenario, as a synth world.
pub struct TabularSynth {
    name: &'static str,
    summary: &'static str,
    world: fn() -> TabularWorld,
    scenario: fn() -> Scenario,
    state_type: &'static str,
    /// The world's MDP and its two experts, built on first use.
    experts: OnceLock<Experts>,
    /// Held while the experts are built, so that they are built once (an error is not kept:
    /// the next call builds again and gives it again).
    building: Mutex<()>,
}

fn grid(name: &'static str) -> Scenario {
    gridworld::scenario(name).unwrap_or_else(|e| unreachable!("a named scenario: {e}"))
}

pub static GRID_CONTRASTING: TabularSynth = TabularSynth {
    name: "irlf-gridworld-contrasting",
    summary: "IRLF gridworld (thesis §3.3.1), contrasting scenario: even episodes succeed (w^D* avoid_reach), odd ones fail (w^F* obstacle2)",
    world: gridworld::world,
    scenario: || grid("contrasting"),
    state_type: "lfdpipe_msgs/GridState",
    experts: OnceLock::new(),
    building: Mutex::new(()),
};

pub static GRID_OVERLAPPING: TabularSynth = TabularSynth {
    name: "irlf-gridworld-overlapping",
    summary: "IRLF gridworld, overlapping scenario (w^D* avoid_reach, w^F* obstacle2_reach)",
    world: gridworld::world,
    scenario: || grid("overlapping"),
    state_type: "lfdpipe_msgs/GridState",
    experts: OnceLock::new(),
    building: Mutex::new(()),
};

pub static GRID_COMPLEMENTARY: TabularSynth = TabularSynth {
    name: "irlf-gridworld-complementary",
    summary: "IRLF gridworld, complementary scenario (w^D* target, w^F* obstacle2)",
    world: gridworld::world,
    scenario: || grid("complementary"),
    state_type: "lfdpipe_msgs/GridState",
    experts: OnceLock::new(),
    building: Mutex::new(()),
};

pub static FACTORY: TabularSynth = TabularSynth {
    name: "factory",
    summary: "Factory (thesis §3.3.2): even episodes succeed (w^D*), odd ones fail (w^F*)",
    world: factory::world,
    scenario: factory::scenario,
    state_type: "lfdpipe_msgs/FactoryState",
    experts: OnceLock::new(),
    building: Mutex::new(()),
};

const STATE: usize = 0;
const ACTION: usize = 1;
const OUTCOME: usize = 2;

impl TabularSynth {
    fn experts(&self) -> Result<&Experts> {
        if let Some(built) = self.experts.get() {
            return Ok(built);
        }
        let _one_at_a_time = self.building.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        if let Some(built) = self.experts.get() {
            return Ok(built);
        }
        let w = (self.world)();
        let sc = (self.scenario)();
        let mdp = mdp_of(&w)?;
        let plan = |weights: &[f64]| soft_value_iteration(&mdp, &mdp.reward(weights)?, HORIZON, DISCOUNT);
        let (d, f) = (plan(&sc.w_success)?, plan(&sc.w_failure)?);
        Ok(self.experts.get_or_init(|| (w, mdp, d, f)))
    }

    /// The (state, action) steps of episode `k` and whether it is a success.
    pub fn demonstration(&self, seed: u64, k: u64) -> Result<(Vec<(usize, usize)>, bool)> {
        let (w, mdp, d, f) = self.experts()?;
        let success = k.is_multiple_of(2);
        let mut rng = crate::episode_rng(seed, k);
        let s0 = rng.random_range(0..w.n_states);
        let steps = sample_trajectory(mdp, if success { d } else { f }, s0, &mut rng)?;
        Ok((steps, success))
    }

    fn topics(&self) -> Vec<TopicDecl> {
        vec![
            TopicDecl {
                topic: "/irlf/state",
                type_name: self.state_type,
            },
            TopicDecl {
                topic: "/irlf/action",
                type_name: "lfdpipe_msgs/DiscreteAction",
            },
            TopicDecl {
                topic: "/irlf/outcome",
                type_name: "std_msgs/String",
            },
        ]
    }
}

fn header(seq: usize, t: i64) -> Value {
    Value::Header {
        seq: seq as u32,
        stamp_ns: t,
        frame_id: "world".into(),
    }
}

impl World for TabularSynth {
    fn name(&self) -> &'static str {
        self.name
    }
    fn summary(&self) -> &'static str {
        self.summary
    }
    fn episode(&self, seed: u64, episode: u64) -> Episode {
        // The worlds and scenarios are fixed and valid, so planning cannot fail.
        let (steps, success) = self
            .demonstration(seed, episode)
            .unwrap_or_else(|e| unreachable!("the built-in tabular worlds plan: {e}"));
        let (w, ..) = self.experts().unwrap_or_else(|e| unreachable!("{e}"));
        let t0 = (EPOCH_S + episode as i64 * SPACING_S) * 1_000_000_000;
        let mut messages = Vec::new();
        for (j, &(s, a)) in steps.iter().enumerate() {
            let t = t0 + j as i64 * 1_000_000_000;
            let vars = w.decode(s).iter().map(|&v| v as f64).collect();
            messages.push(Stamped {
                topic: STATE,
                time_ns: t,
                msg: Value::Msg(vec![header(j, t), Value::U32(s as u32), Value::F64Array(vars)]),
            });
            messages.push(Stamped {
                topic: ACTION,
                time_ns: t,
                msg: Value::Msg(vec![
                    header(j, t),
                    Value::U32(a as u32),
                    Value::Str(w.action_names[a].into()),
                ]),
            });
            if j + 1 == steps.len() {
                let outcome = if success { "success" } else { "failure" };
                messages.push(Stamped {
                    topic: OUTCOME,
                    time_ns: t,
                    msg: Value::Msg(vec![Value::Str(outcome.into())]),
                });
            }
        }
        Episode {
            topics: self.topics(),
            messages,
        }
    }
    fn map_toml(&self) -> String {
        let (w, ..) = self.experts().unwrap_or_else(|e| unreachable!("{e}"));
        let vars: Vec<String> = (0..w.state_vars.len()).map(|i| format!("\"vars[{i}]\"")).collect();
        let names: Vec<String> = w.state_vars.iter().map(|(n, _)| format!("\"{n}\"")).collect();
        format!(
            "# How `lfdpipe ingest --map` turns lfdpipe synth {} recordings into trajectories:\n\
             # observation.state = the state variables, action = the action index.\n\
             fps = 1\nclock = \"log_time\"\nalign = \"asof\"\nmax_staleness = 1.5\n\
             state_names = [{}]\naction_names = [\"action\"]\n\
             [state]\n\"/irlf/state\" = [{}]\n[action]\n\"/irlf/action\" = [\"index\"]\n\
             [episode]\nsplit = \"recording\"\nlabel = {{ topic = \"/irlf/outcome\", field = \"data\" }}\n",
            self.name,
            names.join(", "),
            vars.join(", ")
        )
    }
}
