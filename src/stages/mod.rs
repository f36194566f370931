//! Stage kinds: thin adapters that read tables (through [`crate::data`]), call the library, and
//! write outputs.
//! Adding a kind = one file here and one line in [`registry`].

mod bc;
mod command;
mod dbsoc;
mod demos;
mod feature_expectations;
mod gbr;
mod ingest;
mod irl;
mod irlf_experiment;
pub(crate) mod lerobot;
mod mdp;
mod params;
mod plot;
pub(crate) mod predict;
pub(crate) mod predict_irl;
mod rlt;
mod rlt_costmap;
mod rlt_experiment;
mod scatter;
mod stats;
mod synth;
mod taco;
mod taco_claims;
mod taco_eval;
mod taco_offline_eval;

use crate::experiments::ExperimentError;
use lfdpipe_pipeline::{Registry, StageError};

/// Every built-in stage kind.
pub fn registry() -> Registry {
    let mut r = Registry::new();
    r.register(Box::new(bc::Bc));
    r.register(Box::new(command::Command));
    r.register(Box::new(dbsoc::Dbsoc));
    r.register(Box::new(demos::Demos));
    r.register(Box::new(feature_expectations::FeatureExpectations));
    r.register(Box::new(gbr::Gbr));
    r.register(Box::new(ingest::Ingest));
    r.register(Box::new(irl::Irl));
    r.register(Box::new(irlf_experiment::IrlfExperiment));
    r.register(Box::new(lerobot::LeRobot));
    r.register(Box::new(mdp::MdpStage));
    r.register(Box::new(plot::Plot));
    r.register(Box::new(predict::Predict));
    r.register(Box::new(rlt::Rlt));
    r.register(Box::new(rlt_costmap::RltCostmap));
    r.register(Box::new(rlt_experiment::RltExperiment));
    r.register(Box::new(scatter::Scatter));
    r.register(Box::new(stats::Stats));
    r.register(Box::new(synth::Synth));
    r.register(Box::new(taco::Taco));
    r.register(Box::new(taco_claims::TacoClaims));
    r.register(Box::new(taco_eval::TacoEval));
    r.register(Box::new(taco_offline_eval::TacoOfflineEval));
    r
}

/// A stage that runs an experiment fails with the experiment's error as its cause, shown as it.
/// Settings out of range and data that does not fit the experiment are refusals (the run exits
/// 2): rerunning cannot help, the pipeline or the data must change.
impl From<ExperimentError> for StageError {
    fn from(e: ExperimentError) -> Self {
        use lfdpipe_algo::AlgoError;
        let refused = matches!(
            e,
            ExperimentError::Config(_)
                | ExperimentError::Input(_)
                | ExperimentError::Algo(AlgoError::Config(_) | AlgoError::Input(_))
        );
        let error = StageError::caused_by(e);
        if refused {
            error.refusal()
        } else {
            error
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfdpipe_pipeline::StageError;
    use lfdpipe_pipeline::{ParamDefault, StageResultExt};
    use std::collections::BTreeSet;

    /// A kind's params parsed into its config, as Debug text (`command` has none: it takes any).
    fn config_of(kind: &str, params: &toml::Table) -> Result<String, StageError> {
        fn debug(c: impl std::fmt::Debug) -> String {
            format!("{c:?}")
        }
        Ok(match kind {
            "command" => String::new(),
            "bc" => debug(bc::BcConfig::from_params(params)?),
            "predict" => {
                params::Params::new(params, "predict", &[])?;
                String::new()
            }
            "dbsoc" => debug(dbsoc::DbsocConfig::from_params(params)?),
            "demos" => debug(demos::DemosConfig::from_params(params)?),
            "feature-expectations" => debug(feature_expectations::FeatureExpectationsConfig::from_params(params)?),
            "gbr" => debug(gbr::GbrConfig::from_params(params)?),
            "ingest" => debug(ingest::IngestConfig::from_params(params)?),
            "irl" => debug(irl::IrlConfig::from_params(params)?),
            "irlf-experiment" => debug(irlf_experiment::IrlfExperimentConfig::from_params(params)?),
            "lerobot" => debug(lerobot::options(params)?),
            "mdp" => debug(mdp::MdpConfig::from_params(params)?),
            "plot" => debug(plot::PlotConfig::from_params(params)?),
            "rlt" => debug(rlt::RltConfig::from_params(params)?),
            "rlt-costmap" => debug(rlt_costmap::RltCostmapConfig::from_params(params)?),
            "rlt-experiment" => debug(rlt_experiment::RltExperimentConfig::from_params(params)?),
            "scatter" => debug(scatter::ScatterConfig::from_params(params)?),
            "stats" => debug(stats::StatsConfig::from_params(params)?),
            "synth" => debug(synth::SynthConfig::from_params(params)?),
            "taco" => debug(taco::TacoConfig::from_params(params)?),
            "taco-claims" => debug(taco_claims::TacoClaimsConfig::from_params(params)?),
            "taco-eval" => debug(taco_eval::TacoEvalConfig::from_params(params)?),
            "taco-offline-eval" => debug(taco_offline_eval::TacoOfflineEvalConfig::from_params(params)?),
            other => panic!("no config for kind `{other}`: add it to config_of and examples"),
        })
    }

    /// Valid params of each kind; together they give every declared param (non-default values).
    fn examples(kind: &str) -> &'static [&'static str] {
        match kind {
            "command" => &["", "word = \"hi\"\nrows = 3"],
            "bc" => &[
                "model = \"gbr\"",
                "model = \"gbr\"\ninputs = [\"observation.state\", \"observation.goal\"]\nhistory = 3\ntest_fraction = 0.3\n\
                 validation_fraction = 0.2\nsplit_seed = 2\nearly_stopping_patience = 5\nseed = 1\nlearning_rate = 0.2\n\
                 iterations = 10\nmax_depth = 3\nmin_leaf_size = 5\nsubsample = 0.8\nl2 = 1.0",
                "model = \"mlp\"\nhidden = [8, 8]\nactivation = \"tanh\"\nepochs = 3\nbatch_size = 16\nweight_decay = 0.1",
                "model = \"lstm\"\nbptt = 5\ntrain_episodes = [0, 1]\nvalidation_episodes = [2]\ntest_episodes = [3]",
            ],
            "dbsoc" => &[
                "task = \"group\"",
                "variant = \"lstm\"\ntask = \"follow\"\nseed = 2\nsplit_seed = 1\ntest_fraction = 0.25\nepochs = 2\n\
                 batch = 4\nchunk = 5\nlearning_rate = 0.01\nweight_decay = 0.1\nhidden = [8, 4]\nfilters = 2\n\
                 x_min = -2.0\nx_max = 4.0\ny_max = 3\ncell = 0.5\npeople = 2",
            ],
            "demos" => &[
                "world = \"factory\"\nscenario = \"factory\"",
                "world = \"irlf-gridworld\"\nscenario = \"contrasting\"\nsuccess = 3\nfailure = 2\nhorizon = 5\n\
                 discount = 0.8\nseed = 1",
            ],
            "feature-expectations" => &["", "discount = 0.9\nhorizon = 10\ntest_fraction = 0.25\nsplit_seed = 3"],
            "gbr" => &[
                "task = \"group\"",
                "task = \"follow\"\nk = 2\nt = 3\ntest_fraction = 0.3\nsplit_seed = 1\niterations = 10\n\
                 learning_rate = 0.2\nmax_depth = 3\nmin_leaf_size = 5\nsubsample = 0.8\nl2 = 1.0\nseed = 2",
            ],
            "ingest" => &[
                "",
                "topics = [\"/odom\"]\nrecover = true",
                "undecodable = \"raw\"",
                "map = \"map.toml\"\nraw = true",
            ],
            "irl" => &[
                "",
                "method = \"irlf\"\nlearning_rate = 0.1\niterations = 5\nseed = 1\nhorizon = 10\ndiscount = 0.9\n\
                 lambda = 2.0\nlambda_decay = 0.9\nlambda_min = 1.0\ninit_scale = 0.5\ntolerance = 0.001\n\
                 step = \"fixed\"\nworld = \"irlf-gridworld\"\nscenario = \"contrasting\"\nheatmap = [\"rx\", \"ry\"]",
            ],
            "irlf-experiment" => &[
                "world = \"factory\"",
                "world = \"irlf-gridworld\"\nscenarios = [\"contrasting\"]\nmethods = [\"irl\"]\nruns = 2\n\
                 iterations = 3\ntrain_states_d = [1, 2]\ntrain_states_f = 1\ndemos_per_state = 2\nhorizon = 5\n\
                 discount = 0.9\nlearning_rate = 0.1\nlambda0 = 4.0\nlambda_decay = 0.9\nlambda_min = 1.0\n\
                 lambda_fixed = 1.5\ninit_scale = 0.5\nseed = 3",
            ],
            "mdp" => &[
                "world = \"irlf-gridworld\"",
                "state_edges = [[0.5, 1.5], [0.0]]\naction_edges = [[0.5]]\nprior = 0.5\nstate_names = [\"x\", \"y\"]\n\
                 features = [\"onehot:x\", \"centre:y\", \"column:observation.goal[0]\"]",
            ],
            "lerobot" => &["", "robot_type = \"so100\"\non_gap = \"refuse\""],
            "predict" => &[""],
            "plot" => &[
                "y = \"v_d_test\"",
                "x = \"budget\"\ny = [\"a\", \"b\"]\npanel = \"scenario\"\ngroup = \"robot\"\nby = \"budget\"\n\
                 last = \"iteration\"\nlog_x = true\nexclude = [\"expert\"]\ntitle = \"T\"\nlabels = { a = \"A\" }",
            ],
            "rlt" => &[
                "method = \"rlt\"\nscenario = \"unknown-weights\"",
                "method = \"mmp\"\nrobot = \"holonomic\"\nscenario = \"unknown-weights-and-features\"\nbudget = 0.4\n\
                 train = 3\nsplits = 2\niterations = 2\nlambda = 5.0\ndelta = 0.1\nmargin_scale = 0.0\n\
                 margin_radius = 1.0\nseed = 4",
                "method = \"rlt\"\npeople_column = \"observation.humans\"\ngoal_column = \"observation.nav_goal\"\n\
                 grid_column = \"observation.map_data\"\ngrid_info_column = \"observation.map_info\"\n\
                 grid_unknown = \"free\"\nclearance = 0.2",
            ],
            "rlt-costmap" => &["", "run = 1\nepisode = 3\ncells = 40"],
            "rlt-experiment" => &[
                "",
                "robot = \"holonomic\"\nscenarios = [\"unknown-weights-and-features\"]\nmethods = [\"rlt\", \"mmp\"]\n\
                 rrt_vertices = [100, 200]\ngrid_resolutions = [0.4]\ndemos = 12\ndemo_vertices = 500\ntrain = 3\n\
                 splits = 2\niterations = 2\nlambda = 5.0\ndelta = 0.1\nmargin_scale = 0.2\nmargin_radius = 0.3\n\
                 seed = 1",
                "robot = \"unicycle\"",
            ],
            "scatter" => &[
                "",
                "methods = [\"a\"]\noutputs = [\"v\"]\nsplit = \"all\"\nmax_points = 10\ntitle = \"T\"",
            ],
            "stats" => &["", "columns = [\"action\"]"],
            "synth" => &[
                "world = \"navworld\"",
                "world = \"navworld\"\nepisodes = 3\nseed = 2\nformat = \"ros1\"",
            ],
            "taco" => &[
                "method = \"taco\"",
                "method = \"ctc-bc-gru\"\nepisodes = 5\nseed = 2\ndecode = \"viterbi\"\nepochs = 3\nbatch = 2\n\
                 learning_rate = 0.01\nhidden = [8]\nstop_hidden = [4]\nnonlinearity = \"tanh\"\naction_scale = 0.1\n\
                 stop_dropout = 0.0\nctc_hidden = 6\nctc_epochs = 2",
            ],
            "taco-claims" => &["", "close = 0.05"],
            "taco-eval" => &[
                "",
                "world = \"navworld\"\nrollouts = 12\nzero_shot_length = 3\nseed = 2\ndecode = \"viterbi\"",
            ],
            "taco-offline-eval" => &["", "decode = \"viterbi\"\ntolerance = 2"],
            other => panic!("no examples for kind `{other}`: add them"),
        }
    }

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).unwrap_or_else(|e| panic!("{text}: {e}"))
    }

    #[test]
    fn every_kind_accepts_exactly_its_declared_params() {
        for stage in registry().kinds() {
            let kind = stage.kind();
            let decls = stage.params();
            let declared: BTreeSet<&str> = decls.iter().map(|d| d.name).collect();
            assert_eq!(declared.len(), decls.len(), "{kind}: a param is declared twice");
            let mut given = BTreeSet::new();
            for text in examples(kind) {
                let t = table(text);
                if let Err(e) = config_of(kind, &t) {
                    panic!("{kind}: {text:?} is refused: {e}");
                }
                given.extend(t.keys().cloned());
            }
            if let Some(words) = stage.doc().other_params {
                assert!(decls.is_empty(), "{kind} takes any params ({words}) and declares some");
                continue;
            }
            // The examples give every declared param and no other: each declared one is accepted.
            let given: BTreeSet<&str> = given.iter().map(String::as_str).collect();
            assert_eq!(
                given, declared,
                "{kind}: the examples' params are not the declared ones"
            );
            // An undeclared one is refused, naming every declared one.
            let mut t = table(examples(kind)[0]);
            t.insert("nosuch".into(), toml::Value::Integer(1));
            let e = config_of(kind, &t).expect_err(kind);
            let known: Vec<String> = decls.iter().map(|d| format!("`{}`", d.name)).collect();
            assert_eq!(
                e.to_string(),
                format!("unknown param `nosuch`; the {kind} stage takes {}", known.join(", "))
            );
            assert_eq!(e.param(), Some("nosuch"));
        }
    }

    /// A declared `default = VALUE` is what the kind takes when the param is not given.
    #[test]
    fn declared_defaults_are_the_defaults_taken() {
        for stage in registry().kinds() {
            let kind = stage.kind();
            for d in stage.params() {
                let ParamDefault::Value(text) = d.default else {
                    continue;
                };
                let value = d
                    .default
                    .toml()
                    .unwrap_or_else(|| panic!("{kind}.{}: default `{text}` is not TOML", d.name));
                let all = examples(kind);
                let base = all.iter().find(|e| table(e).contains_key(d.name)).unwrap_or(&all[0]);
                let mut without = table(base);
                without.remove(d.name);
                let mut with = without.clone();
                with.insert(d.name.into(), value);
                let (a, b) = (config_of(kind, &without), config_of(kind, &with));
                assert_eq!(
                    a.map_err(|e| e.to_string()),
                    b.map_err(|e| e.to_string()),
                    "{kind}.{}: the declared default {text} is not the one taken",
                    d.name
                );
            }
        }
    }

    #[test]
    fn every_kind_documents_its_deps_outs_and_params() {
        for stage in registry().kinds() {
            let doc = stage.doc();
            assert!(!doc.deps.is_empty() && !doc.outs.is_empty(), "{}", stage.kind());
            for d in stage.params() {
                assert!(
                    !d.meaning.is_empty() && !d.meaning.contains('\n'),
                    "{}.{}",
                    stage.kind(),
                    d.name
                );
            }
        }
        // The synth stage's range of `episodes` is the simulator's.
        let synth = registry().get("synth").map(|s| s.params()).unwrap_or_default();
        let episodes = synth.iter().find(|d| d.name == "episodes").map(|d| d.meaning);
        assert!(episodes.is_some_and(|m| m.contains(&lfdpipe_sim::synth::MAX_EPISODES.to_string())));
    }

    #[test]
    fn a_params_type_error_says_which_param() {
        let e = config_of(
            "demos",
            &table("world = \"factory\"\nscenario = \"factory\"\nhorizon = -1"),
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "param `horizon` of the demos stage must be a non-negative integer, e.g. horizon = 15"
        );
        assert_eq!(e.param(), Some("horizon"));
        let e = config_of("mdp", &table("")).unwrap_err();
        assert!(e.to_string().starts_with("needs `world`"), "{e}");
    }

    #[test]
    fn stage_errors_display_their_context_once_and_keep_their_cause() {
        let e = StageError::new("must be at least 1").with_param("runs");
        assert_eq!(
            (e.to_string().as_str(), e.param()),
            ("param `runs`: must be at least 1", Some("runs"))
        );
        let e = StageError::new("param `runs` must be at least 1").with_param("runs");
        assert_eq!(e.to_string(), "param `runs` must be at least 1");
        // A cause is displayed as it is, and kept.
        let io = || Err::<(), _>(std::io::Error::new(std::io::ErrorKind::NotFound, "gone"));
        let e = io().stage_err().unwrap_err();
        assert_eq!(e.to_string(), "gone");
        assert_eq!(
            e.downcast_ref::<std::io::Error>().map(|e| e.kind()),
            Some(std::io::ErrorKind::NotFound)
        );
        assert!(
            std::error::Error::source(&e).is_none(),
            "the cause's text is in Display, not again in source"
        );
        // A file, once.
        let e = io().in_file("out/a.parquet").unwrap_err();
        assert_eq!(e.to_string(), "out/a.parquet: gone");
        assert_eq!(e.file(), Some(std::path::Path::new("out/a.parquet")));
        let e = Err::<(), _>("out/a.parquet: no rows".to_string())
            .in_file("out/a.parquet")
            .unwrap_err();
        assert_eq!(e.to_string(), "out/a.parquet: no rows");
        let e = Err::<(), _>("out/a.parquet.tmp: no rows".to_string())
            .in_file("out/a.parquet")
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "out/a.parquet: out/a.parquet.tmp: no rows",
            "a longer path is another file"
        );
        assert_eq!(
            StageError::new("no such column").with_file("o").to_string(),
            "o: no such column"
        );
        // Words in front of a cause; contexts nest, the outer one first.
        let e = io()
            .map_err(|e| StageError::caused_by(e).context("cannot start `sh`"))
            .unwrap_err();
        assert_eq!(e.to_string(), "cannot start `sh`: gone");
        assert!(e.downcast_ref::<std::io::Error>().is_some());
        let e = io().in_file("inner.parquet").unwrap_err().with_file("outer");
        assert_eq!(e.to_string(), "outer: inner.parquet: gone");
        assert!(e.downcast_ref::<std::io::Error>().is_some());
        // A StageError is not wrapped again; strings still convert.
        let e = StageError::caused_by(StageError::new("x").with_param("p"));
        assert_eq!((e.to_string().as_str(), e.param()), ("param `p`: x", Some("p")));
        let e: StageError = "plain words".into();
        assert_eq!(
            (e.to_string().as_str(), e.message()),
            ("plain words", Some("plain words"))
        );
        let e: StageError = String::from("owned words").into();
        assert_eq!(e.to_string(), "owned words");
    }

    #[test]
    fn an_unknown_kind_is_named_with_the_known_ones() {
        let e = registry().lookup("nosuch").err().unwrap_or_default();
        assert!(
            e.starts_with("unknown kind `nosuch`; known kinds: bc, command, dbsoc,"),
            "{e}"
        );
        assert!(registry().lookup("mdp").is_ok());
    }
}
