//! History windows: each frame's input row is the last `history` frames of its episode, oldest
//! first (`[x_{t−T+1}, …, x_{t−1}, x_t]`). Frames before an episode's first repeat its first
//! frame, so every frame has a full row and an episode never sees another's frames.

use crate::{AlgoError, Result};

/// The windowed rows of episodes laid end to end: `frames` is `Σ lengths × width` (row-major),
/// the result `Σ lengths × (history · width)`.
pub fn windows(frames: &[f32], width: usize, lengths: &[usize], history: usize) -> Result<Vec<f32>> {
    if history == 0 {
        return Err(AlgoError::config(
            "param `history` must be at least 1 (1: the current frame only)",
        ));
    }
    let n: usize = lengths.iter().sum();
    if width == 0 || frames.len() != n * width {
        return Err(AlgoError::input(format!(
            "{} input values are not Σ lengths × width = {n} × {width}",
            frames.len()
        )));
    }
    let mut out = Vec::with_capacity(n * width * history);
    let mut start = 0;
    for &len in lengths {
        for t in 0..len {
            for lag in (0..history).rev() {
                let row = start + t.saturating_sub(lag);
                out.extend_from_slice(&frames[row * width..(row + 1) * width]);
            }
        }
        start += len;
    }
    Ok(out)
}

/// The name of window column `lag` steps back of element `name`: `name@t` for the current
/// frame, `name@t-1` for the one before, …
pub fn lagged_name(name: &str, lag: usize) -> String {
    if lag == 0 {
        format!("{name}@t")
    } else {
        format!("{name}@t-{lag}")
    }
}

/// The names of the windowed columns, in their order, for per-frame elements `names`.
pub fn window_names(names: &[String], history: usize) -> Vec<String> {
    (0..history)
        .rev()
        .flat_map(|lag| names.iter().map(move |n| lagged_name(n, lag)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_stay_in_their_episode_and_repeat_its_first_frame() {
        // Two episodes of 3 and 2 frames, 2 values per frame: frame k is (k, 10k).
        let frames: Vec<f32> = (0..5).flat_map(|k| [k as f32, 10.0 * k as f32]).collect();
        let w = windows(&frames, 2, &[3, 2], 3).unwrap();
        let rows: Vec<&[f32]> = w.chunks(6).collect();
        assert_eq!(rows[0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(rows[1], [0.0, 0.0, 0.0, 0.0, 1.0, 10.0]);
        assert_eq!(rows[2], [0.0, 0.0, 1.0, 10.0, 2.0, 20.0]);
        // The second episode starts afresh: frame 3 repeated, never frame 2.
        assert_eq!(rows[3], [3.0, 30.0, 3.0, 30.0, 3.0, 30.0]);
        assert_eq!(rows[4], [3.0, 30.0, 3.0, 30.0, 4.0, 40.0]);
        assert_eq!(windows(&frames, 2, &[3, 2], 1).unwrap(), frames);
        assert!(windows(&frames, 2, &[3, 2], 0)
            .unwrap_err()
            .to_string()
            .contains("history"));
        assert!(windows(&frames, 2, &[3, 3], 1).is_err());
    }

    #[test]
    fn names_say_how_far_back() {
        let names = vec!["s[0]".to_string(), "s[1]".to_string()];
        assert_eq!(window_names(&names, 2), ["s[0]@t-1", "s[1]@t-1", "s[0]@t", "s[1]@t"]);
    }
}
