//! RLT*'s view of a trajectory dataset (a directory with frames.parquet and episodes.parquet,
//! as `ingest --map` writes it from `lfdpipe synth socialnav-*` recordings): one demonstration
//! per successful episode, its path the frames' (x, y, θ) states, its scene — people, goal,
//! room and obstacles — rebuilt from the `observation.*` columns of its first frame (see
//! `synth::socialnav` for the columns).

use arrow::array::{Array, ArrayRef, AsArray, StructArray};
use arrow::datatypes::{DataType, Float64Type};
use lfdpipe_algo::plan::{Disc, ObstacleMap, Pose, Rect};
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

/// One f64 at `row` of a (nested) struct column, following `path` through its fields.
fn number(array: &dyn Array, path: &[&str], row: usize) -> Result<f64, String> {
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
    let f = a
        .as_primitive_opt::<Float64Type>()
        .ok_or_else(|| format!("`{}` is {}, not float64", path.join("."), a.data_type()))?;
    if f.is_null(row) {
        return Err(format!("`{}` is null", path.join(".")));
    }
    Ok(f.value(row))
}

/// A pose struct (`position`, `orientation`) at `row`: (x, y, yaw).
fn pose_at(array: &dyn Array, row: usize) -> Result<(f64, f64, f64), String> {
    let n = |p: &[&str]| number(array, p, row);
    let yaw = yaw_of(n(&["orientation", "z"])?, n(&["orientation", "w"])?);
    Ok((n(&["position", "x"])?, n(&["position", "y"])?, yaw))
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

fn column<'a>(frames: &'a Frames, name: &str) -> Result<&'a ArrayRef, String> {
    frames.column(name).ok_or_else(|| {
        format!("no column `{name}`: RLT* needs the scene in the frames (ingest `lfdpipe synth socialnav-*` recordings with their map.toml)")
    })
}

/// The scene of the frame at `row`; its start is `start`.
fn scene_at(frames: &Frames, row: usize, start: Pose) -> Result<Scene, String> {
    let people_col = column(frames, sn::PEOPLE_COLUMN)?;
    let people_list = list_at(people_col, row).map_err(|e| format!("{}: {e}", sn::PEOPLE_COLUMN))?;
    let people = (0..people_list.len())
        .map(|i| {
            let (x, y, theta) = pose_at(people_list.as_ref(), i)?;
            Ok(Person { x, y, theta })
        })
        .collect::<Result<Vec<_>, String>>()
        .map_err(|e| format!("{}: {e}", sn::PEOPLE_COLUMN))?;
    let (gx, gy, gtheta) =
        pose_at(column(frames, sn::GOAL_COLUMN)?.as_ref(), row).map_err(|e| format!("{}: {e}", sn::GOAL_COLUMN))?;
    let bounds = list_at(column(frames, sn::BOUNDS_COLUMN)?, row).map_err(|e| format!("{}: {e}", sn::BOUNDS_COLUMN))?;
    let b = bounds
        .as_primitive_opt::<Float64Type>()
        .filter(|b| b.len() == 4 && b.null_count() == 0)
        .ok_or_else(|| format!("{}: expected four float64 (x0, y0, x1, y1)", sn::BOUNDS_COLUMN))?;
    let clearance = column(frames, sn::CLEARANCE_COLUMN)?
        .as_primitive_opt::<Float64Type>()
        .filter(|c| c.is_valid(row))
        .map(|c| c.value(row))
        .ok_or_else(|| format!("{}: expected a float64", sn::CLEARANCE_COLUMN))?;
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
    Ok(Scene {
        people,
        start,
        goal: Pose::new(gx, gy, gtheta),
        map: ObstacleMap::new(room, discs, Vec::new(), clearance).map_err(|e| e.to_string())?,
    })
}

/// Reads the dataset in `dir`.
pub fn load(dir: &Path) -> Result<Dataset, StageError> {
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
        let scene = scene_at(frames, from, path[0]).map_err(|e| format!("{}: {e}", where_()))?;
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
            let data = load(&out).unwrap();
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
