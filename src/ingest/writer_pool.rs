//! Parquet encoding for one recording's topic tables on a few threads.
//!
//! Encoding and compressing Parquet costs more than decoding the messages (on a 1.1 GB state-mix
//! bag: ~1.4 CPU s against ~1.0 s), so one writer thread beside the decoder leaves the decoder
//! waiting. Here each table keeps its own `ArrowWriter`, its batches are written strictly in the
//! order they were sent (so a table's file does not depend on scheduling), and different tables
//! are encoded at the same time on up to `threads` workers. The queue is bounded: a decoder
//! that runs ahead blocks in [`WriterPool::send`], so memory stays bounded whatever the
//! recording's size.

use super::IngestError;
use arrow::array::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::file::properties::WriterProperties;
use std::collections::VecDeque;
use std::fs::File;
use std::path::PathBuf;
use std::sync::{Condvar, Mutex, MutexGuard};

/// Work for a table: a batch (the first one opens the file), or the end of the table.
pub(super) enum Job {
    Batch {
        table: usize,
        path: PathBuf,
        /// Builds the writer's properties from the batch's schema; used with the first batch.
        properties: Box<dyn FnOnce(&arrow::datatypes::Schema) -> Result<WriterProperties, String> + Send>,
        batch: RecordBatch,
    },
    /// Close the table's file (writes its last row group and footer).
    Finish { table: usize },
}

impl Job {
    fn table(&self) -> usize {
        match self {
            Job::Batch { table, .. } | Job::Finish { table } => *table,
        }
    }
}

#[derive(Default)]
struct Table {
    queue: VecDeque<Job>,
    /// A worker holds the writer (taken out of `writer`) and is writing this table.
    busy: bool,
    writer: Option<(PathBuf, ArrowWriter<File>)>,
}

#[derive(Default)]
struct State {
    tables: Vec<Table>,
    /// Tables with queued jobs and no worker on them, in the order they became so.
    ready: VecDeque<usize>,
    queued: usize,
    /// No more jobs will be sent.
    closed: bool,
    /// The first error; the pool stops taking work after it.
    failed: Option<String>,
}

/// Up to `threads` workers writing topic tables; see the module doc.
pub(super) struct WriterPool {
    state: Mutex<State>,
    /// Signalled when a table becomes ready or the pool closes or fails.
    work: Condvar,
    /// Signalled when a queued job is taken or the pool fails.
    space: Condvar,
    max_queued: usize,
}

impl WriterPool {
    /// A pool that lets at most `max_queued` jobs wait (each is at most one batch).
    pub(super) fn new(max_queued: usize) -> Self {
        WriterPool {
            state: Mutex::new(State::default()),
            work: Condvar::new(),
            space: Condvar::new(),
            max_queued: max_queued.max(1),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A worker that panicked poisons the lock; the state itself stays consistent (every
        // update is a few field writes), and the panic is reported by the thread's join.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Queue a job, blocking while the queue is full. Fails once a worker has failed.
    pub(super) fn send(&self, job: Job) -> Result<(), IngestError> {
        let mut st = self.lock();
        while st.queued >= self.max_queued && st.failed.is_none() {
            st = self.space.wait(st).unwrap_or_else(|p| p.into_inner());
        }
        if st.failed.is_some() {
            return Err(IngestError::Other("the Parquet writer stopped".into()));
        }
        let t = job.table();
        if st.tables.len() <= t {
            st.tables.resize_with(t + 1, Table::default);
        }
        let table = &mut st.tables[t];
        let was_idle = table.queue.is_empty() && !table.busy;
        table.queue.push_back(job);
        st.queued += 1;
        if was_idle {
            st.ready.push_back(t);
            self.work.notify_one();
        }
        Ok(())
    }

    /// No more jobs: workers finish what is queued and return.
    pub(super) fn close(&self) {
        self.lock().closed = true;
        self.work.notify_all();
    }

    /// A worker: runs until the pool is closed and drained, or has failed. Returns the pool's
    /// first error (the same for every worker).
    pub(super) fn work(&self) -> Result<(), IngestError> {
        let mut st = self.lock();
        loop {
            if let Some(msg) = &st.failed {
                return Err(IngestError::Other(msg.clone()));
            }
            let Some(t) = st.ready.pop_front() else {
                if st.closed && st.queued == 0 {
                    return Ok(());
                }
                st = self.work.wait(st).unwrap_or_else(|p| p.into_inner());
                continue;
            };
            let table = &mut st.tables[t];
            let job = table.queue.pop_front().expect("a ready table has a queued job");
            let writer = table.writer.take();
            table.busy = true;
            st.queued -= 1;
            self.space.notify_one();
            drop(st);
            let result = run(job, writer);
            st = self.lock();
            let table = &mut st.tables[t];
            table.busy = false;
            match result {
                Ok(writer) => {
                    table.writer = writer;
                    if !table.queue.is_empty() {
                        st.ready.push_back(t);
                        self.work.notify_one();
                    }
                }
                Err(msg) => {
                    st.failed.get_or_insert(msg);
                    self.work.notify_all();
                    self.space.notify_all();
                }
            }
            if st.closed && st.queued == 0 && st.ready.is_empty() {
                // Wake the others so they see the pool drained.
                self.work.notify_all();
            }
        }
    }
}

/// Do one job on a table's writer; returns the writer to keep (None once finished).
fn run(job: Job, writer: Option<(PathBuf, ArrowWriter<File>)>) -> Result<Option<(PathBuf, ArrowWriter<File>)>, String> {
    let pq =
        |path: &PathBuf, e: parquet::errors::ParquetError| format!("{}: cannot write Parquet: {e}", path.display());
    match job {
        Job::Batch {
            path,
            properties,
            batch,
            ..
        } => {
            let (path, mut w) = match writer {
                Some(open) => open,
                None => {
                    let props = properties(&batch.schema())?;
                    let file = File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                    let w = ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(|e| pq(&path, e))?;
                    (path, w)
                }
            };
            if batch.num_rows() > 0 {
                w.write(&batch).map_err(|e| pq(&path, e))?;
            }
            Ok(Some((path, w)))
        }
        Job::Finish { .. } => {
            if let Some((path, w)) = writer {
                w.close().map_err(|e| pq(&path, e))?;
            }
            Ok(None)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{Array, Int64Array};
    use arrow::datatypes::{DataType, Field, Schema};
    use std::sync::Arc;

    fn batch(values: std::ops::Range<i64>) -> RecordBatch {
        let schema = Arc::new(Schema::new(vec![Field::new("x", DataType::Int64, false)]));
        RecordBatch::try_new(schema, vec![Arc::new(Int64Array::from_iter_values(values))]).unwrap()
    }

    fn read_back(path: &std::path::Path) -> Vec<i64> {
        let file = File::open(path).unwrap();
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .unwrap()
            .build()
            .unwrap();
        let mut out = Vec::new();
        for b in reader {
            let b = b.unwrap();
            let col = b.column(0).as_any().downcast_ref::<Int64Array>().unwrap();
            out.extend((0..col.len()).map(|i| col.value(i)));
        }
        out
    }

    #[test]
    fn each_table_gets_its_batches_in_order_whatever_the_threads() {
        let dir = tempfile::tempdir().unwrap();
        let pool = WriterPool::new(3);
        let tables = 5usize;
        std::thread::scope(|s| {
            let workers: Vec<_> = (0..3).map(|_| s.spawn(|| pool.work())).collect();
            // Interleaved sends, small batches, a queue shorter than the work: the sender blocks.
            for k in 0..40i64 {
                for t in 0..tables {
                    pool.send(Job::Batch {
                        table: t,
                        path: dir.path().join(format!("t{t}.parquet")),
                        properties: Box::new(|_| Ok(WriterProperties::builder().build())),
                        batch: batch(k * 10 + t as i64 * 1000..k * 10 + t as i64 * 1000 + 10),
                    })
                    .unwrap();
                }
            }
            for t in 0..tables {
                pool.send(Job::Finish { table: t }).unwrap();
            }
            pool.close();
            for w in workers {
                w.join().unwrap().unwrap();
            }
        });
        for t in 0..tables as i64 {
            let want: Vec<i64> = (0..400).map(|i| t * 1000 + i).collect();
            assert_eq!(read_back(&dir.path().join(format!("t{t}.parquet"))), want, "table {t}");
        }
    }

    #[test]
    fn a_failed_write_stops_the_pool_and_the_sender_hears_of_it() {
        let dir = tempfile::tempdir().unwrap();
        let pool = WriterPool::new(1);
        let missing = dir.path().join("no-such-dir").join("t.parquet");
        let (sent, worked) = std::thread::scope(|s| {
            let worker = s.spawn(|| pool.work());
            let mut sent = Ok(());
            for k in 0..100 {
                sent = pool.send(Job::Batch {
                    table: 0,
                    path: missing.clone(),
                    properties: Box::new(|_| Ok(WriterProperties::builder().build())),
                    batch: batch(k..k + 1),
                });
                if sent.is_err() {
                    break;
                }
            }
            pool.close();
            (sent, worker.join().unwrap())
        });
        let e = worked.unwrap_err().to_string();
        assert!(e.contains("no-such-dir"), "{e}");
        assert!(sent.is_err(), "the sender must learn that the writer stopped");
    }
}
