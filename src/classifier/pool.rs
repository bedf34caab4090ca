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
use super::filter::OutputDensity;
use super::pruning::{step_bound, StepLimits};
use std::ops::Range;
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
    /// Per expert: the variance it predicts, or (tightening) its cumulative bound.
    vars: Vec<f64>,
    /// The observation the experts take, or (tightening) the grasp's observations.
    o: Vec<f64>,
    /// Which of `experts` predict in full, and which of the others their means (see
    /// [`predict_all`]); tightening: which of them are tightened.
    active: Vec<bool>,
    screened: Vec<bool>,
    backwards: bool,
    /// Whether the job tightens idle experts (see [`tighten_serial`]) instead of predicting.
    tightens: bool,
    /// What tightening takes besides the flags and observations (kept from job to job).
    tightening: Tightening,
}

/// What a job that tightens idle experts takes besides their flags and observations: per
/// expert, where it went idle, its limits and its extra variances; the grasp's applied steps
/// and the density.
#[derive(Default)]
struct Tightening {
    idle_at: Vec<(usize, f64)>,
    limits: Vec<StepLimits>,
    /// At least one row per expert.
    extra: Vec<Vec<f64>>,
    applied: Vec<bool>,
    density: Option<OutputDensity>,
}

impl Job {
    fn run(&mut self) {
        let (means, vars) = (&mut self.means, &mut self.vars);
        if self.tightens {
            let t = &self.tightening;
            let density = t
                .density
                .as_ref()
                .expect("a tightening job has its density");
            let grasp = TightenGrasp {
                observations: &self.o,
                applied: &t.applied,
                density,
            };
            let part = TightenPart {
                selected: &self.active,
                idle_at: &t.idle_at,
                limits: &t.limits,
                extra: &t.extra,
            };
            return tighten_serial(&mut self.experts, part, grasp, means, vars);
        }
        let (o, work) = (&self.o, (&self.active[..], &self.screened[..]));
        predict_serial(&mut self.experts, means, vars, o, work, self.backwards);
    }
}

/// The grasp that idle experts are tightened over: its observations, one after another, the
/// last the observation being taken; whether the filter applied each step from the second
/// observation on; the density of the steps.
#[derive(Clone, Copy)]
pub(crate) struct TightenGrasp<'a> {
    pub observations: &'a [f64],
    pub applied: &'a [bool],
    pub density: &'a OutputDensity,
}

/// Per expert of a part: whether it is tightened, the observation it went idle at and its
/// cumulative bound then, its step limits and its extra variances.
#[derive(Clone, Copy)]
pub(crate) struct TightenPart<'a> {
    pub selected: &'a [bool],
    pub idle_at: &'a [(usize, f64)],
    pub limits: &'a [StepLimits],
    pub extra: &'a [Vec<f64>],
}

/// Each selected expert (idle since observation `from`, its window holding those before)
/// takes the grasp's observations from there, predicting its mean after each (into `means`),
/// and the step of each later observation the filter applied counts at its [`step_bound`],
/// added to the cumulative bound it went idle with (into `bounds`). The last observation of
/// the grasp is scored and not taken.
pub(crate) fn tighten_serial(
    experts: &mut [Expert],
    part: TightenPart<'_>,
    grasp: TightenGrasp<'_>,
    means: &mut [Vec<f64>],
    bounds: &mut [f64],
) {
    let dim = means.first().map_or(0, Vec::len);
    let last = grasp.observations.len() / dim.max(1) - 1;
    for (i, e) in experts.iter_mut().enumerate() {
        if !part.selected[i] {
            continue;
        }
        let (from, mut cumulative) = part.idle_at[i];
        let (model, mean) = (e.model_mut(), &mut means[i]);
        for j in from + 1..=last {
            model.push(&grasp.observations[(j - 1) * dim..j * dim]);
            model.predict_mean(mean);
            if grasp.applied[j - 1] {
                let o = &grasp.observations[j * dim..(j + 1) * dim];
                let limits = &part.limits[i];
                cumulative += step_bound(grasp.density, limits, o, mean, &part.extra[i]);
            }
        }
        bounds[i] = cumulative;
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
    let cost = |i: usize, e: &Expert| match (work.0[i], work.1[i]) {
        (false, false) => 0,
        (on, _) => prediction_work(e.model().n_basis(), on),
    };
    let fill = |job: &mut Job, range: Range<usize>| {
        job.o.clear();
        job.o.extend_from_slice(o);
        job.active.clear();
        job.active.extend_from_slice(&work.0[range.clone()]);
        job.screened.clear();
        job.screened.extend_from_slice(&work.1[range]);
        job.backwards = backwards;
        job.tightens = false;
    };
    let first = |experts: &mut [Expert], means: &mut [Vec<f64>], vars: &mut [f64]| {
        let n = experts.len();
        let work = (&work.0[..n], &work.1[..n]);
        predict_serial(experts, means, vars, o, work, backwards);
    };
    run_parts(pool, experts, (means, vars), (cost, min_work), fill, first);
}

/// Each idle expert that `part.selected` marks is tightened over `grasp` ([`tighten_serial`];
/// `part` and `means` have one entry per expert, `bounds` receives each one's cumulative
/// bound): on the calling thread alone below `min_work` (the sum over the experts of
/// [`prediction_work`] of a mean, once per observation taken), in parts of about equal work on
/// the pool's workers otherwise.
pub(crate) fn tighten_all(
    pool: &mut Pool,
    experts: &mut Vec<Expert>,
    part: TightenPart<'_>,
    grasp: TightenGrasp<'_>,
    (means, bounds): (&mut [Vec<f64>], &mut [f64]),
    min_work: usize,
) {
    let dim = means.first().map_or(0, Vec::len);
    let last = grasp.observations.len() / dim.max(1) - 1;
    let cost = |i: usize, e: &Expert| match part.selected[i] {
        true => (last - part.idle_at[i].0) * prediction_work(e.model().n_basis(), false),
        false => 0,
    };
    let fill = |job: &mut Job, range: Range<usize>| {
        job.o.clear();
        job.o.extend_from_slice(grasp.observations);
        job.active.clear();
        job.active.extend_from_slice(&part.selected[range.clone()]);
        job.tightens = true;
        let t = &mut job.tightening;
        t.idle_at.clear();
        t.idle_at.extend_from_slice(&part.idle_at[range.clone()]);
        t.limits.clear();
        t.limits.extend_from_slice(&part.limits[range.clone()]);
        while t.extra.len() < range.len() {
            t.extra.push(vec![0.0; dim]);
        }
        for (to, from) in t.extra.iter_mut().zip(&part.extra[range]) {
            to.copy_from_slice(from);
        }
        t.applied.clear();
        t.applied.extend_from_slice(grasp.applied);
        t.density = Some(*grasp.density);
    };
    let first = |experts: &mut [Expert], means: &mut [Vec<f64>], bounds: &mut [f64]| {
        tighten_serial(experts, part, grasp, means, bounds);
    };
    run_parts(
        pool,
        experts,
        (means, bounds),
        (cost, min_work),
        fill,
        first,
    );
}

/// Runs a pass over `experts` that writes a row of `means` and an entry of `values` per expert:
/// with `cost(i, expert)` the work of expert `i` and `min_work` the least total worth the
/// workers, `first` on the calling thread for every expert; otherwise the experts cut into
/// consecutive parts of about equal cost, each part but the first moved to a worker in a job
/// that `fill` prepares for its range (the job's `run` does the pass on it), `first` on the
/// first part meanwhile, and the results copied back.
fn run_parts(
    pool: &mut Pool,
    experts: &mut Vec<Expert>,
    (means, values): (&mut [Vec<f64>], &mut [f64]),
    (cost, min_work): (impl Fn(usize, &Expert) -> usize, usize),
    mut fill: impl FnMut(&mut Job, Range<usize>),
    first: impl FnOnce(&mut [Expert], &mut [Vec<f64>], &mut [f64]),
) {
    let n = experts.len();
    let total: usize = experts.iter().enumerate().map(|(i, e)| cost(i, e)).sum();
    if n < 2 || total < min_work {
        return first(experts, &mut means[..n], &mut values[..n]);
    }
    let workers = pool.workers();
    let parts = (workers.len() + 1).min(n);
    if parts < 2 {
        return first(experts, &mut means[..n], &mut values[..n]);
    }
    // cut[w] is where part w starts: the first expert past w / parts of the total cost.
    let mut cut = [0usize; 65];
    let parts = parts.min(cut.len() - 1);
    let mut acc = 0;
    let mut w = 1;
    for (i, e) in experts.iter().enumerate() {
        while w < parts && acc * parts >= total * w {
            cut[w] = i;
            w += 1;
        }
        acc += cost(i, e);
    }
    for c in &mut cut[w..parts] {
        *c = n;
    }
    cut[parts] = n;
    // Hand out the parts from the last, each moved off the end of `experts`.
    let dim = means.first().map_or(0, Vec::len);
    for w in (1..parts).rev() {
        let worker = &mut workers[w - 1];
        let mut job = worker.idle.take().unwrap_or_default();
        let range = cut[w]..cut[w + 1];
        job.experts.extend(experts.drain(cut[w]..));
        while job.means.len() < range.len() {
            job.means.push(vec![0.0; dim]);
        }
        for (to, from) in job.means.iter_mut().zip(&means[range.clone()]) {
            to.copy_from_slice(from);
        }
        job.vars.clear();
        job.vars.extend_from_slice(&values[range.clone()]);
        fill(&mut job, range);
        worker.mail.jobs.put(job);
    }
    let end = cut[1];
    first(experts, &mut means[..end], &mut values[..end]);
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
        values[range].copy_from_slice(&job.vars[..job.experts.len()]);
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
