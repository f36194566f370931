use lfdpipe_algo::AlgoError;
use std::path::PathBuf;

/// Errors of the simulated worlds and of writing their demonstrations, by cause.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// An option is out of range or names nothing known: an unknown world or scenario, a number
    /// of episodes outside 1..=`MAX_EPISODES`.
    #[error("{0}")]
    Config(String),
    /// A world cannot be built as asked: a tabular world's model does not hold together, a
    /// Nav-World sketch names no landmark or one that is not there.
    #[error("{0}")]
    World(String),
    /// The output folder holds recordings of an earlier run that this run would not replace
    /// (`stale`: their names, sorted).
    #[error(
        "{} already holds recordings of an earlier run that this one would not replace ({}); remove them or choose an empty --out",
        .dir.display(),
        some_of(.stale)
    )]
    StaleRecordings { dir: PathBuf, stale: Vec<String> },
    /// A file or folder of the output could not be made: `doing` is what was tried ("create",
    /// "write").
    #[error("cannot {doing} {}: {source}", .path.display())]
    Io {
        doing: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Writing a recording failed.
    #[error("{0}")]
    Record(#[from] lfdpipe_formats::RecordError),
    /// The ground-truth demonstration of episode `episode` could not be planned.
    #[error("ground-truth demonstration {episode}: {source}")]
    GroundTruth {
        episode: u64,
        #[source]
        source: AlgoError,
    },
    /// An algorithm refused (an MDP that does not hold together, a scene it cannot map, …).
    #[error("{0}")]
    Algo(#[from] AlgoError),
}

/// The first three names, and `…` after them if there are more.
fn some_of(names: &[String]) -> String {
    let mut s = names.iter().take(3).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > 3 {
        s.push_str(", …");
    }
    s
}

impl SimError {
    /// An option out of range ([`SimError::Config`]).
    pub fn config(message: impl Into<String>) -> Self {
        SimError::Config(message.into())
    }

    /// A world that cannot be built as asked ([`SimError::World`]).
    pub fn world(message: impl Into<String>) -> Self {
        SimError::World(message.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_recordings_are_listed_up_to_three() {
        let names = |n: usize| (0..n).map(|k| format!("navworld_{k:04}.mcap")).collect::<Vec<_>>();
        let e = SimError::StaleRecordings {
            dir: PathBuf::from("out"),
            stale: names(2),
        };
        assert_eq!(
            e.to_string(),
            "out already holds recordings of an earlier run that this one would not replace (navworld_0000.mcap, navworld_0001.mcap); remove them or choose an empty --out"
        );
        let e = SimError::StaleRecordings {
            dir: PathBuf::from("out"),
            stale: names(5),
        };
        assert!(
            e.to_string()
                .contains("(navworld_0000.mcap, navworld_0001.mcap, navworld_0002.mcap, …); remove"),
            "{e}"
        );
    }

    #[test]
    fn io_errors_say_what_was_tried_on_which_path() {
        let e = SimError::Io {
            doing: "create",
            path: PathBuf::from("out/x"),
            source: std::io::Error::other("disk full"),
        };
        assert_eq!(e.to_string(), "cannot create out/x: disk full");
    }
}
