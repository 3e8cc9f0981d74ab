//! The live node's store, written by a thread of its own, so that a commit (hashing, SQLite,
//! the fsync) overlaps the engine's work on the next inputs. Groups are handed over in order
//! and committed in order, each in one transaction; the node waits for one to be durable only
//! where it must (before a mission goes further, when its feed goes quiet, on the way out).
//!
//! It owns the thread and the hand-over; what a commit is stays `Store::append`.

use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};
use store::Store;

pub(crate) type Entries = Vec<(&'static str, i64, String)>;

enum Job {
    /// A group of entries, and when each part of it was staged (for the latency figures).
    Append(Entries, Vec<(Instant, usize)>),
    Checkpoint(PathBuf, store::HeadsFile),
}

#[derive(Default)]
struct Written {
    /// Jobs done, in the order handed over.
    done: u64,
    head: (u64, String),
    /// The first error: every later job fails with it.
    error: Option<String>,
    /// How long staged entries waited to be durable, when measured.
    waits: Option<Vec<(Duration, usize)>>,
    /// Commits tried again because another process held the store's write lock, and the
    /// last such refusal (cleared once a commit goes through).
    retries: u64,
    blocked: Option<String>,
}

type Shared = Arc<(Mutex<Written>, Condvar)>;

pub(crate) struct Writer {
    to: Option<SyncSender<Job>>,
    shared: Shared,
    handed: u64,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Writer {
    pub(crate) fn spawn(store: Store) -> Result<Writer, String> {
        let shared: Shared = Arc::new((
            Mutex::new(Written {
                head: store.head(),
                ..Written::default()
            }),
            Condvar::new(),
        ));
        // One group queued at most: a node that outruns its disk waits for it.
        let (to, from) = sync_channel(1);
        let theirs = shared.clone();
        let thread = std::thread::Builder::new()
            .name("store-writer".into())
            .spawn(move || write(store, &from, &theirs))
            .map_err(|e| format!("no writer thread: {e}"))?;
        Ok(Writer {
            to: Some(to),
            shared,
            handed: 0,
            thread: Some(thread),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Written> {
        self.shared.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn hand(&mut self, job: Job) -> Result<u64, String> {
        if let Some(e) = &self.lock().error {
            return Err(e.clone());
        }
        let to = self.to.as_ref().ok_or("the writer has stopped")?;
        to.send(job)
            .map_err(|_| "the writer has stopped".to_string())?;
        self.handed += 1;
        Ok(self.handed)
    }

    /// Hands a group over to be committed; returns without waiting for it.
    pub(crate) fn append(
        &mut self,
        entries: Entries,
        staged: Vec<(Instant, usize)>,
    ) -> Result<u64, String> {
        self.hand(Job::Append(entries, staged))
    }

    /// True when every group handed over is durable (the writer waits for work).
    pub(crate) fn idle(&self) -> bool {
        self.lock().done >= self.handed
    }

    /// Waits until every group handed over so far is durable.
    pub(crate) fn wait(&self) -> Result<(), String> {
        let mut w = self.lock();
        while w.done < self.handed && w.error.is_none() {
            w = self
                .shared
                .1
                .wait(w)
                .unwrap_or_else(PoisonError::into_inner);
        }
        match &w.error {
            Some(e) => Err(e.clone()),
            None => Ok(()),
        }
    }

    pub(crate) fn keep_heads(
        &mut self,
        path: PathBuf,
        heads: store::HeadsFile,
    ) -> Result<(), String> {
        self.hand(Job::Checkpoint(path, heads))?;
        self.wait()
    }

    /// The durable head.
    pub(crate) fn head(&self) -> (u64, String) {
        self.lock().head.clone()
    }

    /// Commits tried again because the store's write lock was held by another process, and
    /// the refusal that is holding the record back now, if any.
    pub(crate) fn blocked(&self) -> (u64, Option<String>) {
        let w = self.lock();
        (w.retries, w.blocked.clone())
    }

    pub(crate) fn measure(&self) {
        self.lock().waits.get_or_insert_with(Vec::new);
    }

    pub(crate) fn take_waits(&self) -> Vec<(Duration, usize)> {
        self.lock()
            .waits
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        // Closing the channel ends the thread once it has written what it was handed.
        self.to = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Commits one group. Another process holding the store's write lock delays it, never cuts
/// it: the store tries again until the lock is released ([`store::patiently`]), and every
/// refusal is counted and shown meanwhile ([`Writer::blocked`]). Any other failure is final.
fn append_until_written(
    store: &mut Store,
    entries: &Entries,
    shared: &Shared,
) -> Result<(), String> {
    let batch = entries.iter().map(|(k, t, b)| (*k, *t, b.as_str()));
    let mut on_wait = |e: &store::StoreError| {
        let mut w = shared.0.lock().unwrap_or_else(PoisonError::into_inner);
        w.retries += 1;
        w.blocked = Some(e.to_string());
    };
    let r = store.append_with(batch, &mut on_wait);
    shared
        .0
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .blocked = None;
    r.map(|_| ()).map_err(|e| e.to_string())
}

fn write(mut store: Store, from: &Receiver<Job>, shared: &Shared) {
    for job in from {
        let failed = shared
            .0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .error
            .is_some();
        let result = if failed {
            Ok(None)
        } else {
            match job {
                Job::Append(entries, staged) => {
                    append_until_written(&mut store, &entries, shared).map(|()| Some(staged))
                }
                Job::Checkpoint(p, heads) => store
                    .keep_heads(heads)
                    .map(|()| None)
                    .map_err(|e| format!("{}: {e}", p.display())),
            }
        };
        let durable = Instant::now();
        let mut w = shared.0.lock().unwrap_or_else(PoisonError::into_inner);
        match result {
            Ok(staged) => {
                w.head = store.head();
                if let (Some(waits), Some(staged)) = (w.waits.as_mut(), staged) {
                    waits.extend(staged.into_iter().map(|(at, n)| (durable - at, n)));
                }
            }
            Err(e) => {
                w.error.get_or_insert(e);
            }
        }
        w.done += 1;
        shared.1.notify_all();
    }
}
