//! The command line: parses, calls the library, prints. No logic of its own.

mod print;
mod tf_tree;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use lfdpipe_pipeline::Dag;
use lfdpipe_pipeline::PipelineSpec;
use lfdpipe_pipeline::{self as runner, PipelineError, RunOptions};
use lfdpipe_table::{inspect_table, is_parquet, tables};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

const ABOUT: &str = "lfdpipe turns recorded robot demonstrations into Parquet trajectory tables and learns from them.";

const LONG_ABOUT: &str = "\
lfdpipe turns recorded robot demonstrations (MCAP, ROS bags) into clean Parquet trajectory
tables, and learns from them with the algorithms of 'Detaching the strings' (TACO, IRLF,
RLT*, DBSoC).

Work is described in a pipeline file: stages with a kind, deps, params and outs. Every
stage's outputs are cached by content hash, so a rerun does only what changed.

Start here:
  lfdpipe run pipelines/thesis.toml     run the main pipeline
  lfdpipe status pipelines/thesis.toml  what is fresh, what would rerun, and why
  lfdpipe dag pipelines/thesis.toml     the stages and their edges
  lfdpipe inspect out/frames.parquet    look inside a table
  lfdpipe kinds                         the stage kinds a pipeline can use
  lfdpipe kinds mdp                     a kind's params (type, default, meaning), deps and outs
  lfdpipe predict MODEL_DIR DATASET --out DIR   apply a trained bc or taco model to a dataset";

const RUN_EXAMPLES: &str = "\
Examples:
  lfdpipe run pipelines/thesis.toml          run what changed
  lfdpipe run --stage summary                one stage and what it needs
  lfdpipe run --stage summary --force        rerun it and every stage it needs
  lfdpipe run --stage summary --force --single   rerun it alone, with what it needs as it is
  lfdpipe run --set summary.rows=50          override a param for this run
  lfdpipe run --dry-run                      what would run, and why
  lfdpipe run --json | jq '.stages[] | select(.status == \"ran\") | .name'";

#[derive(Parser)]
#[command(name = "lfdpipe", version, about = ABOUT, long_about = LONG_ABOUT)]
struct Cli {
    /// Only errors.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

/// `--cache DIR`, on the commands that read or write the cache.
#[derive(Args, Clone)]
struct CacheArg {
    /// Cache directory (default: .lfdpipe/cache beside the pipeline file).
    #[arg(long, env = "LFDPIPE_CACHE", value_name = "DIR")]
    cache: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a pipeline: every stage whose inputs changed; the rest come from the cache.
    #[command(
        long_about = "Run a pipeline. A stage runs when no cache record matches its key (kind, \
        version, params and the content of every input); otherwise its outputs are taken as they are, \
        or restored from the cache if missing or modified.\n\nExit code: 0 all stages succeeded, 1 a \
        stage failed, 2 bad invocation or pipeline file, 130 interrupted (Ctrl-C).",
        after_help = RUN_EXAMPLES
    )]
    Run(RunArgs),
    /// Train one stage: run it and whatever it needs (the same as `run --stage NAME`).
    Train(RunArgs),
    /// Show which stages are fresh and which would rerun, and why.
    Status {
        /// Pipeline file.
        #[arg(default_value = "lfdpipe.toml")]
        pipeline: PathBuf,
        /// Only these stages (and what they need).
        #[arg(long, value_name = "NAME")]
        stage: Vec<String>,
        /// Override a param for this invocation: STAGE.PARAM=VALUE (VALUE is TOML: 4, 0.5, true, "text").
        #[arg(long = "set", value_name = "STAGE.PARAM=VALUE")]
        set: Vec<String>,
        /// Print one JSON object: {"stages": [{name, kind, status, key, reason, failed_at, log}]}.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        cache: CacheArg,
    },
    /// Print the stage graph.
    Dag {
        /// Pipeline file.
        #[arg(default_value = "lfdpipe.toml")]
        pipeline: PathBuf,
        #[arg(long, value_enum, default_value_t = DagFormat::Text)]
        format: DagFormat,
    },
    /// Read recordings (MCAP, ROS 1 bags, ROS 2 bag folders) into Parquet tables, one per topic.
    #[command(
        long_about = "Read recordings into Parquet: one table per (recording, topic) under OUT/<recording>/, \
        with columns log_time and publish_time (timestamp[ns]), sequence (MCAP's) and then the message's fields, decoded from the \
        definition the recording carries (nested messages become structs, arrays lists, byte arrays binary, \
        times timestamps). OUT/inventory.parquet lists every table. Recordings are read in parallel and \
        streamed: memory does not grow with their size.\n\nA damaged recording (cut short, a corrupt chunk, a \
        message that does not match its definition) stops the ingest with exit code 2 and a message naming \
        the file, topic and byte offset; with --recover, every complete message is kept and what was skipped \
        is reported.\n\nWith --map MAP.toml, writes trajectories instead: OUT/frames.parquet (one row per control step: \
        observation.state and action vectors, plus any [columns]) and OUT/episodes.parquet (source, label, sketch, \
        length). The map names the rate (fps), the clock (log_time or each message's header.stamp), the alignment \
        (asof: the latest sample at or before each frame; linear: interpolated), max_staleness (older samples drop \
        the frame, and are counted), the topic fields of the state and the action, and how episodes are split and \
        labelled. Frames of an episode start when every mapped topic has a sample and end at the earliest last sample. \
        Add --raw to also write the per-topic tables. See README \"Trajectories\" for the map format.",
        after_help = "Examples:\n  lfdpipe ingest run1.mcap run2.bag bags/ --out tables/\n  lfdpipe ingest 'data/*.bag' --topics /odom,/cmd_vel --out tables/\n  lfdpipe ingest cut_short.bag --recover --out tables/ --json\n  lfdpipe ingest demos/ --map demos/map.toml --out frames/\n\nA map file:\n  fps = 10\n  align = \"asof\"            # or \"linear\"\n  max_staleness = 0.25       # seconds\n  [state]\n  \"/odom\" = [\"pose.pose.position.x\", \"pose.pose.position.y\"]\n  [action]\n  \"/cmd_vel\" = [\"linear.x\", \"angular.z\"]\n  [episode]\n  label = \"success\""
    )]
    Ingest(IngestArgs),
    /// Show a Parquet file (schema, rows, statistics, first rows), a recording (topics, types, counts, time range) or a LeRobot dataset.
    #[command(
        long_about = "Show what a file holds, without changing it. A Parquet file (by its content, \
        whatever its name): its columns and types, row count, file metadata (fps, sources, …), statistics \
        of its numeric columns and its first rows; a table lfdpipe wrote is also checked against its \
        schema (`lfdpipe schema TABLE`). A recording (MCAP, ROS 1 bag, ROS 2 bag folder or .db3): its \
        topics, message types, encodings, message counts and time range, in ISO 8601 UTC and Unix \
        time, read from an MCAP file's summary when it has one, else by reading it through. A LeRobot v3 \
        dataset directory: its version, robot type, fps, episodes, frames, tasks and features.\n\nExit \
        code: 0 success, 2 a file that is neither, or cannot be read.",
        after_help = "Examples:\n  lfdpipe inspect run1.mcap\n  lfdpipe inspect tables/run1/odom.parquet --head 20\n  \
        lfdpipe inspect dataset/frames.parquet --json | jq '.head[0]'"
    )]
    Inspect {
        /// The file to show: a Parquet table (e.g. dataset/frames.parquet, tables/run1/odom.parquet)
        /// or a recording (a .mcap or .bag file, a ROS 2 bag folder, a .db3 file).
        #[arg(value_name = "FILE")]
        file: PathBuf,
        /// Number of rows to show (Parquet files).
        #[arg(long, default_value_t = 5, value_name = "N")]
        head: usize,
        /// Print one JSON object instead of text. A table: {path, rows, table, valid,
        /// validation_error, columns, metadata, stats, head}, the head rows as typed values
        /// (numbers, bools, null, text, lists, objects; times as ISO 8601 UTC). A recording:
        /// {path, format, bytes, messages, first_log_time, last_log_time (ns since the Unix
        /// epoch), first_log_time_iso, last_log_time_iso, from_index, problems, topics}.
        #[arg(long)]
        json: bool,
        /// A recording's TF tree (tf2_msgs/TFMessage topics): each link parent → child with its
        /// topic, rate, count and time range, static links marked, frames with two parents.
        #[arg(long)]
        tf: bool,
    },
    /// Print the table schemas, or write/check them as JSON files.
    Schema {
        /// Write `<table>.json` for every table into DIR.
        #[arg(long, value_name = "DIR", conflicts_with = "check")]
        write: Option<PathBuf>,
        /// Fail if the files in DIR differ from the schemas in this build.
        #[arg(long, value_name = "DIR")]
        check: Option<PathBuf>,
        /// One table only: frames, episodes, messages, segments, metrics, stats, inventory,
        /// transitions, features, initial, reward, policy, weights, expectations or steps.
        #[arg(value_name = "TABLE")]
        table: Option<String>,
    },
    /// Write simulated expert demonstrations as real recordings (MCAP, ROS 1 bags, ROS 2 bag folders) plus a map file.
    #[command(
        long_about = "Write simulated expert demonstrations as real recordings, one per episode, and the map file \
        that turns them into trajectories.\n\nOUT gets WORLD_0000.mcap, WORLD_0001.mcap, … (--format mcap: ROS 2 CDR \
        in MCAP), WORLD_0000.bag … (ros1: ROS 1 bags), or bag folders WORLD_0000/ … (ros2-db3, ros2-mcap: \
        metadata.yaml + SQLite or MCAP storage), and OUT/map.toml for `lfdpipe ingest --map`. Messages carry the \
        state, the action, the ground-truth sub-task, the sketch and the outcome on standard and lfdpipe_msgs types; \
        the recordings carry their definitions, so ROS tools, rosbags and the mcap packages read them as they are. \
        Episode k depends only on the world, the seed and k: the same whatever --episodes is.\n\nExit code: 0 \
        success, 2 bad invocation (unknown world or format, --episodes out of range) or OUT unusable.",
        after_help = "Examples:\n  lfdpipe synth --list\n  lfdpipe synth navworld --episodes 100 --seed 1 --out demos/\n  \
        lfdpipe ingest demos/*.mcap --map demos/map.toml --out frames/\n  lfdpipe synth navworld --format ros1 --episodes 3 --out bags/ --json"
    )]
    Synth {
        /// The world to simulate (see --list).
        #[arg(required_unless_present = "list", value_name = "WORLD")]
        world: Option<String>,
        /// Output directory for the recordings and map.toml.
        #[arg(long, value_name = "DIR", required_unless_present = "list")]
        out: Option<PathBuf>,
        /// Number of episodes (one recording each).
        #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u64).range(1..=lfdpipe_sim::synth::MAX_EPISODES))]
        episodes: u64,
        /// Seed of the random streams.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Recording format.
        #[arg(long, value_enum, default_value_t = SynthFormat::Mcap)]
        format: SynthFormat,
        /// Print one JSON object: {world, format, episodes, files, map, messages, bytes, seconds}.
        #[arg(long)]
        json: bool,
        /// List the worlds and what they simulate.
        #[arg(long, conflicts_with_all = ["world", "out"])]
        list: bool,
    },
    /// Apply a trained model (a `bc` or `taco` stage's out directory) to a trajectory dataset.
    #[command(
        long_about = "Apply a trained model to a trajectory dataset.\n\n\
        A behaviour-cloning model (the out directory of a `bc` stage: model.json with weights.safetensors or \
        gbr_<j>.json): the action of every frame of every episode, from the same inputs and history window the \
        model was trained on, written to OUT/predictions.parquet (split, episode_index, frame_index, action, \
        action_pred; split \"all\"), and its MSE, MAE and R² against the dataset's actions per action element and \
        overall to OUT/metrics.parquet. A dataset whose fps, state or action names or sizes, or input columns \
        differ from the model's is refused, naming the difference. On the dataset the model was trained on, the \
        predictions are the bc stage's own, bit for bit.\n\n\
        A TACO model (the out directory of a `taco` stage: manifest.json, policies.safetensors): every episode \
        segmented into its sketch's sub-tasks, decoded as the taco stage decoded, written to OUT/segments.parquet \
        (the taco stage's table), and the offline scores to OUT/metrics.parquet (as `kind = \"taco-offline-eval\"`: \
        held-out log-likelihood per frame, per-sub-policy action MSE, and where the frames have `subtask_index` \
        alignment accuracy and STOP precision/recall/F1 within ±1 frame; null without it). A dataset whose state or \
        action columns or sketch sub-tasks do not fit the model is refused, naming the difference. On the dataset \
        the model was trained on, the segments are the taco stage's own.\n\n\
        DATASET is a directory with frames.parquet and episodes.parquet (what `lfdpipe ingest --map` writes).\n\n\
        Exit code: 0 success, 2 a model or dataset that cannot be read, or that do not fit.",
        after_help = "Examples:\n  lfdpipe predict out/bc-mlp data/other-robot --out out/pred\n  \
        lfdpipe predict out/bc-gbr data/test --out out/pred --json | jq '.metrics[] | select(.element == \"all\")'\n  \
        lfdpipe predict out/taco data/held-out --out out/seg --json | jq '.metrics.alignment_acc'\n\n\
        In a pipeline: kind = \"predict\", deps = [MODEL_DIR, DATASET], outs = [DIR] (lfdpipe kinds predict)."
    )]
    Predict {
        /// The model: a `bc` stage's out directory (model.json + weights.safetensors or gbr_<j>.json), or a
        /// `taco` stage's (manifest.json + policies.safetensors).
        #[arg(value_name = "MODEL_DIR")]
        model: PathBuf,
        /// The trajectory dataset: a directory with frames.parquet and episodes.parquet.
        #[arg(value_name = "DATASET")]
        dataset: PathBuf,
        /// Output directory for predictions.parquet (taco: segments.parquet) and metrics.parquet.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Print one JSON object: bc {model, model_dir, dataset, out, episodes, frames, predictions,
        /// metrics: [{split, element, mse, mae, r2, frames}]}; taco {model: "taco", method, decode, model_dir,
        /// dataset, out, episodes, frames, segments, ground_truth, metrics: {log_likelihood_per_frame, action_mse,
        /// alignment_acc, stop_precision, stop_recall, stop_f1, boundaries_*}, subtasks: [{subtask, frames, action_mse}]}.
        #[arg(long)]
        json: bool,
    },
    /// Write a trajectory dataset in another tool's format (today: a LeRobot v3.0 dataset).
    #[command(subcommand)]
    Export(ExportCommand),
    /// List the stage kinds a pipeline can use, or show one kind's params, deps and outs.
    #[command(
        long_about = "List the stage kinds a pipeline can use (name, version, summary). With KIND, show that \
        kind: its summary, each param with its type, default and meaning, and what its deps and outs must be.\n\n\
        Exit code: 0 success, 2 unknown KIND.",
        after_help = "Examples:\n  lfdpipe kinds\n  lfdpipe kinds mdp\n  lfdpipe kinds irl --json | jq '.params[].name'"
    )]
    Kinds {
        /// The kind to show (e.g. mdp).
        kind: Option<String>,
        /// Print one JSON object: {kind, version, summary, takes_cmd, deps, outs, params, other_params}
        /// (without KIND: {"kinds": [...]}, one such object per kind).
        #[arg(long)]
        json: bool,
    },
}

/// `ingest --undecodable`: the names ingest takes, listed in `--help` and checked by clap.
fn undecodable_parser() -> impl clap::builder::TypedValueParser<Value = lfdpipe_ingest::Undecodable> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(lfdpipe_ingest::Undecodable::NAMES).try_map(|s| s.parse())
}

/// `synth --format`: the recording formats of [`lfdpipe_formats::WriteFormat`].
#[derive(Clone, Copy, ValueEnum)]
enum SynthFormat {
    /// ROS 2 CDR messages in one .mcap file per episode.
    Mcap,
    /// ROS 1 bags.
    Ros1,
    /// ROS 2 bag folders with SQLite storage.
    Ros2Db3,
    /// ROS 2 bag folders with MCAP storage.
    Ros2Mcap,
}

impl From<SynthFormat> for lfdpipe_formats::WriteFormat {
    fn from(f: SynthFormat) -> Self {
        use lfdpipe_formats::WriteFormat as Format;
        match f {
            SynthFormat::Mcap => Format::Mcap,
            SynthFormat::Ros1 => Format::Ros1,
            SynthFormat::Ros2Db3 => Format::Ros2Db3,
            SynthFormat::Ros2Mcap => Format::Ros2Mcap,
        }
    }
}

#[derive(Args, Clone)]
struct IngestArgs {
    /// Recordings: .mcap files, .bag files, ROS 2 bag folders, directories holding them, globs.
    #[arg(required = true, value_name = "INPUT")]
    inputs: Vec<String>,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Only these topics (comma-separated).
    #[arg(long, value_delimiter = ',', value_name = "T,...")]
    topics: Vec<String>,
    /// Recordings to read at once.
    #[arg(long, short = 'j', default_value_t = default_jobs())]
    jobs: usize,
    /// Keep every complete message of a damaged recording; report what was skipped.
    #[arg(long)]
    recover: bool,
    /// A topic that cannot be decoded (unknown encoding, no usable definition): `fail` stops
    /// naming it, `skip` leaves it out (listed in inventory.parquet with its count and why),
    /// `raw` keeps its messages' times, sequence and bytes. A topic with no messages never fails.
    #[arg(long, default_value = "fail", value_name = "WHAT", value_parser = undecodable_parser())]
    undecodable: lfdpipe_ingest::Undecodable,
    /// Write trajectories (frames.parquet, episodes.parquet) as this map file says.
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// With --map: also write the per-topic tables and the inventory.
    #[arg(long, requires = "map")]
    raw: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Clone)]
struct RunArgs {
    /// Pipeline file.
    #[arg(default_value = "lfdpipe.toml")]
    pipeline: PathBuf,
    /// Run only these stages and what they need (repeatable).
    #[arg(long, value_name = "NAME")]
    stage: Vec<String>,
    /// Rerun even when cached: every selected stage, that is the --stage ones and every stage
    /// upstream of them (as `dvc repro -f`); with --single, the --stage ones only.
    #[arg(long)]
    force: bool,
    /// Run only the --stage ones, not the stages they need: those are taken as they are or
    /// restored from the cache, and the run refuses (exit 2) if one of them is stale.
    #[arg(long, requires = "stage")]
    single: bool,
    /// Show what would run, run nothing.
    #[arg(long)]
    dry_run: bool,
    /// Stages to run at once.
    #[arg(long, short = 'j', default_value_t = default_jobs())]
    jobs: usize,
    /// Override a param for this run: STAGE.PARAM=VALUE (VALUE is TOML: 4, 0.5, true, [1, 2],
    /// "text"; quote text for the shell too: --set 'count.name="abc"').
    #[arg(long = "set", value_name = "STAGE.PARAM=VALUE")]
    set: Vec<String>,
    /// Print one JSON object: {"stages": [{name, kind, status, key, seconds, reason}]}.
    #[arg(long)]
    json: bool,
    /// More output: print each stage's log after it runs.
    #[arg(short, long, conflicts_with = "quiet")]
    verbose: bool,
    #[command(flatten)]
    cache: CacheArg,
}

#[derive(Clone, Copy, ValueEnum)]
enum DagFormat {
    Text,
    Dot,
    Mermaid,
}

fn default_jobs() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// Exit codes.
const EXIT_STAGE_FAILED: i32 = 1;
const EXIT_BAD_INPUT: i32 = 2;
/// 128 + SIGINT, as a shell reports a command ended by Ctrl-C.
const EXIT_INTERRUPTED: i32 = 130;

/// Exit code of an internal error (a bug): EX_SOFTWARE, never Rust's 101.
const EXIT_BUG: i32 = 70;

/// `lfdpipe export FORMAT …`.
#[derive(Subcommand)]
pub enum ExportCommand {
    /// A trajectory dataset as a LeRobot v3.0 dataset, the directory lerobot's LeRobotDataset loads.
    #[command(
        long_about = "Write a trajectory dataset (a directory with frames.parquet and episodes.parquet, what \
        `lfdpipe ingest --map` writes) as a LeRobot v3.0 dataset: meta/info.json (fps, features with dtype, shape \
        and names, totals, paths), meta/stats.json (per feature min, max, mean, std, count and q01…q99, computed as \
        lerobot 0.4.4 computes them), meta/tasks.parquet, meta/subtasks.parquet, meta/episodes/chunk-000/file-000.parquet \
        (per episode its task, length, data file, frame range and stats) and data/chunk-XXX/file-YYY.parquet (one row \
        group per episode; a file rolls over at 100 MB as lerobot's do).\n\n\
        Each episode's task is its sketch's sub-task names joined with \", \" (its label when it has no sketch); the \
        frames' subtask_index becomes lerobot's subtask_index (meta/subtasks.parquet), with sketch_position, label, \
        source_episode_index and source_frame_index as features. LeRobot needs contiguous frames at k/fps: a hole \
        left by a dropped frame splits the episode (--on-gap split, the default) or stops the export (--on-gap \
        refuse). Numeric frame columns become features; others (lists of structs, text) are left out and listed. \
        Camera images are not exported yet.\n\n\
        Exit code: 0 success, 2 a dataset that cannot be read or exported (fps not whole, a hole under refuse, \
        OUT not empty).",
        after_help = "Examples:\n  lfdpipe export lerobot data/demos --out lerobot/demos --robot-type so100\n  \
        lfdpipe export lerobot data/demos --segments out/taco --out lerobot/demos-segmented\n  \
        python -c \"from lerobot.datasets.lerobot_dataset import LeRobotDataset as D; print(D('lab/demos', root='lerobot/demos'))\"\n\n\
        In a pipeline: kind = \"lerobot\", deps = [DATASET], outs = [DIR] (lfdpipe kinds lerobot). Any stage that \
        takes a dataset also takes a LeRobot v3 directory."
    )]
    Lerobot {
        /// The trajectory dataset: a directory with frames.parquet and episodes.parquet.
        #[arg(value_name = "DATASET")]
        dataset: PathBuf,
        /// The LeRobot dataset's directory (must not exist, or be empty).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// info.json's robot_type.
        #[arg(long, value_name = "TYPE")]
        robot_type: Option<String>,
        /// The frames' sub-tasks from a TACO segmentation (a taco stage's segments.parquet, or
        /// its out directory) instead of the dataset's subtask_index.
        #[arg(long, value_name = "FILE")]
        segments: Option<PathBuf>,
        /// A hole in an episode's frames: split it into episodes, or refuse.
        #[arg(long, value_name = "split|refuse", default_value = "split")]
        on_gap: String,
        /// Print one JSON object: {out, episodes, frames, tasks, split, skipped, data_files, features}.
        #[arg(long)]
        json: bool,
    },
}

pub fn main() -> i32 {
    // A panic is a bug in lfdpipe, whatever the input: say so plainly, and exit with a code of
    // our own rather than Rust's 101. Stage panics are caught by the runner and reported.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if std::thread::current()
            .name()
            .is_some_and(|n| n.starts_with(runner::STAGE_THREAD_PREFIX))
        {
            return default_hook(info);
        }
        eprintln!("internal error: {info}\nThis is a bug in lfdpipe; please report it with the command and, if you can, the input.");
        std::process::exit(EXIT_BUG);
    }));
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            match e.downcast_ref::<PipelineError>().map(PipelineError::errors) {
                Some(all) if all.len() > 1 => {
                    for one in &all {
                        eprintln!("error: {one}");
                    }
                    eprintln!("{} errors; nothing was run", all.len());
                }
                _ => eprintln!("error: {}", describe(&e)),
            }
            EXIT_BAD_INPUT
        }
    }
}

/// The error and its causes, each cause once: most of lfdpipe's errors already end with their
/// cause's text ("x.bag: no such file or directory"), and printing the chain again would say
/// it twice.
fn describe(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

fn load(pipeline: &Path, sets: &[String]) -> Result<(PipelineSpec, Dag)> {
    Ok(runner::load(pipeline, sets, &crate::stages::registry())?)
}

fn dispatch(cli: Cli) -> Result<i32> {
    let registry = crate::stages::registry();
    match cli.command {
        Command::Run(args) => run(cli.quiet, args, &registry),
        Command::Train(args) => {
            if args.stage.is_empty() {
                bail!("train needs the stage to train: lfdpipe train --stage NAME [PIPELINE]");
            }
            run(cli.quiet, args, &registry)
        }
        Command::Status {
            pipeline,
            stage,
            set,
            json,
            cache,
        } => {
            let (spec, dag) = load(&pipeline, &set)?;
            let reports = runner::plan(&spec, &dag, &registry, &stage, false, cache.cache.as_deref())?;
            print::plan(&reports, json);
            Ok(0)
        }
        Command::Dag { pipeline, format } => {
            let (spec, dag) = load(&pipeline, &[])?;
            let f = match format {
                DagFormat::Text => "text",
                DagFormat::Dot => "dot",
                DagFormat::Mermaid => "mermaid",
            };
            print!("{}", dag.render(&spec, f)?);
            Ok(0)
        }
        Command::Ingest(args) => ingest(args, cli.quiet),
        Command::Inspect { file, head, json, tf } => {
            if tf {
                return tf_tree::inspect(&file, json);
            }
            if lfdpipe_table::lerobot::is_lerobot_dir(&file) {
                print::lerobot_dataset(&lfdpipe_table::lerobot::summary(&file)?, &file, json);
            } else if is_parquet(&file) {
                let info = inspect_table(&file, head)?;
                print::inspection(&info, json);
            } else {
                let info = lfdpipe_formats::inspect_recording(&file)?;
                print::recording(&info, json);
            }
            Ok(0)
        }
        Command::Schema { write, check, table } => schema(write, check, table),
        Command::Synth {
            world,
            out,
            episodes,
            seed,
            format,
            json,
            list,
        } => {
            if list {
                print::worlds(&lfdpipe_sim::synth::worlds());
                return Ok(0);
            }
            // clap requires both unless --list.
            let (Some(world), Some(out)) = (world, out) else {
                bail!("synth needs a world and --out DIR (or --list)");
            };
            let opts = lfdpipe_sim::synth::SynthOptions {
                world,
                episodes,
                seed,
                format: format.into(),
            };
            synth(&opts, &out, json, cli.quiet)
        }
        Command::Predict {
            model,
            dataset,
            out,
            json,
        } => {
            crate::memory::keep_freed_memory();
            let summary =
                crate::stages::predict::predict_dirs(&model, &dataset, &out, "predict", &lfdpipe_pipeline::NoProgress)?;
            print::predict(&summary, &model, &dataset, json, cli.quiet);
            Ok(0)
        }
        Command::Export(command) => export(command, cli.quiet),
        Command::Kinds { kind, json } => {
            match kind {
                None => print::kinds(&registry, json),
                Some(k) => print::kind(registry.lookup(&k).map_err(anyhow::Error::msg)?, json),
            }
            Ok(0)
        }
    }
}

/// `lfdpipe export FORMAT`.
fn export(command: ExportCommand, quiet: bool) -> Result<i32> {
    match command {
        ExportCommand::Lerobot {
            dataset,
            out,
            robot_type,
            segments,
            on_gap,
            json,
        } => {
            let opts = lfdpipe_table::lerobot::export::ExportOptions {
                robot_type,
                on_gap: crate::stages::lerobot::on_gap(&on_gap)?,
                ..Default::default()
            };
            let report = crate::stages::lerobot::export_dir(&dataset, segments.as_deref(), &out, &opts)?;
            print::lerobot_export(&report, &out, json, quiet);
            Ok(0)
        }
    }
}

/// `lfdpipe ingest`: per-topic tables, or with a map, trajectories (and with `raw` both).
fn ingest(args: IngestArgs, quiet: bool) -> Result<i32> {
    let IngestArgs {
        inputs,
        out,
        topics,
        jobs,
        recover,
        undecodable,
        map,
        raw,
        json,
    } = args;
    let inputs = lfdpipe_ingest::expand_inputs(&inputs)?;
    let show_bar = !json && !quiet && std::io::stderr().is_terminal();
    if let Some(map) = map {
        let map = lfdpipe_ingest::TrajectoryMap::read(&map)?;
        if raw {
            let opts = lfdpipe_ingest::IngestOptions {
                topics,
                recover,
                undecodable,
                interrupted: None,
            };
            crate::memory::keep_freed_memory();
            let summaries = lfdpipe_ingest::ingest_all(&inputs, &out, &opts, jobs, &|_, _| {})?;
            print::ingest(&summaries, &out, false, true);
        }
        let total: u64 = inputs.iter().map(|i| lfdpipe_formats::size_of(&i.path)).sum();
        let bar = print::byte_bar(total, show_bar);
        let summary =
            lfdpipe_ingest::ingest_trajectories(&inputs, &map, &out, jobs, recover, &|bytes| bar.set_position(bytes))?;
        bar.finish_and_clear();
        print::trajectories(&summary, json, quiet);
        return Ok(0);
    }
    crate::interrupt::install();
    let opts = lfdpipe_ingest::IngestOptions {
        topics,
        recover,
        undecodable,
        interrupted: Some(crate::interrupt::interrupted),
    };
    let total: u64 = inputs.iter().map(|i| lfdpipe_formats::size_of(&i.path)).sum();
    let bar = print::byte_bar(total, show_bar);
    crate::memory::keep_freed_memory();
    let result = lfdpipe_ingest::ingest_all(&inputs, &out, &opts, jobs, &|bytes, msgs| {
        bar.set_position(bytes);
        bar.set_message(format!("{msgs} messages"));
    });
    bar.finish_and_clear();
    let summaries = match result {
        Err(lfdpipe_ingest::IngestError::Interrupted { recording }) => {
            eprintln!(
                "interrupted: stopped while reading {}; nothing of this run was kept ({} is as it was before it); \
                 run the same command again to ingest",
                recording.display(),
                out.display()
            );
            return Ok(EXIT_INTERRUPTED);
        }
        other => other?,
    };
    print::ingest(&summaries, &out, json, quiet);
    Ok(0)
}

/// `lfdpipe synth WORLD --out DIR`.
fn synth(opts: &lfdpipe_sim::synth::SynthOptions, out: &Path, json: bool, quiet: bool) -> Result<i32> {
    lfdpipe_sim::synth::check(opts).map_err(anyhow::Error::msg)?;
    let bar = print::count_bar(
        opts.episodes,
        "episodes",
        !json && !quiet && std::io::stderr().is_terminal(),
    );
    let summary =
        lfdpipe_sim::synth::synthesize(opts, out, &|done, _| bar.set_position(done)).map_err(anyhow::Error::msg)?;
    bar.finish_and_clear();
    print::synth(&summary, json, quiet);
    Ok(0)
}

fn run(quiet: bool, args: RunArgs, registry: &lfdpipe_pipeline::Registry) -> Result<i32> {
    let (spec, dag) = load(&args.pipeline, &args.set)?;
    if args.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let cache = args.cache.cache.clone();
    if args.dry_run {
        let reports = runner::plan(&spec, &dag, registry, &args.stage, args.single, cache.as_deref())?;
        print::plan(&reports, args.json);
        return Ok(0);
    }
    crate::interrupt::install();
    let opts = RunOptions {
        targets: args.stage.clone(),
        force: args.force,
        single: args.single,
        jobs: args.jobs,
        cache_dir: cache,
        progress: !args.json && !quiet && std::io::stderr().is_terminal(),
        lines: !args.json && !quiet,
        verbose: args.verbose,
        interrupted: Some(crate::interrupt::interrupted),
    };
    let report = runner::run(&spec, &dag, registry, &opts)?;
    if let Some(line) = report.interruption() {
        if args.json {
            print::run(&report, true, quiet);
        }
        eprintln!("{line}");
        return Ok(EXIT_INTERRUPTED);
    }
    print::run(&report, args.json, quiet);
    Ok(if report.only_refusals() {
        EXIT_BAD_INPUT
    } else if report.failed() {
        EXIT_STAGE_FAILED
    } else {
        0
    })
}

fn schema(write: Option<PathBuf>, check: Option<PathBuf>, table: Option<String>) -> Result<i32> {
    let specs = match &table {
        Some(t) => vec![tables::by_name(t).with_context(|| {
            let names: Vec<&str> = tables::all().iter().map(|s| s.name).collect();
            format!("no table `{t}`; tables: {}", names.join(", "))
        })?],
        None => tables::all(),
    };
    let render =
        |s: &lfdpipe_table::TableSpec| format!("{}\n", serde_json::to_string_pretty(&s.to_json()).unwrap_or_default());
    if let Some(dir) = write {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for s in &specs {
            let path = dir.join(format!("{}.json", s.name));
            lfdpipe_fsx::write_atomic(&path, render(s).as_bytes())
                .with_context(|| format!("cannot write {}", path.display()))?;
            println!("wrote {}", path.display());
        }
        return Ok(0);
    }
    if let Some(dir) = check {
        let mut drift = Vec::new();
        for s in &specs {
            let path = dir.join(format!("{}.json", s.name));
            let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
            if on_disk != render(s) {
                drift.push(path.display().to_string());
            }
        }
        if drift.is_empty() {
            println!("schemas in {} match this build", dir.display());
            return Ok(0);
        }
        bail!(
            "schema files differ from the code: {}; regenerate with `lfdpipe schema --write {}`",
            drift.join(", "),
            dir.display()
        );
    }
    for s in &specs {
        print!("{}", render(s));
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
