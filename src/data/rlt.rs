//! RLT*'s view of a trajectory dataset (a directory with frames.parquet and episodes.parquet,
//! as `ingest --map` writes it): one demonstration per successful episode, its path the
//! frames' (x, y, θ) states, its scene — people, goal, room and obstacles — rebuilt from
//! `observation.*` columns of its first frame. Which columns is [`SceneColumns`]: by default
//! those of `lfdpipe synth socialnav-*` recordings (see `synth::socialnav`); for recorded data,
//! people from a PoseArray (or a tracker's list), the goal from a PoseStamped and the obstacles
//! from a nav_msgs/OccupancyGrid (its `info` and `data` as two columns).
//!
//! The scene is read at each episode's first frame only: RLT* plans one scene per
//! demonstration. So a map column can be ingested with `once = true`, which stores a latched
//! map once per episode instead of copying it into every frame.

use arrow::array::{Array, ArrayRef, AsArray, StructArray};
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use lfdpipe_algo::plan::{Disc, DistanceGrid, ObstacleMap, Pose, Rect, Unknown};
use lfdpipe_algo::rlt::{Demo, Person, Scene};
use lfdpipe_pipeline::StageError;
use lfdpipe_pipeline::StageResultExt;
use lfdpipe_sim::synth::socialnav::{self as sn, yaw_of};
use lfdpipe_table::{Dataset as TableDataset, Frames, Label};
use std::path::Path;

/// The demonstrations of a dataset, with the episode each came from.
pub struct Dataset {
    pub demos: Vec<Demo>,
    pub episode_index: Vec<i64>,
    /// Episodes left out because their label is not `success` (no path was found).
    pub skipped: usize,
}

/// Where RLT* finds an episode's scene: frame columns (the stage's params).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneColumns {
    /// A list of poses (geometry_msgs/Pose[], a PoseArray's `poses`) or of tracked people
    /// (elements with a `pose`, or a `position` and a `velocity` giving the heading).
    pub people: String,
    /// A pose, or a message with one (`pose`, as a PoseStamped).
    pub goal: String,
    pub obstacles: ObstacleColumns,
    /// The robot's radius (m); None: the `observation.clearance` column.
    pub clearance: Option<f64>,
}

/// Where the obstacles come from.
#[derive(Debug, Clone, PartialEq)]
pub enum ObstacleColumns {
    /// `lfdpipe synth socialnav-*`: the room ([x0, y0, x1, y1]) and discs (x, y, radius).
    Discs,
    /// A nav_msgs/OccupancyGrid: `info` (MapMetaData: resolution, width, height, origin) and
    /// `data` (int8 cells, −1 unknown, 0–100 occupancy) columns.
    Grid {
        info: String,
        data: String,
        unknown: Unknown,
    },
}

impl Default for SceneColumns {
    /// The columns of `lfdpipe synth socialnav-*` recordings ingested with their map.toml.
    fn default() -> SceneColumns {
        SceneColumns {
            people: sn::PEOPLE_COLUMN.to_string(),
            goal: sn::GOAL_COLUMN.to_string(),
            obstacles: ObstacleColumns::Discs,
            clearance: None,
        }
    }
}

/// A (nested) struct field of `array`, following `path`.
fn field<'a>(array: &'a dyn Array, path: &[&str]) -> Result<&'a dyn Array, String> {
    let mut a: &dyn Array = array;
    for name in path {
        let s: &StructArray = a
            .as_struct_opt()
            .ok_or_else(|| format!("`{name}` is not inside a struct"))?;
        a = s
            .column_by_name(name)
            .ok_or_else(|| format!("no field `{name}`"))?
            .as_ref();
    }
    Ok(a)
}

fn has_field(array: &dyn Array, name: &str) -> bool {
    array.as_struct_opt().is_some_and(|s| s.column_by_name(name).is_some())
}

/// One number at `row` of a (nested) struct column, following `path` through its fields (any
/// integer or float type: an OccupancyGrid's resolution is float32, its width uint32).
fn number(array: &dyn Array, path: &[&str], row: usize) -> Result<f64, String> {
    let a = field(array, path)?;
    if a.is_null(row) {
        return Err(format!("`{}` is null", path.join(".")));
    }
    if let Some(f) = a.as_primitive_opt::<Float64Type>() {
        return Ok(f.value(row));
    }
    let one = arrow::compute::cast(&a.slice(row, 1), &DataType::Float64)
        .map_err(|_| format!("`{}` is {}, not a number", path.join("."), a.data_type()))?;
    Ok(one.as_primitive::<Float64Type>().value(0))
}

/// A pose at `row`: (x, y, heading). A struct with `position` and `orientation` (a Pose), one
/// with a `pose` inside (PoseStamped, PoseWithCovariance, a tracked person: followed down), or
/// one with `position` and `velocity` (a person of people_msgs: heading along the velocity).
fn pose_at(array: &dyn Array, row: usize) -> Result<(f64, f64, f64), String> {
    if !has_field(array, "position") && has_field(array, "pose") {
        return pose_at(field(array, &["pose"])?, row).map_err(|e| format!("pose: {e}"));
    }
    let n = |p: &[&str]| number(array, p, row);
    let (x, y) = (n(&["position", "x"])?, n(&["position", "y"])?);
    let heading = if has_field(array, "orientation") || !has_field(array, "velocity") {
        yaw_of(n(&["orientation", "z"])?, n(&["orientation", "w"])?)
    } else {
        n(&["velocity", "y"])?.atan2(n(&["velocity", "x"])?)
    };
    Ok((x, y, heading))
}

/// The elements of a list column at `row`.
fn list_at(col: &ArrayRef, row: usize) -> Result<ArrayRef, String> {
    match col.data_type() {
        DataType::List(_) => Ok(col.as_list::<i32>().value(row)),
        DataType::LargeList(_) => Ok(col.as_list::<i64>().value(row)),
        DataType::FixedSizeList(_, _) => Ok(col.as_fixed_size_list().value(row)),
        other => Err(format!("is {other}, not a list")),
    }
}

/// Which param names a column, for the refusal when it is missing.
const COLUMN_PARAMS: &[(&str, &str)] = &[
    (
        sn::CLEARANCE_COLUMN,
        "or set param `clearance` (the robot's radius in m)",
    ),
    (
        sn::BOUNDS_COLUMN,
        "or name an occupancy grid with `grid_column` and `grid_info_column`",
    ),
    (
        sn::OBSTACLES_COLUMN,
        "or name an occupancy grid with `grid_column` and `grid_info_column`",
    ),
];

fn column<'a>(frames: &'a Frames, name: &str) -> Result<&'a ArrayRef, String> {
    frames.column(name).ok_or_else(|| {
        let mut present: Vec<&str> = frames.columns.iter().map(|(f, _)| f.name().as_str()).collect();
        present.sort_unstable();
        let instead = COLUMN_PARAMS
            .iter()
            .find(|(c, _)| *c == name)
            .map_or("", |(_, what)| what);
        format!(
            "no column `{name}` {instead}: RLT* reads the scene from the frames; name the columns with the rlt params people_column, goal_column, grid_column (the frames have {})",
            if present.is_empty() { "no observation columns".to_string() } else { present.join(", ") }
        )
    })
}

/// An OccupancyGrid's obstacle map from its `info` and `data` columns at `row`.
fn grid_map(
    frames: &Frames,
    row: usize,
    (info, data, unknown): (&str, &str, Unknown),
    clearance: f64,
) -> Result<ObstacleMap, String> {
    let info_col = column(frames, info)?;
    let n = |p: &[&str]| number(info_col.as_ref(), p, row).map_err(|e| format!("{info}: {e}"));
    let (resolution, width, height) = (n(&["resolution"])?, n(&["width"])?, n(&["height"])?);
    let (ox, oy) = (n(&["origin", "position", "x"])?, n(&["origin", "position", "y"])?);
    let (qz, qw) = (n(&["origin", "orientation", "z"])?, n(&["origin", "orientation", "w"])?);
    // A rotated origin would need the lookups to rotate too; maps are saved unrotated.
    if yaw_of(qz, qw).abs() > 1e-6 {
        return Err(format!(
            "{info}: the map's origin is rotated ({:.4} rad); RLT* takes maps whose cells are aligned with the frame (origin yaw 0)",
            yaw_of(qz, qw)
        ));
    }
    let cells = list_at(column(frames, data)?, row).map_err(|e| format!("{data}: {e}"))?;
    let cells = arrow::compute::cast(&cells, &DataType::Int64).map_err(|_| {
        format!(
            "{data}: is a list of {}, not of integers (an OccupancyGrid's int8 data)",
            cells.data_type()
        )
    })?;
    let cells: Vec<i64> = cells
        .as_primitive::<Int64Type>()
        .iter()
        .map(|c| c.unwrap_or(-1))
        .collect();
    let grid = DistanceGrid::from_occupancy(ox, oy, resolution, width as usize, height as usize, &cells, unknown)
        .map_err(|e| format!("{info}, {data}: {e}"))?;
    ObstacleMap::from_grid(grid, clearance).map_err(|e| e.to_string())
}

/// The scene of the frame at `row`; its start is `start`.
fn scene_at(frames: &Frames, row: usize, start: Pose, columns: &SceneColumns) -> Result<Scene, String> {
    let people_name = columns.people.as_str();
    let people_list = list_at(column(frames, people_name)?, row).map_err(|e| format!("{people_name}: {e}"))?;
    let people = (0..people_list.len())
        .map(|i| {
            let (x, y, theta) = pose_at(people_list.as_ref(), i)?;
            Ok(Person { x, y, theta })
        })
        .collect::<Result<Vec<_>, String>>()
        .map_err(|e| format!("{people_name}: {e}"))?;
    let goal_name = columns.goal.as_str();
    let (gx, gy, gtheta) =
        pose_at(column(frames, goal_name)?.as_ref(), row).map_err(|e| format!("{goal_name}: {e}"))?;
    let clearance = match columns.clearance {
        Some(c) => c,
        None => column(frames, sn::CLEARANCE_COLUMN)?
            .as_primitive_opt::<Float64Type>()
            .filter(|c| c.is_valid(row))
            .map(|c| c.value(row))
            .ok_or_else(|| format!("{}: expected a float64", sn::CLEARANCE_COLUMN))?,
    };
    let map = match &columns.obstacles {
        ObstacleColumns::Discs => disc_map(frames, row, clearance)?,
        ObstacleColumns::Grid { info, data, unknown } => grid_map(frames, row, (info, data, *unknown), clearance)?,
    };
    Ok(Scene {
        people,
        start,
        goal: Pose::new(gx, gy, gtheta),
        map,
    })
}

/// The room and discs of `lfdpipe synth socialnav-*` recordings at `row`.
fn disc_map(frames: &Frames, row: usize, clearance: f64) -> Result<ObstacleMap, String> {
    let bounds = list_at(column(frames, sn::BOUNDS_COLUMN)?, row).map_err(|e| format!("{}: {e}", sn::BOUNDS_COLUMN))?;
    let b = bounds
        .as_primitive_opt::<Float64Type>()
        .filter(|b| b.len() == 4 && b.null_count() == 0)
        .ok_or_else(|| format!("{}: expected four float64 (x0, y0, x1, y1)", sn::BOUNDS_COLUMN))?;
    let discs_list =
        list_at(column(frames, sn::OBSTACLES_COLUMN)?, row).map_err(|e| format!("{}: {e}", sn::OBSTACLES_COLUMN))?;
    let discs = (0..discs_list.len())
        .map(|i| {
            let n = |f: &str| number(discs_list.as_ref(), &[f], i);
            Ok(Disc {
                x: n("x")?,
                y: n("y")?,
                r: n("radius")?,
            })
        })
        .collect::<Result<Vec<_>, String>>()
        .map_err(|e| format!("{}: {e}", sn::OBSTACLES_COLUMN))?;
    let room = Rect {
        x0: b.value(0),
        y0: b.value(1),
        x1: b.value(2),
        y1: b.value(3),
    };
    ObstacleMap::new(room, discs, Vec::new(), clearance).map_err(|e| e.to_string())
}

/// Reads the dataset in `dir`, each episode's scene from `columns`. A missing or malformed
/// scene column is a refusal (the user names the columns).
pub fn load(dir: &Path, columns: &SceneColumns) -> Result<Dataset, StageError> {
    let dataset = TableDataset::open(dir).stage_err()?;
    let (frames, episodes) = (&dataset.frames, &dataset.episodes);
    let (frames_path, episodes_path) = (&dataset.frames_path, &dataset.episodes_path);
    let names: Vec<&str> = frames.state_names.iter().map(String::as_str).collect();
    if names != ["x", "y", "theta"] {
        return Err(format!(
            "{}: the state must be the robot's pose [x, y, theta]; found [{}]",
            frames_path.display(),
            names.join(", ")
        )
        .into());
    }
    let mut data = Dataset {
        demos: Vec::new(),
        episode_index: Vec::new(),
        skipped: 0,
    };
    for ep in episodes {
        if ep.label != Label::Success {
            data.skipped += 1;
            continue;
        }
        let where_ = || format!("{} episode {}", frames_path.display(), ep.episode_index);
        let rows = dataset.frames_of(ep).stage_err()?;
        let (from, to) = (rows.start, rows.end);
        let path: Vec<Pose> = (from..to)
            .map(|r| {
                let s = frames.state_of(r);
                Pose::new(s[0] as f64, s[1] as f64, s[2] as f64)
            })
            .collect();
        if path.len() < 2 {
            return Err(format!("{}: a demonstrated path needs at least two frames", where_()).into());
        }
        let scene = scene_at(frames, from, path[0], columns)
            .map_err(|e| StageError::new(format!("{}: {e}", where_())).refusal())?;
        data.demos.push(Demo { scene, path });
        data.episode_index.push(ep.episode_index);
    }
    if data.demos.is_empty() {
        return Err(format!("{}: no successful episode to learn from", episodes_path.display()).into());
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfdpipe_algo::plan::Robot;
    use lfdpipe_formats::WriteFormat as Format;
    use lfdpipe_ingest::Input;
    use lfdpipe_ingest::{ingest_trajectories, TrajectoryMap};
    use lfdpipe_sim::socialnav::Scenario;
    use lfdpipe_sim::synth::socialnav::{demonstration, SocialNavSynth, UNICYCLE};
    use lfdpipe_sim::synth::{stem, write_episode, World};

    /// Synth → ingest → load gives back the simulator's paths (to f32, the frames' state type)
    /// and its scenes (people, goal, room, clearance and obstacles; headings through yaw
    /// quaternions), and skips the episodes without a path.
    #[test]
    fn synth_then_ingest_gives_back_the_simulators_paths_and_scenes() {
        for (robot, format) in [(Robot::Holonomic, Format::Mcap), (UNICYCLE, Format::Ros1)] {
            let world = SocialNavSynth {
                name: "socialnav-test",
                summary: "",
                robot,
                scenario: Scenario::UnknownWeightsAndFeatures,
                vertices: 300,
            };
            let dir = tempfile::tempdir().unwrap();
            let rec = dir.path().join("rec");
            std::fs::create_dir_all(&rec).unwrap();
            let mut inputs = Vec::new();
            for k in 0..3 {
                let w = write_episode(&world.episode(11, k), format, &rec, &stem(world.name, k)).unwrap();
                inputs.push(Input {
                    display: w.path.display().to_string(),
                    path: w.path,
                });
            }
            let map = TrajectoryMap::parse(&world.map_toml(), &rec.join("map.toml")).unwrap();
            let out = dir.path().join("data");
            ingest_trajectories(&inputs, &map, &out, 1, false, &|_| {}).unwrap();
            let data = load(&out, &SceneColumns::default()).unwrap();
            let mut expected = Vec::new();
            for k in 0..3u64 {
                if let Ok(d) = demonstration(robot, world.scenario, world.vertices, 11, k) {
                    expected.push((k as i64, d));
                }
            }
            assert!(!expected.is_empty());
            assert_eq!(data.skipped, 3 - expected.len());
            assert_eq!(data.episode_index, expected.iter().map(|e| e.0).collect::<Vec<_>>());
            for (got, (_, want)) in data.demos.iter().zip(&expected) {
                assert_eq!(got.path.len(), want.path.len());
                for (a, b) in got.path.iter().zip(&want.path) {
                    let tol = 1e-6 * (1.0 + b.x.abs().max(b.y.abs()));
                    assert!((a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol, "{a:?} {b:?}");
                    assert!((a.theta - b.theta).abs() < 1e-6, "{a:?} {b:?}");
                }
                let (g, w) = (&got.scene, &want.scene);
                assert_eq!(g.map, w.map);
                assert_eq!(g.people.len(), w.people.len());
                for (p, q) in g.people.iter().zip(&w.people) {
                    assert_eq!((p.x, p.y), (q.x, q.y));
                    assert!((p.theta - q.theta).abs() < 1e-12, "{p:?} {q:?}");
                }
                assert_eq!((g.goal.x, g.goal.y), (w.goal.x, w.goal.y));
                assert!(g.goal.theta.abs() < 1e-12 && w.goal.theta == 0.0);
                assert_eq!(g.start, got.path[0]);
            }
        }
    }
}
