//! What the trainer reads batches from ([`BatchSource`]): a deterministic sequence of batches per
//! epoch, each with the scenes the source had to leave out of it ([`Loaded`]), so a run over many
//! scenes can skip a bad one without dying and still report how many it skipped.

/// A scene left out of a batch or a prediction run: its id and why it could not be featurised.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedScene {
    pub scenario_id: String,
    pub reason: String,
}

impl std::fmt::Display for SkippedScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.scenario_id, self.reason)
    }
}

/// One batch from a source and the scenes dropped from it (the batch holds the others).
#[derive(Debug, Clone)]
pub struct Loaded<T> {
    pub batch: T,
    pub skipped: Vec<SkippedScene>,
    /// Batch indices of the source this item stands for: 1, or more where the source merged
    /// batches that had nothing to train on into this one (`train::stream`); the trainer's
    /// position in the epoch advances by it.
    pub span: usize,
}

impl<T> Loaded<T> {
    /// A batch nothing was dropped from.
    pub fn whole(batch: T) -> Self {
        Self::new(batch, Vec::new())
    }

    /// One batch of the source and the scenes dropped from it.
    pub fn new(batch: T, skipped: Vec<SkippedScene>) -> Self {
        Loaded {
            batch,
            skipped,
            span: 1,
        }
    }
}

/// A batch none of whose scenes could be featurised (any model's source): names the batch, its
/// epoch and every scene with its reason.
#[derive(Debug, thiserror::Error)]
#[error("no scene of batch {batch} (epoch {epoch}) could be featurised: {}", list(.failures))]
pub struct EmptyBatchError {
    pub epoch: u64,
    pub batch: usize,
    pub failures: Vec<SkippedScene>,
}

fn list(v: &[SkippedScene]) -> String {
    v.iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Batches per epoch, deterministic given the epoch.
pub trait BatchSource<T> {
    /// Why a batch could not be made at all (it should name the batch and its scenes).
    type Error: std::error::Error + Send + Sync + 'static;

    fn num_batches(&self, epoch: u64) -> usize;

    /// The batches of epoch `ctx.epoch` from index `start` on. `ctx` is the context of the step that
    /// trains batch `start`; `ctx.ahead(i)` is the one of batch `start + i` (for data-side
    /// schedules over training progress).
    fn batches(
        &self,
        ctx: &super::TrainContext,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<Loaded<T>, Self::Error>> + '_>;
}
