//! The social learners' view of a trajectory dataset: per episode, the tracked people of every
//! frame (the `observation.people` column) and the pilot's (v, ω) (the `action` column), in
//! frame order. `lfdpipe synth social-group | social-follow` + `ingest --map` write such tables;
//! so does any recording whose people topic the map file maps to `observation.people`.

use arrow::array::{Array, AsArray, BooleanArray, Float32Array, StructArray};
use arrow::datatypes::DataType;
use lfdpipe_algo::social::{Episode, Person};
use lfdpipe_pipeline::StageError;
use lfdpipe_pipeline::StageResultExt;
use lfdpipe_table::Frames;
use std::path::{Path, PathBuf};

/// The people column's name in the frames table.
pub const PEOPLE: &str = "observation.people";

/// `frames.parquet` of a dataset: `path` itself if it is a file, else `path/frames.parquet`.
pub fn frames_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("frames.parquet")
    } else {
        path.to_path_buf()
    }
}

/// Reads the episodes of a frames table (a `frames.parquet` or a dataset directory holding one).
pub fn read(path: &Path) -> Result<Vec<Episode>, StageError> {
    let file = frames_path(path);
    if !file.is_file() {
        return Err(format!(
            "{}: not found; the dep must be a trajectory dataset (what `lfdpipe ingest --map` writes) or its frames.parquet",
            file.display()
        )
        .into());
    }
    let frames = Frames::read(&file).stage_err()?;
    episodes(&frames).in_file(&file)
}

/// [`read`], with the error as its message.
pub fn load(path: &Path) -> Result<Vec<Episode>, String> {
    read(path).map_err(|e| e.to_string())
}

/// The episodes of `frames`, in the order of the table (one per run of equal `episode_index`).
pub fn episodes(frames: &Frames) -> Result<Vec<Episode>, String> {
    if frames.action_names.len() != 2 {
        return Err(format!(
            "the action has {} elements ({}); the social learners take (v, ω): map the command's linear.x and angular.z",
            frames.action_names.len(),
            frames.action_names.join(", ")
        ));
    }
    let column = frames.column(PEOPLE).ok_or_else(|| {
        format!(
            "no `{PEOPLE}` column; ingest the recordings with a map file whose [columns] maps the people topic, e.g. \"{PEOPLE}\" = {{ topic = \"/people\", field = \"people\" }}"
        )
    })?;
    let people = people_per_frame(column.as_ref())?;
    let mut out: Vec<Episode> = Vec::new();
    for (row, step) in people.into_iter().enumerate() {
        let e = frames.episode_index[row];
        let a = frames.action_of(row);
        if out.last().map(|l| l.episode_index) != Some(e) {
            if out.iter().any(|l| l.episode_index == e) {
                return Err(format!(
                    "episode {e} is split over rows that are not consecutive (row {row}); frames must be grouped by episode"
                ));
            }
            out.push(Episode {
                episode_index: e,
                ..Episode::default()
            });
        }
        if let Some(ep) = out.last_mut() {
            ep.people.push(step);
            ep.actions.push([a[0], a[1]]);
        }
    }
    Ok(out)
}

/// The column as one `Vec<Person>` per row; a null row (no tracker message) is an empty list.
fn people_per_frame(column: &dyn Array) -> Result<Vec<Vec<Person>>, String> {
    let wrong = || {
        format!(
            "`{PEOPLE}` has type {}; it must be a list of {{rho, phi, rho_dot, phi_dot: float32, primary: bool}}",
            column.data_type()
        )
    };
    let DataType::List(_) = column.data_type() else {
        return Err(wrong());
    };
    let list = column.as_list::<i32>();
    let items: &StructArray = list.values().as_struct_opt().ok_or_else(wrong)?;
    let f32_field = |name: &str| -> Result<&Float32Array, String> {
        items
            .column_by_name(name)
            .and_then(|c| c.as_any().downcast_ref::<Float32Array>())
            .ok_or_else(wrong)
    };
    let (rho, phi, rho_dot, phi_dot) = (
        f32_field("rho")?,
        f32_field("phi")?,
        f32_field("rho_dot")?,
        f32_field("phi_dot")?,
    );
    let primary: &BooleanArray = items
        .column_by_name("primary")
        .and_then(|c| c.as_any().downcast_ref::<BooleanArray>())
        .ok_or_else(wrong)?;
    let offsets = list.value_offsets();
    let mut out = Vec::with_capacity(list.len());
    for row in 0..list.len() {
        if list.is_null(row) {
            out.push(Vec::new());
            continue;
        }
        let (from, to) = (offsets[row] as usize, offsets[row + 1] as usize);
        let mut step = Vec::with_capacity(to - from);
        for i in from..to {
            let any_null = [rho.is_null(i), phi.is_null(i), rho_dot.is_null(i), phi_dot.is_null(i)].contains(&true);
            if items.is_null(i) || any_null {
                return Err(format!("`{PEOPLE}` row {row}: a person with a null field"));
            }
            step.push(Person {
                rho: rho.value(i),
                phi: phi.value(i),
                rho_dot: rho_dot.value(i),
                phi_dot: phi_dot.value(i),
                primary: primary.is_valid(i) && primary.value(i),
            });
        }
        out.push(step);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{ArrayRef, ListArray};
    use arrow::buffer::{NullBuffer, OffsetBuffer};
    use arrow::datatypes::Field;
    use lfdpipe_table::tables::person_type;
    use std::sync::Arc;

    fn person(rho: f32, primary: bool) -> Person {
        Person {
            rho,
            phi: -rho,
            rho_dot: 0.5 * rho,
            phi_dot: 0.25,
            primary,
        }
    }

    /// A people column of these rows (None = a null row).
    fn column(rows: &[Option<Vec<Person>>]) -> (Field, ArrayRef) {
        let all: Vec<Person> = rows.iter().flatten().flatten().copied().collect();
        let f = |g: fn(&Person) -> f32| Arc::new(Float32Array::from(all.iter().map(g).collect::<Vec<_>>())) as ArrayRef;
        let DataType::Struct(fields) = person_type() else {
            unreachable!()
        };
        let items = StructArray::new(
            fields,
            vec![
                f(|p| p.rho),
                f(|p| p.phi),
                f(|p| p.rho_dot),
                f(|p| p.phi_dot),
                Arc::new(BooleanArray::from(all.iter().map(|p| p.primary).collect::<Vec<_>>())),
            ],
            None,
        );
        let item = Arc::new(Field::new("item", person_type(), false));
        let lengths = rows.iter().map(|r| r.as_ref().map_or(0, |v| v.len()));
        let nulls = NullBuffer::from(rows.iter().map(|r| r.is_some()).collect::<Vec<_>>());
        let list = ListArray::new(
            item.clone(),
            OffsetBuffer::from_lengths(lengths),
            Arc::new(items),
            Some(nulls),
        );
        (Field::new(PEOPLE, DataType::List(item), true), Arc::new(list))
    }

    fn frames(episodes: &[i64], actions: usize) -> Frames {
        let mut f = Frames {
            fps: 10.0,
            state_names: vec!["v".into()],
            action_names: (0..actions).map(|i| format!("a{i}")).collect(),
            ..Frames::default()
        };
        for (row, &e) in episodes.iter().enumerate() {
            let a: Vec<f32> = (0..actions).map(|i| row as f32 + i as f32 / 10.0).collect();
            f.push(e, row as i64, row as i64, &[0.0], &a);
        }
        f
    }

    #[test]
    fn episodes_hold_each_frames_people_and_action() {
        let mut f = frames(&[0, 0, 3], 2);
        f.columns.push(column(&[
            Some(vec![person(1.0, true), person(2.0, false)]),
            None,
            Some(vec![person(3.0, false)]),
        ]));
        let eps = episodes(&f).unwrap();
        assert_eq!(eps.len(), 2);
        assert_eq!(eps[0].episode_index, 0);
        assert_eq!(eps[0].people, vec![vec![person(1.0, true), person(2.0, false)], vec![]]);
        assert_eq!(eps[0].actions, vec![[0.0, 0.1], [1.0, 1.1]]);
        assert_eq!((eps[1].episode_index, eps[1].len()), (3, 1));
        assert_eq!(eps[1].people[0], vec![person(3.0, false)]);
        // Through a file too.
        let dir = tempfile::tempdir().unwrap();
        f.write(&dir.path().join("frames.parquet")).unwrap();
        assert_eq!(load(dir.path()).unwrap(), eps);
    }

    #[test]
    fn what_is_missing_or_wrong_is_named() {
        let e = episodes(&frames(&[0], 2)).unwrap_err();
        assert!(e.contains(PEOPLE) && e.contains("[columns]"), "{e}");
        let mut f = frames(&[0], 3);
        f.columns.push(column(&[Some(vec![])]));
        assert!(episodes(&f).unwrap_err().contains("3 elements"));
        let mut f = frames(&[0, 1, 0], 2);
        f.columns.push(column(&[None, None, None]));
        assert!(episodes(&f).unwrap_err().contains("not consecutive"));
        let dir = tempfile::tempdir().unwrap();
        assert!(load(dir.path()).unwrap_err().contains("not found"));
    }
}
