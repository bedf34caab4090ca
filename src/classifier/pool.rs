//! The experts' predictions of one observation, spread over persistent worker threads.
//!
//! A [`Pool`] keeps `cores - 1` worker threads (started the first time the work pays), each fed
//! through a pair of one-slot mailboxes ([`Slot`]). For an observation the experts are cut into
//! `cores` consecutive parts of about equal cost (basis vectors squared); the calling thread
//! predicts the first part while each worker gets one of the others, moved to it by value in a
//! [`Job`] whose buffers are reused from one observation to the next. Moving experts and
//! buffers moves a few words each: once the workers are started and the buffers have grown, an
//! observation allocates nothing, on any thread. Every expert's arithmetic is the same on any
//! thread, so the results are identical whatever the split, and without threads.

use super::expert::Expert;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

/// A one-slot mailbox: it holds a job, or says that its sender is gone. Waiting on it never
/// allocates (a channel's receive allocates the first time it blocks on that channel, and
/// whether an observation's receive blocks depends on timing).
#[derive(Default)]
struct Slot {
    /// The job, and whether the slot is closed.
    state: Mutex<(Option<Job>, bool)>,
    ready: Condvar,
}

impl Slot {
    fn lock(&self) -> MutexGuard<'_, (Option<Job>, bool)> {
        // A panic while the lock is held leaves the slot's state valid.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Puts a job in the (empty) slot.
    fn put(&self, job: Job) {
        self.lock().0 = Some(job);
        self.ready.notify_one();
    }

    /// Closes the slot: once it is empty, [`take`](Self::take) returns `None`.
    fn close(&self) {
        self.lock().1 = true;
        self.ready.notify_all();
    }

    /// Waits for a job; `None` once the slot is closed and empty.
    fn take(&self) -> Option<Job> {
        let mut state = self.lock();
        loop {
            if let Some(job) = state.0.take() {
                return Some(job);
            }
            if state.1 {
                return None;
            }
            state = self
                .ready
                .wait(state)
                .unwrap_or_else(PoisonError::into_inner);
        }
    }
}

/// A worker's two mailboxes: jobs to it, finished jobs from it.
#[derive(Default)]
struct Mailboxes {
    jobs: Slot,
    done: Slot,
}

/// Closes the finished-jobs slot when the worker's thread ends, by return or by panic, so that
/// a wait for its job ends too.
struct CloseOnExit(Arc<Mailboxes>);

impl Drop for CloseOnExit {
    fn drop(&mut self) {
        self.0.done.close();
    }
}

/// One part of the experts and where their predictions go.
#[derive(Default)]
struct Job {
    experts: Vec<Expert>,
    /// At least one row per expert (rows beyond are left from larger parts, unused).
    means: Vec<Vec<f64>>,
    vars: Vec<f64>,
    o: Vec<f64>,
    /// Which of `experts` predict in full, and which of the others their means (see
    /// [`predict_all`]).
    active: Vec<bool>,
    screened: Vec<bool>,
    backwards: bool,
}

impl Job {
    fn run(&mut self) {
        let (means, vars) = (&mut self.means, &mut self.vars);
        let (o, work) = (&self.o, (&self.active[..], &self.screened[..]));
        predict_serial(&mut self.experts, means, vars, o, work, self.backwards);
    }
}

/// Each expert marked in `work.0` (active) takes `o` into its window and predicts the next
/// observation, each of the others marked in `work.1` (screened) its mean only (the variance
/// left as it is), and the rest are left as they are: from the first expert to the last, or
/// `backwards`.
///
/// Experts that together exceed the last-level cache evict each other when they are read in
/// the same order every observation (the least recently read is always the next one needed);
/// in alternating order, the experts read last are read first again, while still cached.
pub(crate) fn predict_serial(
    experts: &mut [Expert],
    means: &mut [Vec<f64>],
    vars: &mut [f64],
    o: &[f64],
    work: (&[bool], &[bool]),
    backwards: bool,
) {
    type Item<'a> = (
        ((&'a mut Expert, &'a mut Vec<f64>), &'a mut f64),
        (&'a bool, &'a bool),
    );
    let predict = |(((e, mean), var), (&on, &screened)): Item| {
        let m = e.model_mut();
        if on {
            m.push(o);
            *var = m.predict(mean);
        } else if screened {
            m.push(o);
            m.predict_mean(mean);
        }
    };
    let n = experts.len();
    let all = experts
        .iter_mut()
        .zip(&mut means[..n])
        .zip(&mut vars[..n])
        .zip(work.0[..n].iter().zip(&work.1[..n]));
    if backwards {
        all.rev().for_each(predict);
    } else {
        all.for_each(predict);
    }
}

/// A worker thread, its mailboxes and, while it is idle, its job's buffers.
struct Worker {
    mail: Arc<Mailboxes>,
    idle: Option<Job>,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    fn start() -> Option<Self> {
        let mail = Arc::new(Mailboxes::default());
        let guard = CloseOnExit(Arc::clone(&mail));
        let handle = std::thread::Builder::new()
            .name("stork-experts".into())
            .spawn(move || {
                while let Some(mut job) = guard.0.jobs.take() {
                    job.run();
                    guard.0.done.put(job);
                }
            })
            .ok()?;
        Some(Self {
            mail,
            idle: Some(Job::default()),
            handle: Some(handle),
        })
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing the job slot ends the worker's loop.
        self.mail.jobs.close();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Persistent worker threads for [`predict_all`]; see the module docs.
#[derive(Default)]
pub(crate) struct Pool {
    workers: Vec<Worker>,
    /// Whether starting the workers has been tried.
    started: bool,
    /// The order of the next observation's predictions (see [`predict_serial`]).
    backwards: bool,
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pool")
            .field("workers", &self.workers.len())
            .finish()
    }
}

impl Clone for Pool {
    /// A clone starts its own workers when it needs them.
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl Pool {
    /// The workers, started on first use: one fewer than the cores (none on one core, or if the
    /// system refuses a thread).
    fn workers(&mut self) -> &mut [Worker] {
        if !self.started {
            self.started = true;
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            self.workers = (1..cores).map_while(|_| Worker::start()).collect();
        }
        &mut self.workers
    }
}

impl super::StorkTc {
    /// Makes the predictions an [`observe_deferred`](Self::observe_deferred) left owed, if any:
    /// each evaluated expert takes the grasp's last observation and predicts the next (a
    /// screened one its mean only).
    pub fn predict_owed(&mut self) {
        if !std::mem::take(&mut self.owed) {
            return;
        }
        predict_all(
            &mut self.pool,
            self.registry.experts_vec_mut(),
            &mut self.means,
            &mut self.variances,
            &self.previous,
            (&self.pruning.active, &self.pruning.screened),
            self.parallel_min_work,
        );
        let p = &mut self.pruning;
        let predicted = p.active.iter().filter(|&&on| on).count();
        let screened = p
            .active
            .iter()
            .zip(&p.screened)
            .filter(|w| *w == (&false, &true));
        p.counts.predictions += predicted as u64;
        p.counts.screened += screened.count() as u64;
    }
}

/// Each expert takes `o` into its window and predicts the next observation (mean into `means`,
/// variance into `vars`) as `work` says (see [`predict_serial`]; one pair of flags per
/// expert). Below `min_work` (the sum over the experts of [`prediction_work`]), or with
/// a single core, on the calling thread alone; otherwise in parts of about equal work on the
/// pool's workers.
pub(crate) fn predict_all(
    pool: &mut Pool,
    experts: &mut Vec<Expert>,
    means: &mut [Vec<f64>],
    vars: &mut [f64],
    o: &[f64],
    work: (&[bool], &[bool]),
    min_work: usize,
) {
    let backwards = pool.backwards;
    pool.backwards = !backwards;
    let flags = work.0.iter().zip(work.1);
    let cost = |(e, (&on, &screened)): (&Expert, (&bool, &bool))| match (on, screened) {
        (false, false) => 0,
        _ => prediction_work(e.model().n_basis(), on),
    };
    let total: usize = experts.iter().zip(flags.clone()).map(cost).sum();
    let serial = |experts: &mut Vec<Expert>, means: &mut [Vec<f64>], vars: &mut [f64]| {
        predict_serial(experts, means, vars, o, work, backwards)
    };
    if experts.len() < 2 || total < min_work {
        return serial(experts, means, vars);
    }
    let workers = pool.workers();
    let parts = (workers.len() + 1).min(experts.len());
    if parts < 2 {
        return serial(experts, means, vars);
    }
    // cut[w] is where part w starts: the first expert past w / parts of the total cost.
    let mut cut = [0usize; 65];
    let parts = parts.min(cut.len() - 1);
    let mut acc = 0;
    let mut w = 1;
    for (i, e) in experts.iter().zip(flags).enumerate() {
        while w < parts && acc * parts >= total * w {
            cut[w] = i;
            w += 1;
        }
        acc += cost(e);
    }
    for c in &mut cut[w..parts] {
        *c = experts.len();
    }
    cut[parts] = experts.len();
    // Hand out the parts from the last, each moved off the end of `experts`.
    for w in (1..parts).rev() {
        let worker = &mut workers[w - 1];
        let mut job = worker.idle.take().unwrap_or_default();
        let len = cut[w + 1] - cut[w];
        job.experts.extend(experts.drain(cut[w]..));
        while job.means.len() < len {
            job.means.push(vec![0.0; o.len()]);
        }
        job.vars.resize(len, 0.0);
        job.o.clear();
        job.o.extend_from_slice(o);
        job.active.clear();
        job.active.extend_from_slice(&work.0[cut[w]..cut[w + 1]]);
        job.screened.clear();
        job.screened.extend_from_slice(&work.1[cut[w]..cut[w + 1]]);
        job.backwards = backwards;
        worker.mail.jobs.put(job);
    }
    let first = cut[1];
    predict_serial(
        experts,
        &mut means[..first],
        &mut vars[..first],
        o,
        (&work.0[..first], &work.1[..first]),
        backwards,
    );
    for (w, worker) in workers.iter_mut().enumerate().take(parts - 1) {
        let mut job = worker
            .mail
            .done
            .take()
            .expect("the expert worker thread panicked");
        let range = cut[w + 1]..cut[w + 2];
        for (to, from) in means[range.clone()].iter_mut().zip(&job.means) {
            to.copy_from_slice(from);
        }
        vars[range].copy_from_slice(&job.vars);
        experts.append(&mut job.experts);
        worker.idle = Some(job);
    }
}

/// The work of one prediction from `n` basis vectors, in full or of the mean only, in units
/// of about two bytes read: the full one reads `C` (`n^2 / 2` single-precision entries) and
/// what the mean reads (the distinct inputs and their distances, `alpha`: about 300 bytes per
/// basis vector at 34 values per observation).
pub(crate) fn prediction_work(n: usize, full: bool) -> usize {
    let mean = 150 * n;
    match full {
        true => n * n + mean,
        false => mean,
    }
}
