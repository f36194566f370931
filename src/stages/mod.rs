//! Stage kinds: thin adapters that read tables, call the library, and write outputs.
//! Adding a kind = one file here and one line in [`registry`].

mod command;
mod dbsoc;
mod demos;
mod feature_expectations;
mod gbr;
mod ingest;
mod irl;
mod irlf_experiment;
mod mdp;
mod params;
mod plot;
mod rlt;
mod rlt_costmap;
mod rlt_data;
mod rlt_experiment;
mod scatter;
pub mod social_data;
mod stats;
mod synth;
mod tabular;
mod taco;
mod taco_claims;
mod taco_data;
mod taco_eval;
mod taco_model;

use lfdpipe_pipeline::Registry;

/// Every built-in stage kind.
pub fn registry() -> Registry {
    let mut r = Registry::new();
    r.register(Box::new(command::Command));
    r.register(Box::new(dbsoc::Dbsoc));
    r.register(Box::new(demos::Demos));
    r.register(Box::new(feature_expectations::FeatureExpectations));
    r.register(Box::new(gbr::Gbr));
    r.register(Box::new(ingest::Ingest));
    r.register(Box::new(irl::Irl));
    r.register(Box::new(irlf_experiment::IrlfExperiment));
    r.register(Box::new(mdp::MdpStage));
    r.register(Box::new(plot::Plot));
    r.register(Box::new(rlt::Rlt));
    r.register(Box::new(rlt_costmap::RltCostmap));
    r.register(Box::new(rlt_experiment::RltExperiment));
    r.register(Box::new(scatter::Scatter));
    r.register(Box::new(stats::Stats));
    r.register(Box::new(synth::Synth));
    r.register(Box::new(taco::Taco));
    r.register(Box::new(taco_claims::TacoClaims));
    r.register(Box::new(taco_eval::TacoEval));
    r
}
