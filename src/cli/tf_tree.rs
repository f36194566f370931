//! `lfdpipe inspect RECORDING --tf`: the recording's TF trees, as text or JSON.

use anyhow::{bail, Result};
use std::path::Path;

pub fn inspect(file: &Path, json: bool) -> Result<i32> {
    if lfdpipe_table::is_parquet(file) {
        bail!(
            "{}: --tf shows the TF tree of a recording (.mcap, .bag, a ROS 2 bag folder), not of a Parquet table",
            file.display()
        );
    }
    let trees = lfdpipe_ingest::tf_tree(file)?;
    if json {
        println!(
            "{}",
            serde_json::json!({"recording": file.display().to_string(), "trees": trees})
        );
    } else {
        for t in &trees {
            print!("{}", t.render());
        }
    }
    Ok(0)
}
