/// Errors of the algorithms, by what went wrong, so a caller can tell a setting out of range
/// from data that does not fit or from a search that found nothing. Each says what is wrong in
/// words a user can act on, and names the parameter where one is to blame.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AlgoError {
    /// A setting or parameter is out of range or unknown: a learning rate that is not positive,
    /// a discount outside [0, 1], `conv_layers` outside 1..=16, an unknown method name, a
    /// training device without autodiff.
    #[error("{0}")]
    Config(String),
    /// The data does not fit: shapes and lengths that disagree, NaN or other non-finite values,
    /// no demonstrations or empty ones, an index (state, action, sub-task) out of range.
    #[error("{0}")]
    Input(String),
    /// The problem is larger than the algorithm can index (more than 2³² states or vertices, a
    /// grid or image over its cell limit, a size whose product overflows).
    #[error("{0}")]
    TooLarge(String),
    /// A planner found no path: RRT* reached no goal region, A* found no path on its grid.
    #[error("{0}")]
    NoPath(String),
    /// No alignment of a demonstration with its sketch is possible.
    #[error(
        "no alignment with the sketch is possible (fewer steps than sub-tasks, or every path has zero probability)"
    )]
    NoAlignment,
    /// IRL's weights diverged at `iteration`: the reward they give is not finite.
    #[error("iteration {iteration}: the weights diverged ({source}); lower learning_rate")]
    Diverged {
        iteration: usize,
        #[source]
        source: Box<AlgoError>,
    },
    /// IRL's planning failed at `iteration`, maybe because the weights diverged.
    #[error("iteration {iteration}: {source} (the weights may have diverged; lower learning_rate)")]
    InIteration {
        iteration: usize,
        #[source]
        source: Box<AlgoError>,
    },
    /// Demonstration `index` (of the demonstrations given) is the one at fault.
    #[error("demonstration {index}: {source}")]
    InDemonstration {
        index: usize,
        #[source]
        source: Box<AlgoError>,
    },
    /// Weights cannot be saved, or saved weights are unreadable or do not fit the model.
    #[error("{0}")]
    Weights(String),
    /// burn's SafeTensors store failed; `context` says at what.
    #[cfg(feature = "nn")]
    #[error("{context}: {source}")]
    Store {
        context: &'static str,
        #[source]
        source: burn::store::SafetensorsStoreError,
    },
    /// JSON could not be read or written; `context` says what it was.
    #[error("{context}: {source}")]
    Json {
        context: &'static str,
        #[source]
        source: serde_json::Error,
    },
    /// forust-ml (the GBR trees) failed; `context` says at what.
    #[error("{context}: {source}")]
    Gbr {
        context: &'static str,
        #[source]
        source: forust_ml::errors::ForustError,
    },
    /// The k-d tree of a planner refused a pose.
    #[error("k-d tree: {0:?}")]
    KdTree(#[from] kiddo::kd_tree::ConstructionError),
    /// An invariant the algorithm keeps itself was broken: a bug in lfdpipe, not bad input.
    #[error("{0}")]
    Internal(String),
}

impl AlgoError {
    /// A setting out of range ([`AlgoError::Config`]).
    pub fn config(message: impl Into<String>) -> Self {
        AlgoError::Config(message.into())
    }

    /// Data that does not fit ([`AlgoError::Input`]).
    pub fn input(message: impl Into<String>) -> Self {
        AlgoError::Input(message.into())
    }

    /// A problem too large to index ([`AlgoError::TooLarge`]).
    pub fn too_large(message: impl Into<String>) -> Self {
        AlgoError::TooLarge(message.into())
    }

    /// A planner that found no path ([`AlgoError::NoPath`]).
    pub fn no_path(message: impl Into<String>) -> Self {
        AlgoError::NoPath(message.into())
    }

    /// Weights that cannot be saved or loaded ([`AlgoError::Weights`]).
    pub fn weights(message: impl Into<String>) -> Self {
        AlgoError::Weights(message.into())
    }

    /// A broken invariant ([`AlgoError::Internal`]).
    pub fn internal(message: impl Into<String>) -> Self {
        AlgoError::Internal(message.into())
    }

    /// `self`, as the error of demonstration `index`.
    pub fn in_demonstration(self, index: usize) -> Self {
        AlgoError::InDemonstration {
            index,
            source: Box::new(self),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrappers_put_their_context_in_front_of_the_cause() {
        let e = AlgoError::input("states and actions do not have the same number of steps").in_demonstration(3);
        assert_eq!(
            e.to_string(),
            "demonstration 3: states and actions do not have the same number of steps"
        );
        let source = std::error::Error::source(&e).map(ToString::to_string);
        assert_eq!(
            source.as_deref(),
            Some("states and actions do not have the same number of steps")
        );
        let e = AlgoError::Diverged {
            iteration: 7,
            source: Box::new(AlgoError::input("w[0] = NaN is not finite")),
        };
        assert_eq!(
            e.to_string(),
            "iteration 7: the weights diverged (w[0] = NaN is not finite); lower learning_rate"
        );
        let e = AlgoError::InIteration {
            iteration: 2,
            source: Box::new(AlgoError::input(
                "reward[0] (state 0) is NaN; rewards must be finite or −∞",
            )),
        };
        assert_eq!(
            e.to_string(),
            "iteration 2: reward[0] (state 0) is NaN; rewards must be finite or −∞ (the weights may have diverged; lower learning_rate)"
        );
    }

    #[test]
    fn messages_are_the_words_given() {
        assert_eq!(
            AlgoError::config("filters must be positive").to_string(),
            "filters must be positive"
        );
        assert!(matches!(AlgoError::config("x"), AlgoError::Config(m) if m == "x"));
        assert!(matches!(AlgoError::input("x"), AlgoError::Input(_)));
        assert!(matches!(AlgoError::too_large("x"), AlgoError::TooLarge(_)));
        assert!(matches!(AlgoError::no_path("x"), AlgoError::NoPath(_)));
        assert!(matches!(AlgoError::weights("x"), AlgoError::Weights(_)));
        assert!(matches!(AlgoError::internal("x"), AlgoError::Internal(_)));
        let e = AlgoError::KdTree(kiddo::kd_tree::ConstructionError::UnsplittableBucket { split_dim: 1 });
        assert_eq!(e.to_string(), "k-d tree: UnsplittableBucket { split_dim: 1 }");
    }

    #[test]
    fn errors_cross_threads_as_boxed_errors() {
        fn boxed(e: AlgoError) -> Box<dyn std::error::Error + Send + Sync> {
            e.into()
        }
        assert_eq!(
            boxed(AlgoError::NoAlignment).to_string(),
            "no alignment with the sketch is possible (fewer steps than sub-tasks, or every path has zero probability)"
        );
    }
}
