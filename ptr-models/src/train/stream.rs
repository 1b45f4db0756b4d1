//! Streaming training data (DESIGN.md section 8; issue 19 item 1): a [`BatchSource`] over TFRecord
//! shards that never holds the dataset in memory. Each epoch reads the shards in a seeded order
//! through a seeded shuffle buffer of raw records (tf.data's `shuffle`, as `DatasetReader`), cuts
//! the stream into batches of `batch_size` records, and decodes and featurises the batches on
//! worker threads ahead of the step (`features::batch::PrefetchLoader`, delivered in order).
//!
//! - Memory: the shuffle buffer of raw records, plus `workers * prefetch` batches in flight; it
//!   does not grow with the number of scenarios.
//! - Determinism: the batches of an epoch depend only on the shards, the seed and the epoch (not on
//!   the number of workers or their timing); a resumed run skips the raw records of the batches it
//!   already trained without decoding them, so it sees exactly the batches an uninterrupted run
//!   would.
//! - Bad records: a record that fails its framing, protobuf decode or validation is left out of
//!   its batch, named in the batch's `skipped` list (file, record, why) and counted in
//!   [`StreamSource::bad_records`]; a batch with no good record is served merged into the next one
//!   (`Loaded::span` covers both), so a long run never dies on bad data (failures after the
//!   epoch's last good record have no batch to join and are counted only).
//! - Epoch length: `batches_per_epoch`, or the records counted once by a framing scan at
//!   construction (headers only; plain files seek past the payloads) divided by the batch size.

use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use super::context::TrainContext;
use super::source::{BatchSource, Loaded, SkippedScene};
use crate::features::batch::PrefetchLoader;
use crate::scenario::error::RecordLoc;
use crate::scenario::reader::decode_record;
use crate::scenario::rng::Rng;
use crate::scenario::tfrecord::{masked_crc32c, open_stream, TfRecordReader};
use crate::scenario::{Scenario, ScenarioError};

/// Where the stream reads from and how it batches.
#[derive(Clone, Debug)]
pub struct StreamConfig {
    pub shards: Vec<PathBuf>,
    pub batch_size: usize,
    /// Raw records held for shuffling (>= 1; 1 reads the shards in order).
    pub shuffle_buffer: usize,
    pub seed: u64,
    /// Decoding and featurising threads.
    pub workers: usize,
    /// Batches each worker may hold ready ahead of the step.
    pub prefetch: usize,
    /// An epoch of this many batches instead of one pass over the shards.
    pub batches_per_epoch: Option<usize>,
}

/// One framed record: its payload and where it came from.
struct RawRecord {
    bytes: Vec<u8>,
    loc: RecordLoc,
}

/// The records of one batch, and the framing failures met while reading them.
#[derive(Default)]
struct RawBatch {
    records: Vec<RawRecord>,
    bad: Vec<SkippedScene>,
}

fn bad_record(e: &ScenarioError) -> SkippedScene {
    SkippedScene {
        scenario_id: "(record)".into(),
        reason: e.to_string(),
    }
}

/// The raw records of one epoch in shuffled order.
struct EpochRecords {
    shards: Vec<PathBuf>,
    next_shard: usize,
    current: Option<TfRecordReader<Box<dyn std::io::BufRead + Send>>>,
    buffer: Vec<RawRecord>,
    capacity: usize,
    rng: Rng,
    /// Framing failures not yet attached to a batch.
    bad: Vec<SkippedScene>,
}

impl EpochRecords {
    fn new(cfg: &StreamConfig, epoch: u64) -> Self {
        let mut rng = Rng::derive(cfg.seed, epoch);
        let mut shards = cfg.shards.clone();
        rng.shuffle(&mut shards);
        EpochRecords {
            shards,
            next_shard: 0,
            current: None,
            buffer: Vec::new(),
            capacity: cfg.shuffle_buffer.max(1),
            rng,
            bad: Vec::new(),
        }
    }

    /// The next record in file order (None when every shard is read).
    fn next_in_order(&mut self) -> Option<RawRecord> {
        loop {
            if let Some(r) = &mut self.current {
                let mut bytes = Vec::new();
                match r.next_into(&mut bytes) {
                    Some(Ok(loc)) => return Some(RawRecord { bytes, loc }),
                    Some(Err(e)) => self.bad.push(bad_record(&e)),
                    None => self.current = None,
                }
                continue;
            }
            let path = self.shards.get(self.next_shard)?.clone();
            self.next_shard += 1;
            match open_stream(&path) {
                Ok(s) => self.current = Some(TfRecordReader::new(s, path).with_resync(true)),
                Err(e) => self.bad.push(bad_record(&e)),
            }
        }
    }

    /// The next record of the shuffled stream.
    fn next_record(&mut self) -> Option<RawRecord> {
        while self.buffer.len() < self.capacity {
            match self.next_in_order() {
                Some(r) => self.buffer.push(r),
                None => break,
            }
        }
        if self.buffer.is_empty() {
            return None;
        }
        let i = self.rng.below(self.buffer.len());
        Some(self.buffer.swap_remove(i))
    }

    /// The next batch of up to `n` records (None at the end of the epoch's stream).
    fn next_batch(&mut self, n: usize) -> Option<RawBatch> {
        let records: Vec<RawRecord> = (0..n).map_while(|_| self.next_record()).collect();
        let bad = std::mem::take(&mut self.bad);
        (!records.is_empty() || !bad.is_empty()).then_some(RawBatch { records, bad })
    }
}

/// Hands the raw batches of one epoch to the workers by index: batch `b` is read after every
/// batch before it; batches read for other workers wait in `ready`.
struct Dispenser {
    records: EpochRecords,
    batch_size: usize,
    next: usize,
    ready: BTreeMap<usize, RawBatch>,
}

impl Dispenser {
    fn take(&mut self, b: usize) -> Option<RawBatch> {
        while self.next <= b {
            let batch = self.records.next_batch(self.batch_size)?;
            self.ready.insert(self.next, batch);
            self.next += 1;
        }
        self.ready.remove(&b)
    }
}

/// Makes a batch from decoded scenes: `(scenes, the step's context, (epoch, batch index))`.
pub type Featurise<T, E> =
    dyn Fn(&[Scenario], &TrainContext, (u64, usize)) -> Result<Loaded<T>, E> + Send + Sync;

/// A [`BatchSource`] streaming TFRecord shards (module docs).
pub struct StreamSource<T, E> {
    pub config: StreamConfig,
    records: u64,
    featurise: Arc<Featurise<T, E>>,
    bad_records: Arc<AtomicU64>,
}

impl<T: Send + 'static, E: std::error::Error + Send + Sync + 'static> StreamSource<T, E> {
    /// A stream over `config.shards`; counts their records unless `batches_per_epoch` is given.
    pub fn new(
        config: StreamConfig,
        featurise: Arc<Featurise<T, E>>,
    ) -> Result<Self, ScenarioError> {
        let records = match config.batches_per_epoch {
            Some(_) => 0,
            None => config
                .shards
                .iter()
                .map(|p| count_records(p))
                .sum::<Result<u64, _>>()?,
        };
        Ok(StreamSource {
            config,
            records,
            featurise,
            bad_records: Arc::new(AtomicU64::new(0)),
        })
    }

    /// Records counted at construction (0 with `batches_per_epoch`).
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Bad records met so far (framing, decode, validation), over every epoch served.
    pub fn bad_records(&self) -> u64 {
        self.bad_records.load(Ordering::Relaxed)
    }
}

impl<T: Send + 'static, E: std::error::Error + Send + Sync + 'static> BatchSource<T>
    for StreamSource<T, E>
{
    type Error = E;

    fn num_batches(&self, _epoch: u64) -> usize {
        self.config
            .batches_per_epoch
            .unwrap_or_else(|| (self.records as usize).div_ceil(self.config.batch_size.max(1)))
    }

    fn batches(
        &self,
        ctx: &TrainContext,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<Loaded<T>, E>> + '_> {
        let (epoch, nb) = (ctx.epoch, self.num_batches(ctx.epoch));
        let mut dispenser = Dispenser {
            records: EpochRecords::new(&self.config, epoch),
            batch_size: self.config.batch_size.max(1),
            next: 0,
            ready: BTreeMap::new(),
        };
        // Batches already trained: their raw records are read past, not decoded.
        dispenser.next = start;
        for _ in 0..start {
            if dispenser.records.next_batch(dispenser.batch_size).is_none() {
                break;
            }
        }
        let dispenser = Arc::new(Mutex::new(dispenser));
        let (featurise, bad_count, ctx) = (self.featurise.clone(), self.bad_records.clone(), *ctx);
        let n = nb.saturating_sub(start);
        let loader = PrefetchLoader::new(n, self.config.workers, self.config.prefetch, move |i| {
            let raw = dispenser
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .take(start + i)?;
            Some(make(
                &raw,
                &*featurise,
                &ctx.ahead(i as u64),
                (epoch, start + i),
                &bad_count,
            ))
        });
        Box::new(Merged {
            inner: loader,
            carried: Vec::new(),
            span: 0,
        })
    }
}

/// One batch's result: a batch, or none of its records decoded (their failures), or the error of
/// its featurisation.
enum Made<T, E> {
    Batch(Loaded<T>),
    Empty(Vec<SkippedScene>),
    Failed(E),
}

fn make<T, E>(
    raw: &RawBatch,
    featurise: &Featurise<T, E>,
    ctx: &TrainContext,
    at: (u64, usize),
    bad_count: &AtomicU64,
) -> Made<T, E> {
    let mut skipped = raw.bad.clone();
    let mut scenes = Vec::with_capacity(raw.records.len());
    for r in &raw.records {
        match decode_record(&r.bytes, &r.loc) {
            Ok(s) => scenes.push(s),
            Err(e) => skipped.push(bad_record(&e)),
        }
    }
    bad_count.fetch_add(skipped.len() as u64, Ordering::Relaxed);
    if scenes.is_empty() {
        return Made::Empty(skipped);
    }
    match featurise(&scenes, ctx, at) {
        Ok(mut l) => {
            skipped.append(&mut l.skipped);
            l.skipped = skipped;
            Made::Batch(l)
        }
        Err(e) => Made::Failed(e),
    }
}

/// The loader's batches with every empty batch merged into the next one.
struct Merged<I> {
    inner: I,
    carried: Vec<SkippedScene>,
    span: usize,
}

impl<T, E, I: Iterator<Item = Option<Made<T, E>>>> Iterator for Merged<I> {
    type Item = Result<Loaded<T>, E>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            // None inside: the shards ran out before the counted batches (records lost to framing).
            let made = self.inner.next()??;
            self.span += 1;
            match made {
                Made::Empty(mut s) => self.carried.append(&mut s),
                Made::Failed(e) => {
                    self.span = 0;
                    return Some(Err(e));
                }
                Made::Batch(mut l) => {
                    let mut skipped = std::mem::take(&mut self.carried);
                    skipped.append(&mut l.skipped);
                    l.skipped = skipped;
                    l.span = std::mem::take(&mut self.span);
                    return Some(Ok(l));
                }
            }
        }
    }
}

/// The records of one TFRecord file by their headers (length and its checksum), up to the first
/// corrupt or truncated one; plain files seek past each payload, gzip ones are read through.
pub fn count_records(path: &Path) -> Result<u64, ScenarioError> {
    let io = |source| ScenarioError::Io {
        loc: RecordLoc {
            path: path.to_path_buf(),
            record: 0,
            offset: 0,
        },
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut head = [0u8; 2];
    let gz = f.read(&mut head).map_err(io)? == 2 && head == [0x1f, 0x8b];
    let mut n = 0u64;
    let mut header = [0u8; 12];
    let ok = |h: &[u8; 12]| {
        let crc = u32::from_le_bytes(h[8..12].try_into().expect("4 bytes"));
        (crc == masked_crc32c(&h[..8]))
            .then(|| u64::from_le_bytes(h[..8].try_into().expect("8 bytes")).saturating_add(4))
    };
    if gz {
        let mut r = open_stream(path)?;
        while r.read_exact(&mut header).is_ok() {
            let Some(skip) = ok(&header) else { break };
            if std::io::copy(&mut (&mut r).take(skip), &mut std::io::sink()).map_err(io)? < skip {
                break;
            }
            n += 1;
        }
        return Ok(n);
    }
    let len = f.metadata().map_err(io)?.len();
    let mut pos = 0u64;
    while pos + 12 <= len {
        f.seek(SeekFrom::Start(pos)).map_err(io)?;
        f.read_exact(&mut header).map_err(io)?;
        let Some(skip) = ok(&header) else { break };
        pos = pos.saturating_add(12).saturating_add(skip);
        if pos > len {
            break;
        }
        n += 1;
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::reader::write_scenarios;
    use crate::scenario::synth::{generate_dataset, SynthConfig};
    use crate::scenario::tfrecord::TfRecordWriter;

    #[derive(Debug, thiserror::Error)]
    #[error("never")]
    struct Never;

    /// A batch = the ids of its scenes.
    fn ids_source(cfg: StreamConfig) -> StreamSource<Vec<String>, Never> {
        StreamSource::new(
            cfg,
            Arc::new(|scenes: &[Scenario], _: &TrainContext, _| {
                Ok(Loaded::whole(
                    scenes.iter().map(|s| s.scenario_id.clone()).collect(),
                ))
            }),
        )
        .unwrap()
    }

    /// Three shards of 5, 4 and 3 scenes; the second holds a record with a bad data checksum and
    /// a record of garbage bytes under valid framing after its scenes.
    fn shards(dir: &Path) -> (Vec<PathBuf>, Vec<String>) {
        let scenes = generate_dataset(&SynthConfig::light(), 12, 5);
        let paths: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("s{i}.tfrecord"))).collect();
        write_scenarios(&paths[0], &scenes[..5]).unwrap();
        write_scenarios(&paths[2], &scenes[9..]).unwrap();
        let mut w = TfRecordWriter::new(Vec::new());
        for s in &scenes[5..9] {
            w.write_record(&crate::scenario::proto::encode_scenario(s))
                .unwrap();
        }
        w.write_record(&[0xff; 40]).unwrap();
        let mut bytes = w.into_inner();
        let mut bad = TfRecordWriter::new(Vec::new());
        bad.write_record(b"payload whose checksum is broken")
            .unwrap();
        let mut bad = bad.into_inner();
        let last = bad.len() - 1;
        bad[last] ^= 0x55;
        bytes.extend_from_slice(&bad);
        std::fs::write(&paths[1], bytes).unwrap();
        (
            paths,
            scenes.iter().map(|s| s.scenario_id.clone()).collect(),
        )
    }

    fn config(shards: Vec<PathBuf>, workers: usize) -> StreamConfig {
        StreamConfig {
            shards,
            batch_size: 2,
            shuffle_buffer: 4,
            seed: 9,
            workers,
            prefetch: 2,
            batches_per_epoch: None,
        }
    }

    fn epoch(
        src: &StreamSource<Vec<String>, Never>,
        e: u64,
        start: usize,
    ) -> Vec<Loaded<Vec<String>>> {
        let ctx = TrainContext::new(1, e, 0, None);
        src.batches(&ctx, start).map(|b| b.unwrap()).collect()
    }

    /// Every good scene once per epoch; the bad records skipped, named and counted; the same
    /// batches with 1 or 3 workers; another order in another epoch.
    #[test]
    fn an_epoch_serves_every_good_scene_once_deterministically() {
        let dir = tempfile::tempdir().unwrap();
        let (paths, ids) = shards(dir.path());
        assert_eq!(count_records(&paths[1]).unwrap(), 6);
        let one = ids_source(config(paths.clone(), 1));
        assert_eq!(one.records(), 14);
        assert_eq!(one.num_batches(0), 7);
        let a = epoch(&one, 0, 0);
        let mut seen: Vec<String> = a.iter().flat_map(|l| l.batch.clone()).collect();
        seen.sort();
        let mut want = ids.clone();
        want.sort();
        assert_eq!(seen, want);
        let skipped: Vec<String> = a
            .iter()
            .flat_map(|l| l.skipped.iter().map(|s| s.reason.clone()))
            .collect();
        assert_eq!(skipped.len(), 2, "{skipped:?}");
        assert!(
            skipped.iter().all(|r| r.contains("s1.tfrecord")),
            "{skipped:?}"
        );
        assert_eq!(one.bad_records(), 2);
        let three = ids_source(config(paths, 3));
        let b = epoch(&three, 0, 0);
        let batches = |v: &[Loaded<Vec<String>>]| {
            v.iter()
                .map(|l| (l.batch.clone(), l.span))
                .collect::<Vec<_>>()
        };
        assert_eq!(batches(&a), batches(&b));
        assert_ne!(batches(&a), batches(&epoch(&one, 1, 0)));
    }

    /// A resumed epoch (from batch k) serves exactly the batches an uninterrupted one serves from k.
    #[test]
    fn resuming_mid_epoch_serves_the_same_tail() {
        let dir = tempfile::tempdir().unwrap();
        let (paths, _) = shards(dir.path());
        let src = ids_source(config(paths, 2));
        let full = epoch(&src, 3, 0);
        let mut at = 0;
        let mut from = Vec::new();
        for l in &full {
            from.push(at);
            at += l.span;
        }
        for (i, &k) in from.iter().enumerate() {
            let tail = epoch(&src, 3, k);
            let got: Vec<_> = tail.iter().map(|l| l.batch.clone()).collect();
            let want: Vec<_> = full[i..].iter().map(|l| l.batch.clone()).collect();
            assert_eq!(got, want, "from batch {k}");
        }
    }

    /// A batch of nothing but bad records is merged into the next one (span 2, its failures
    /// listed there), and `batches_per_epoch` bounds the epoch.
    #[test]
    fn an_all_bad_batch_merges_into_the_next() {
        let dir = tempfile::tempdir().unwrap();
        let (paths, _) = shards(dir.path());
        let cfg = StreamConfig {
            batch_size: 1,
            shuffle_buffer: 1,
            ..config(vec![paths[1].clone(), paths[1].clone()], 1)
        };
        let src = ids_source(cfg.clone());
        let all = epoch(&src, 0, 0);
        // 2 x (4 good + 1 garbage) records; the second copy's garbage record and checksum failure
        // end the epoch with no batch to merge into (counted in `bad_records` only).
        assert_eq!(all.iter().map(|l| l.span).sum::<usize>(), 9);
        assert_eq!(src.bad_records(), 4);
        let merged: Vec<_> = all.iter().filter(|l| l.span == 2).collect();
        assert!(!merged.is_empty());
        assert!(merged
            .iter()
            .all(|l| l.batch.len() == 1 && !l.skipped.is_empty()));
        let capped = ids_source(StreamConfig {
            batches_per_epoch: Some(3),
            ..cfg
        });
        assert_eq!(capped.num_batches(0), 3);
        assert!(epoch(&capped, 0, 0).iter().map(|l| l.span).sum::<usize>() <= 3);
    }
}
