//! The tables of lfdpipe's data model (README "Tables"). Frames are a superset of the LeRobot v3
//! frame table, so a LeRobot dataset is a projection of ours.

use super::spec::{f32_vector, struct_of, timestamp_ns, utf8_list, ColumnSpec, ColumnType, Extra, TableSpec};
use arrow::datatypes::{DataType, Field, Schema};
use std::collections::HashMap;
use std::sync::Arc;

/// Field-metadata key holding a vector column's element names as a JSON list.
pub const NAMES_KEY: &str = "names";

fn col(name: &'static str, ty: DataType, doc: &'static str) -> ColumnSpec {
    ColumnSpec {
        name,
        ty: ColumnType::Exact(ty),
        nullable: false,
        required: true,
        doc,
    }
}

fn optional(name: &'static str, ty: DataType, doc: &'static str) -> ColumnSpec {
    ColumnSpec {
        name,
        ty: ColumnType::Exact(ty),
        nullable: true,
        required: false,
        doc,
    }
}

/// The struct of one tracked person in `observation.people` (robot frame).
pub fn person_type() -> DataType {
    struct_of(vec![
        Field::new("rho", DataType::Float32, false),
        Field::new("phi", DataType::Float32, false),
        Field::new("rho_dot", DataType::Float32, false),
        Field::new("phi_dot", DataType::Float32, false),
        Field::new("primary", DataType::Boolean, false),
    ])
}

pub fn frames() -> TableSpec {
    TableSpec {
        name: "frames",
        doc: "One row per control step of a demonstration, at a fixed rate (fps in the file metadata). \
              A superset of the LeRobot v3 frame table.",
        columns: vec![
            col(
                "episode_index",
                DataType::Int64,
                "Episode this frame belongs to (episodes.episode_index).",
            ),
            col("frame_index", DataType::Int64, "Step within the episode, from 0."),
            col(
                "index",
                DataType::Int64,
                "Global row index over the whole dataset, from 0.",
            ),
            col(
                "timestamp",
                DataType::Float32,
                "Seconds since the episode's first frame (= frame_index / fps).",
            ),
            col("t_ns", DataType::Int64, "Source clock of the frame, nanoseconds."),
            optional(
                "task_index",
                DataType::Int64,
                "Index of the task (LeRobot tasks table).",
            ),
            optional(
                "subtask_index",
                DataType::Int64,
                "Ground-truth sub-task of the frame, as a position in the episode's sketch, where known \
                 (simulated demonstrations; used to score alignments).",
            ),
            ColumnSpec {
                name: "observation.state",
                ty: ColumnType::F32Vector,
                nullable: false,
                required: true,
                doc: "State vector; element names in the field metadata `names`.",
            },
            ColumnSpec {
                name: "action",
                ty: ColumnType::F32Vector,
                nullable: false,
                required: true,
                doc: "Action vector; element names in the field metadata `names`.",
            },
            optional(
                "observation.people",
                DataType::List(Arc::new(Field::new("item", person_type(), false))),
                "Tracked people in the robot frame: range, bearing, their rates, primary-target flag.",
            ),
            optional("next.done", DataType::Boolean, "True on the last frame of an episode."),
            optional(
                "next.reward",
                DataType::Float32,
                "Reward received after this frame, where known.",
            ),
        ],
        extra: Extra::Prefixed("observation."),
        metadata: vec![
            ("lfdpipe.table", "\"frames\""),
            ("fps", "control rate of the frames, frames per second"),
            (
                "sources",
                "JSON list of {path, blake3} of the recordings the frames came from",
            ),
        ],
    }
}

pub fn episodes() -> TableSpec {
    TableSpec {
        name: "episodes",
        doc: "One row per demonstration episode.",
        columns: vec![
            col("episode_index", DataType::Int64, "Episode index, from 0."),
            col(
                "source",
                DataType::Utf8,
                "Path of the recording the episode came from, as given.",
            ),
            col(
                "source_blake3",
                DataType::Utf8,
                "BLAKE3 digest (hex) of that recording.",
            ),
            col("label", DataType::Utf8, "success | failure | unknown."),
            col(
                "sketch",
                utf8_list(),
                "Task sketch: ordered sub-task names (may be empty).",
            ),
            col("length", DataType::Int64, "Number of frames."),
            col(
                "dataset_from_index",
                DataType::Int64,
                "frames.index of the first frame.",
            ),
            col(
                "dataset_to_index",
                DataType::Int64,
                "frames.index one past the last frame.",
            ),
            col(
                "t_start_ns",
                DataType::Int64,
                "Source clock of the first frame, nanoseconds.",
            ),
            col(
                "t_end_ns",
                DataType::Int64,
                "Source clock of the last frame, nanoseconds.",
            ),
        ],
        extra: Extra::Prefixed("meta."),
        metadata: vec![("lfdpipe.table", "\"episodes\"")],
    }
}

pub fn messages() -> TableSpec {
    TableSpec {
        name: "messages",
        doc: "Raw decoded messages of one topic of one recording, in recording order. After the two \
              time columns come, in MCAP recordings, `sequence` (uint32, MCAP's message sequence \
              number), then the message's fields as top-level columns, in definition order.",
        columns: vec![
            col(
                "log_time",
                timestamp_ns(),
                "Time the message was logged (recorder clock).",
            ),
            col(
                "publish_time",
                timestamp_ns(),
                "Time the message was published (publisher clock).",
            ),
        ],
        extra: Extra::Any,
        metadata: vec![
            ("lfdpipe.table", "\"messages\""),
            ("topic", "topic name"),
            ("type", "message type name, e.g. geometry_msgs/msg/Twist"),
            ("recording", "path of the recording"),
        ],
    }
}

pub fn segments() -> TableSpec {
    TableSpec {
        name: "segments",
        doc: "Per-frame sub-task assignment of a demonstration (TACO and its baselines).",
        columns: vec![
            col("episode_index", DataType::Int64, "Episode index."),
            col("frame_index", DataType::Int64, "Frame within the episode."),
            col("subtask", DataType::Utf8, "Name of the decoded sub-task."),
            col(
                "sketch_position",
                DataType::Int64,
                "Position of that sub-task in the episode's sketch.",
            ),
            col(
                "posterior",
                DataType::Float64,
                "Posterior probability of the decoded sub-task at this frame.",
            ),
        ],
        extra: Extra::None,
        metadata: vec![
            ("lfdpipe.table", "\"segments\""),
            ("decoder", "how sub-tasks were decoded"),
        ],
    }
}

pub fn metrics() -> TableSpec {
    TableSpec {
        name: "metrics",
        doc: "Evaluation results of a stage. Key columns identify a result; every other column is a \
              numeric or text measurement (e.g. mse, cost_diff, learn_seconds).",
        columns: vec![
            col("method", DataType::Utf8, "Method evaluated (e.g. irlf, taco, gbr)."),
            optional("task", DataType::Utf8, "Task, world or scenario."),
            optional("split", DataType::Utf8, "train | test | …"),
            optional("run", DataType::Int64, "Repetition index (seeded)."),
        ],
        extra: Extra::Any,
        metadata: vec![("lfdpipe.table", "\"metrics\""), ("stage", "the stage that wrote it")],
    }
}

pub fn column_stats() -> TableSpec {
    TableSpec {
        name: "stats",
        doc: "Per-column (and per vector element) statistics of Parquet tables, as written by the \
              `stats` stage. Also written as LeRobot-style stats.json.",
        columns: vec![
            col("column", DataType::Utf8, "Column name."),
            col(
                "element",
                DataType::Int64,
                "Element within a vector column (0 for scalars).",
            ),
            optional(
                "element_name",
                DataType::Utf8,
                "Element name from the field metadata, if any.",
            ),
            col("count", DataType::Int64, "Number of non-null, non-NaN values."),
            optional("min", DataType::Float64, "Minimum."),
            optional("max", DataType::Float64, "Maximum."),
            optional("mean", DataType::Float64, "Mean."),
            optional("std", DataType::Float64, "Population standard deviation (ddof = 0)."),
            optional("q01", DataType::Float64, "1st percentile (linear interpolation)."),
            optional("q10", DataType::Float64, "10th percentile."),
            optional("q50", DataType::Float64, "Median."),
            optional("q90", DataType::Float64, "90th percentile."),
            optional("q99", DataType::Float64, "99th percentile."),
        ],
        extra: Extra::None,
        metadata: vec![
            ("lfdpipe.table", "\"stats\""),
            ("inputs", "JSON list of the input files"),
        ],
    }
}

pub fn inventory() -> TableSpec {
    TableSpec {
        name: "inventory",
        doc: "What `lfdpipe ingest` wrote: one row per (recording, topic).",
        columns: vec![
            col("recording", DataType::Utf8, "The input path, as given."),
            col(
                "recording_blake3",
                DataType::Utf8,
                "BLAKE3 digest (hex) of the recording (of a bag folder's files, in order).",
            ),
            col("topic", DataType::Utf8, "Topic name."),
            col("type", DataType::Utf8, "Message type name."),
            col(
                "encoding",
                DataType::Utf8,
                "Message encoding: ros1, cdr, json, protobuf.",
            ),
            col("count", DataType::Int64, "Messages written to the topic's table."),
            optional(
                "first_log_time",
                timestamp_ns(),
                "Earliest log time (null when there are no messages).",
            ),
            optional("last_log_time", timestamp_ns(), "Latest log time."),
            optional(
                "path",
                DataType::Utf8,
                "The topic's table, relative to the inventory's directory (null: the topic was skipped).",
            ),
            col(
                "definition",
                DataType::Utf8,
                "Where the message definition came from: recording | bundled | none (kept raw).",
            ),
            col(
                "skipped",
                DataType::Int64,
                "Messages not written: those that did not decode under --recover, or all of a skipped topic's.",
            ),
            col(
                "kept",
                DataType::Utf8,
                "How the topic is in the tables: decoded | raw (payload bytes, --undecodable raw) | skipped.",
            ),
            optional(
                "reason",
                DataType::Utf8,
                "Why the topic is raw or skipped: what could not be decoded (null when decoded).",
            ),
        ],
        extra: Extra::None,
        metadata: vec![("lfdpipe.table", "\"inventory\"")],
    }
}

fn mdp_table(
    name: &'static str,
    doc: &'static str,
    columns: Vec<ColumnSpec>,
    metadata: Vec<(&'static str, &'static str)>,
) -> TableSpec {
    let mut meta = vec![(
        "lfdpipe.table",
        match name {
            "transitions" => "\"transitions\"",
            "features" => "\"features\"",
            "initial" => "\"initial\"",
            "reward" => "\"reward\"",
            "policy" => "\"policy\"",
            "weights" => "\"weights\"",
            "steps" => "\"steps\"",
            _ => "\"expectations\"",
        },
    )];
    meta.extend(metadata);
    TableSpec {
        name,
        doc,
        columns,
        extra: Extra::None,
        metadata: meta,
    }
}

const MDP_META: (&str, &str) = (
    "mdp",
    "JSON: n_states, n_actions, n_features, state and feature names, the discretizer's bins; states and actions are 0-based indices",
);

pub fn transitions() -> TableSpec {
    mdp_table(
        "transitions",
        "Transition model of a tabular MDP: one row per (s, a, s_next) with P(s_next | s, a) > 0; each (s, a) sums to 1.",
        vec![
            col("s", DataType::Int64, "State index."),
            col("a", DataType::Int64, "Action index."),
            col("s_next", DataType::Int64, "Next state index."),
            col("p", DataType::Float64, "P(s_next | s, a)."),
        ],
        vec![MDP_META],
    )
}

pub fn features_table() -> TableSpec {
    mdp_table(
        "features",
        "Features φ of a tabular MDP, sparse: one row per non-zero value.",
        vec![
            col("s", DataType::Int64, "State index."),
            optional("a", DataType::Int64, "Action index; null for state features φ(s)."),
            col("k", DataType::Int64, "Feature index."),
            col("value", DataType::Float64, "φ_k(s[, a])."),
        ],
        vec![MDP_META],
    )
}

pub fn initial() -> TableSpec {
    mdp_table(
        "initial",
        "An initial-state distribution: P(s_1 = s) > 0 rows.",
        vec![
            col("s", DataType::Int64, "State index."),
            col("p", DataType::Float64, "P(s_1 = s)."),
            optional(
                "dataset",
                DataType::Utf8,
                "Which demonstrations it was estimated from (success | failure | …).",
            ),
        ],
        vec![],
    )
}

pub fn reward() -> TableSpec {
    mdp_table(
        "reward",
        "A learned reward r(s, a) = wᵀφ(s, a).",
        vec![
            col("s", DataType::Int64, "State index."),
            col("a", DataType::Int64, "Action index."),
            col("r", DataType::Float64, "Reward."),
        ],
        vec![],
    )
}

pub fn steps() -> TableSpec {
    mdp_table(
        "steps",
        "Demonstrations as MDP steps (state and action indices), for evaluating a learned policy on them.",
        vec![
            col(
                "split",
                DataType::Utf8,
                "train (the expectations were computed from it) | test (held out).",
            ),
            col("dataset", DataType::Utf8, "The episode's label: success | failure."),
            col("episode_index", DataType::Int64, "The episode in frames.parquet."),
            col(
                "t",
                DataType::Int64,
                "Step within the demonstration (a frame hole starts a new one at 0).",
            ),
            col("s", DataType::Int64, "State index."),
            col("a", DataType::Int64, "Action index."),
        ],
        vec![],
    )
}

pub fn policy() -> TableSpec {
    mdp_table(
        "policy",
        "A time-indexed stochastic policy π_t(a | s); t = 0 is the first decision.",
        vec![
            col("t", DataType::Int64, "Decision step, from 0."),
            col("s", DataType::Int64, "State index."),
            col("a", DataType::Int64, "Action index."),
            col("p", DataType::Float64, "π_t(a | s)."),
        ],
        vec![
            ("horizon", "number of decision steps"),
            ("discount", "discount used in planning"),
        ],
    )
}

pub fn weights() -> TableSpec {
    mdp_table(
        "weights",
        "Learned reward weights per feature: w = w_d + w_f (IRLF; w_f = 0 for IRL).",
        vec![
            col("k", DataType::Int64, "Feature index."),
            col("feature", DataType::Utf8, "Feature name."),
            col("w", DataType::Float64, "Reward weight."),
            col("w_d", DataType::Float64, "Weight from the successful demonstrations."),
            col("w_f", DataType::Float64, "Weight from the failed demonstrations."),
        ],
        vec![("method", "irl | irlf | irlf-annealed")],
    )
}

pub fn expectations() -> TableSpec {
    mdp_table(
        "expectations",
        "Feature expectations: empirical (eq 2.7, from demonstrations) or of a model policy (eq 2.8).",
        vec![
            col("dataset", DataType::Utf8, "success | failure | test | …"),
            col("kind", DataType::Utf8, "empirical | model"),
            col("k", DataType::Int64, "Feature index."),
            col("feature", DataType::Utf8, "Feature name."),
            col("value", DataType::Float64, "μ_k."),
        ],
        vec![
            ("discount", "discount of the sums"),
            ("demonstrations", "JSON: trajectories per dataset"),
        ],
    )
}

/// Every table spec, in the order they are documented.
pub fn all() -> Vec<TableSpec> {
    vec![
        frames(),
        episodes(),
        messages(),
        segments(),
        metrics(),
        column_stats(),
        inventory(),
        transitions(),
        features_table(),
        initial(),
        reward(),
        policy(),
        weights(),
        expectations(),
        steps(),
    ]
}

pub fn by_name(name: &str) -> Option<TableSpec> {
    all().into_iter().find(|t| t.name == name)
}

/// A vector field carrying its element names in the field metadata.
pub fn named_vector_field(name: &str, names: &[String]) -> Field {
    let mut meta = HashMap::new();
    meta.insert(
        NAMES_KEY.to_string(),
        serde_json::to_string(names).unwrap_or_else(|_| "[]".into()),
    );
    Field::new(name, f32_vector(names.len().max(1) as i32), false).with_metadata(meta)
}

/// Element names of a vector field, from its metadata.
pub fn element_names(field: &Field) -> Option<Vec<String>> {
    field
        .metadata()
        .get(NAMES_KEY)
        .and_then(|s| serde_json::from_str(s).ok())
}

/// The Arrow schema of a frames table with the given state and action element names.
pub fn frames_schema(state_names: &[String], action_names: &[String]) -> Schema {
    let spec = frames();
    let mut fields = Vec::new();
    for c in spec.columns.iter().filter(|c| c.required) {
        let f = match c.name {
            "observation.state" => named_vector_field(c.name, state_names),
            "action" => named_vector_field(c.name, action_names),
            _ => Field::new(c.name, c.ty.to_arrow(None), c.nullable),
        };
        fields.push(f);
    }
    Schema::new(fields)
}

/// The Arrow schema of an episodes table.
pub fn episodes_schema() -> Schema {
    let spec = episodes();
    Schema::new(
        spec.columns
            .iter()
            .map(|c| Field::new(c.name, c.ty.to_arrow(None), c.nullable))
            .collect::<Vec<_>>(),
    )
}
