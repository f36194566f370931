//! Numeric frame columns by name: `observation.state` or any numeric (float or integer) scalar
//! or fixed-size list column of frames.parquet, as per-frame values with their element names. Shared by the
//! stages that learn from columns the user names (bc's inputs, mdp's column features).

use arrow::array::{Array, AsArray};
use arrow::datatypes::{DataType, Float32Type, Float64Type};
use lfdpipe_table::Frames;

/// The state column's name.
pub const STATE: &str = "observation.state";

/// Columns that are keys or the target, never inputs or features.
pub const NOT_INPUTS: &[&str] = &["episode_index", "frame_index", "index", "timestamp", "t_ns", "action"];

/// One numeric column: `names` is `Some` for a vector column (its elements' names), `None`
/// for a scalar one; `values` holds `len × width` numbers, frame by frame.
#[derive(Debug, Clone)]
pub struct NumericColumn {
    pub names: Option<Vec<String>>,
    pub values: Vec<f32>,
}

impl NumericColumn {
    pub fn width(&self) -> usize {
        self.names.as_ref().map_or(1, Vec::len)
    }
}

/// Floats and integers (a recorded count or index is a number too), not booleans.
fn is_number(t: &DataType) -> bool {
    t.is_floating() || t.is_integer()
}

/// The frame columns that are numbers: the state and every numeric scalar or fixed-size list.
pub fn numeric_columns(f: &Frames) -> Vec<String> {
    let mut out = vec![STATE.to_string()];
    for (field, _) in &f.columns {
        let numeric = match field.data_type() {
            DataType::FixedSizeList(item, _) => is_number(item.data_type()),
            t => is_number(t),
        };
        if numeric && !NOT_INPUTS.contains(&field.name().as_str()) {
            out.push(field.name().clone());
        }
    }
    out
}

/// Column `name` of the frames; an error calls it `what` (e.g. "input column"), says why it
/// cannot be used and lists the columns that can, naming `param` (the param that asked for it).
pub fn numeric_column(f: &Frames, name: &str, what: &str, param: &str) -> Result<NumericColumn, String> {
    if name == STATE {
        return Ok(NumericColumn {
            names: Some(f.state_names.clone()),
            values: f.state.clone(),
        });
    }
    let there = || numeric_columns(f).join(", ");
    if NOT_INPUTS.contains(&name) {
        return Err(format!(
            "{what} `{name}` is a key or the target; {param} can be: {}",
            there()
        ));
    }
    let (field, array) = f.columns.iter().find(|(fl, _)| fl.name() == name).ok_or_else(|| {
        format!(
            "{what} `{name}`: the frames have no such column; {param} can be: {}",
            there()
        )
    })?;
    let refuse = |why: &str| {
        format!(
            "{what} `{name}` {why}; {param} are numeric scalars or fixed-size numeric lists: {}",
            there()
        )
    };
    if array.null_count() > 0 {
        return Err(refuse("has null values"));
    }
    let floats = |a: &dyn Array| -> Option<Vec<f32>> {
        match a.data_type() {
            DataType::Float32 => Some(a.as_primitive::<Float32Type>().values().to_vec()),
            t if is_number(t) => {
                let cast = arrow::compute::cast(a, &DataType::Float64).ok()?;
                Some(
                    cast.as_primitive::<Float64Type>()
                        .values()
                        .iter()
                        .map(|&v| v as f32)
                        .collect(),
                )
            }
            _ => None,
        }
    };
    match field.data_type() {
        DataType::FixedSizeList(_, w) => {
            let list = array.as_fixed_size_list();
            let w = *w as usize;
            let values = list.values();
            if values.null_count() > 0 {
                return Err(refuse("has null elements"));
            }
            let all = floats(values.as_ref()).ok_or_else(|| refuse("holds no numbers"))?;
            let start = list.offset() * w;
            let names = lfdpipe_table::tables::element_names(field)
                .filter(|n| n.len() == w)
                .unwrap_or_else(|| (0..w).map(|i| format!("{name}[{i}]")).collect());
            Ok(NumericColumn {
                names: Some(names),
                values: all[start..start + list.len() * w].to_vec(),
            })
        }
        _ => {
            let all = floats(array.as_ref()).ok_or_else(|| refuse(&format!("is {}", field.data_type())))?;
            Ok(NumericColumn {
                names: None,
                values: all,
            })
        }
    }
}
