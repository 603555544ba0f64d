//! The worker pool: planning runs on N dedicated threads, never on the async
//! reactor. [`Pool::submit`] is the one place a request is admitted: it is
//! refused at once when the waiting queue is full or the robot already has
//! its share in flight, or is over its rate limit (a token bucket). Waiting
//! jobs sit in one queue per robot, served weighted round-robin (a robot of
//! weight w takes up to w jobs a turn), so one robot cannot starve the
//! others and a heavier one gets its multiple under contention.
//!
//! A job whose caller has gone (its receiver dropped) or whose deadline has
//! passed is dropped without running when a worker reaches it. A panic in a
//! job is caught: that caller gets `Internal`, and the thread keeps serving.

use std::collections::{HashMap, VecDeque};
use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::sync::oneshot;

use super::error::ServiceError;

/// Admission limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoolLimits {
    pub workers: usize,
    /// Jobs that may wait for a worker, over all robots.
    pub queue_capacity: usize,
    /// Jobs one robot may have admitted, waiting or running.
    pub per_robot_limit: usize,
    pub retry_after_s: u32,
    /// Added to the planner threads' nice value (Linux; 0 = as the process).
    pub worker_nice: i32,
}

/// One robot's share of the pool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Share {
    /// Jobs a turn of the round-robin (1 = an equal share).
    pub weight: u32,
    /// Requests a second it may send, with bursts of `burst`; `None`: no limit.
    pub rate_per_s: Option<f64>,
    pub burst: f64,
}

impl Default for Share {
    fn default() -> Self {
        Self {
            weight: 1,
            rate_per_s: None,
            burst: 1.0,
        }
    }
}

/// What a job returns, with how long it waited for a worker.
pub struct Done<T> {
    pub value: T,
    pub queue_wait: Duration,
}

type Work<T> = Box<dyn FnOnce() -> Result<T, ServiceError> + Send>;

struct Job<T> {
    robot: String,
    deadline: Option<Instant>,
    admitted: Instant,
    work: Work<T>,
    reply: oneshot::Sender<Result<Done<T>, ServiceError>>,
}

struct State<T> {
    queues: HashMap<String, VecDeque<Job<T>>>,
    /// Robots with waiting jobs, in service order.
    turn: VecDeque<String>,
    waiting: usize,
    running: usize,
    per_robot: HashMap<String, usize>,
    /// Jobs the robot at the front of `turn` has taken this turn.
    taken: u32,
    /// Token buckets: tokens and when they were counted.
    buckets: HashMap<String, (f64, Instant)>,
    closing: bool,
    completed: u64,
    expired: u64,
    abandoned: u64,
    panicked: u64,
}

struct Shared<T> {
    state: Mutex<State<T>>,
    wake: Condvar,
    limits: PoolLimits,
    shares: HashMap<String, Share>,
}

impl<T> Shared<T> {
    fn lock(&self) -> MutexGuard<'_, State<T>> {
        // A panic never happens while the lock is held (jobs run unlocked),
        // so a poisoned lock still holds consistent counts.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A fixed set of planner threads behind bounded, per-robot admission.
pub struct Pool<T: Send + 'static> {
    shared: Arc<Shared<T>>,
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
}

/// Counts for readiness and metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PoolStats {
    pub workers: usize,
    pub waiting: usize,
    pub running: usize,
    /// Jobs run to an answer (including errors from the job itself).
    pub completed: u64,
    /// Jobs dropped unrun because their deadline passed while waiting.
    pub expired: u64,
    /// Jobs dropped unrun because their caller had gone.
    pub abandoned: u64,
    /// Jobs that panicked.
    pub panicked: u64,
}

impl<T: Send + 'static> Pool<T> {
    /// Starts `limits.workers` threads, every robot with an equal share.
    pub fn start(limits: PoolLimits) -> Self {
        Self::start_with_shares(limits, HashMap::new())
    }

    /// Starts `limits.workers` threads; robots not in `shares` get the default.
    pub fn start_with_shares(limits: PoolLimits, shares: HashMap<String, Share>) -> Self {
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                queues: HashMap::new(),
                turn: VecDeque::new(),
                waiting: 0,
                running: 0,
                per_robot: HashMap::new(),
                taken: 0,
                buckets: HashMap::new(),
                closing: false,
                completed: 0,
                expired: 0,
                abandoned: 0,
                panicked: 0,
            }),
            wake: Condvar::new(),
            limits,
            shares,
        });
        let threads = (0..limits.workers.max(1))
            .map(|k| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("graspd-plan-{k}"))
                    .spawn(move || {
                        lower_priority(limits.worker_nice);
                        worker(&shared)
                    })
                    .expect("spawning a planner thread")
            })
            .collect();
        Self {
            shared,
            threads: Mutex::new(threads),
        }
    }

    /// Admits `work` for `robot` or refuses at once. The receiver yields the
    /// job's result; dropping it abandons the job (its slot frees when a
    /// worker reaches it, without running it).
    pub fn submit(
        &self,
        robot: &str,
        deadline: Option<Instant>,
        work: impl FnOnce() -> Result<T, ServiceError> + Send + 'static,
    ) -> Result<oneshot::Receiver<Result<Done<T>, ServiceError>>, ServiceError> {
        let limits = self.shared.limits;
        let mut s = self.shared.lock();
        if s.closing {
            return Err(ServiceError::Unavailable);
        }
        let mine = s.per_robot.get(robot).copied().unwrap_or(0);
        if mine >= limits.per_robot_limit {
            return Err(ServiceError::Overloaded {
                what: format!(
                    "robot {robot:?} already has {mine} requests in flight (limit {})",
                    limits.per_robot_limit
                ),
                retry_after_s: limits.retry_after_s,
            });
        }
        // Waiting room: jobs beyond those an idle worker takes at once.
        let idle = limits.workers.saturating_sub(s.running + s.waiting);
        if idle == 0 && s.waiting >= limits.queue_capacity {
            return Err(ServiceError::Overloaded {
                what: format!(
                    "{} requests are waiting (queue capacity {})",
                    s.waiting, limits.queue_capacity
                ),
                retry_after_s: limits.retry_after_s,
            });
        }
        let share = self.shared.shares.get(robot).copied().unwrap_or_default();
        if let Some(rate) = share.rate_per_s {
            let now = Instant::now();
            let (tokens, at) = s
                .buckets
                .entry(robot.to_string())
                .or_insert((share.burst, now));
            *tokens = (*tokens + now.duration_since(*at).as_secs_f64() * rate).min(share.burst);
            *at = now;
            if *tokens < 1.0 {
                let due = (1.0 - *tokens) / rate;
                return Err(ServiceError::Overloaded {
                    what: format!(
                        "robot {robot:?} is over its rate limit of {rate} requests/s (burst {}); the next is due in {due:.3} s",
                        share.burst
                    ),
                    retry_after_s: due.ceil().max(1.0) as u32,
                });
            }
            *tokens -= 1.0;
        }
        let (tx, rx) = oneshot::channel();
        let job = Job {
            robot: robot.to_string(),
            deadline,
            admitted: Instant::now(),
            work: Box::new(work),
            reply: tx,
        };
        *s.per_robot.entry(robot.to_string()).or_insert(0) += 1;
        let queue = s.queues.entry(robot.to_string()).or_default();
        let was_empty = queue.is_empty();
        queue.push_back(job);
        if was_empty {
            s.turn.push_back(robot.to_string());
        }
        s.waiting += 1;
        drop(s);
        self.shared.wake.notify_one();
        Ok(rx)
    }

    pub fn stats(&self) -> PoolStats {
        let s = self.shared.lock();
        PoolStats {
            workers: self.shared.limits.workers.max(1),
            waiting: s.waiting,
            running: s.running,
            completed: s.completed,
            expired: s.expired,
            abandoned: s.abandoned,
            panicked: s.panicked,
        }
    }

    /// Refuses new jobs, lets the admitted ones finish, and joins the threads.
    pub fn shutdown(&self) {
        self.shared.lock().closing = true;
        self.shared.wake.notify_all();
        let threads = std::mem::take(&mut *self.threads.lock().unwrap_or_else(|e| e.into_inner()));
        for t in threads {
            let _ = t.join();
        }
    }
}

impl<T: Send + 'static> Drop for Pool<T> {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn next_job<T>(s: &mut State<T>, shares: &HashMap<String, Share>) -> Option<Job<T>> {
    let robot = s.turn.pop_front()?;
    let queue = s.queues.get_mut(&robot)?;
    let job = queue.pop_front()?;
    let weight = shares.get(&robot).map_or(1, |w| w.weight.max(1));
    s.taken += 1;
    if queue.is_empty() {
        s.queues.remove(&robot);
        s.taken = 0;
    } else if s.taken < weight {
        // Its turn goes on.
        s.turn.push_front(robot);
    } else {
        s.taken = 0;
        s.turn.push_back(robot);
    }
    s.waiting -= 1;
    s.running += 1;
    Some(job)
}

fn worker<T>(shared: &Shared<T>) {
    loop {
        let job = {
            let mut s = shared.lock();
            loop {
                if let Some(job) = next_job(&mut s, &shared.shares) {
                    break job;
                }
                if s.closing {
                    return;
                }
                s = shared.wake.wait(s).unwrap_or_else(|e| e.into_inner());
            }
        };
        let Job {
            robot,
            deadline,
            admitted,
            work,
            reply,
        } = job;
        let queue_wait = admitted.elapsed();
        #[derive(PartialEq)]
        enum End {
            Completed,
            Expired,
            Abandoned,
            Panicked,
        }
        let (answer, end) = if deadline.is_some_and(|d| Instant::now() >= d) {
            let expired = Err(ServiceError::DeadlineExceeded {
                stage: "waiting for a worker",
            });
            (Some(expired), End::Expired)
        } else if reply.is_closed() {
            (None, End::Abandoned)
        } else {
            match std::panic::catch_unwind(AssertUnwindSafe(work)) {
                Ok(r) => (
                    Some(r.map(|value| Done { value, queue_wait })),
                    End::Completed,
                ),
                Err(payload) => {
                    let what = payload
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| payload.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "panic".into());
                    tracing::error!(robot = %robot, "planner panicked: {what}");
                    let failed = Err(ServiceError::Internal(format!(
                        "the planner failed on this request ({what})"
                    )));
                    (Some(failed), End::Panicked)
                }
            }
        };
        // The slot is released and the job counted before the answer can
        // reach its caller: a caller's next request must find this one gone,
        // or a robot using exactly its limit races its own previous request.
        {
            let mut s = shared.lock();
            match end {
                End::Completed => s.completed += 1,
                End::Expired => s.expired += 1,
                End::Abandoned => s.abandoned += 1,
                End::Panicked => s.panicked += 1,
            }
            s.running -= 1;
            if let Some(n) = s.per_robot.get_mut(&robot) {
                *n -= 1;
                if *n == 0 {
                    s.per_robot.remove(&robot);
                }
            }
        }
        if let Some(answer) = answer {
            let _ = reply.send(answer);
        }
    }
}

/// Raises the calling thread's nice value by `by` (Linux: nice is per
/// thread): planners then yield the cores to the threads that admit and
/// refuse requests, so a refusal is answered at once even when every
/// planner is busy. Not being allowed is logged, not fatal.
fn lower_priority(by: i32) {
    if by == 0 {
        return;
    }
    #[cfg(target_os = "linux")]
    // SAFETY: gettid and get/setpriority take plain integers and touch no
    // memory of ours.
    unsafe {
        let tid = libc::gettid() as libc::id_t;
        let now = libc::getpriority(libc::PRIO_PROCESS, tid);
        if libc::setpriority(libc::PRIO_PROCESS, tid, (now + by).clamp(-20, 19)) != 0 {
            tracing::warn!(
                by,
                "pool.worker_nice: could not change the planner threads' priority"
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(workers: usize, queue: usize, per_robot: usize) -> PoolLimits {
        PoolLimits {
            workers,
            queue_capacity: queue,
            per_robot_limit: per_robot,
            retry_after_s: 1,
            worker_nice: 0,
        }
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn planner_threads_run_nicer_by_worker_nice() {
        // SAFETY: plain integer calls, as in `lower_priority`.
        let nice =
            || unsafe { libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t) };
        let here = nice();
        let pool: Pool<i32> = Pool::start(PoolLimits {
            worker_nice: 3,
            ..limits(1, 2, 2)
        });
        let rx = pool.submit("a", None, move || Ok(nice())).unwrap();
        let there = rx.blocking_recv().unwrap().unwrap().value;
        assert_eq!(there, (here + 3).min(19));
        assert_eq!(nice(), here, "the caller's thread is untouched");
        pool.shutdown();
    }

    #[test]
    fn refuses_beyond_the_queue_and_serves_the_rest() {
        let pool: Pool<usize> = Pool::start(limits(1, 2, 100));
        let gate = Arc::new(std::sync::Barrier::new(2));
        let g = Arc::clone(&gate);
        let first = pool.submit("a", None, move || {
            g.wait();
            Ok(0)
        });
        let mut rxs = vec![first.unwrap()];
        // Wait until the worker holds the first job.
        while pool.stats().running == 0 {
            std::thread::yield_now();
        }
        for k in 1..=2 {
            rxs.push(pool.submit("a", None, move || Ok(k)).unwrap());
        }
        assert!(matches!(
            pool.submit("a", None, || Ok(9)),
            Err(ServiceError::Overloaded { .. })
        ));
        gate.wait();
        let got: Vec<usize> = rxs
            .into_iter()
            .map(|rx| rx.blocking_recv().unwrap().unwrap().value)
            .collect();
        assert_eq!(got, vec![0, 1, 2]);
    }

    #[test]
    fn per_robot_limit_leaves_room_for_others() {
        let pool: Pool<()> = Pool::start(limits(1, 10, 2));
        let gate = Arc::new(std::sync::Barrier::new(2));
        let g = Arc::clone(&gate);
        let a1 = pool
            .submit("a", None, move || {
                g.wait();
                Ok(())
            })
            .unwrap();
        let a2 = pool.submit("a", None, || Ok(())).unwrap();
        assert!(matches!(
            pool.submit("a", None, || Ok(())),
            Err(ServiceError::Overloaded { .. })
        ));
        let b = pool.submit("b", None, || Ok(())).unwrap();
        gate.wait();
        for rx in [a1, a2, b] {
            rx.blocking_recv().unwrap().unwrap();
        }
    }

    #[test]
    fn a_panic_answers_internal_and_the_thread_survives() {
        let pool: Pool<u8> = Pool::start(limits(1, 4, 4));
        let rx = pool.submit("a", None, || panic!("boom")).unwrap();
        assert!(
            matches!(rx.blocking_recv().unwrap(), Err(ServiceError::Internal(m)) if m.contains("boom"))
        );
        let rx = pool.submit("a", None, || Ok(7)).unwrap();
        assert_eq!(rx.blocking_recv().unwrap().unwrap().value, 7);
    }

    #[test]
    fn expired_jobs_are_not_run() {
        let pool: Pool<()> = Pool::start(limits(1, 4, 4));
        let ran = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let r = Arc::clone(&ran);
        let past = Instant::now() - Duration::from_millis(1);
        let rx = pool
            .submit("a", Some(past), move || {
                r.store(true, std::sync::atomic::Ordering::SeqCst);
                Ok(())
            })
            .unwrap();
        assert!(matches!(
            rx.blocking_recv().unwrap(),
            Err(ServiceError::DeadlineExceeded { .. })
        ));
        assert!(!ran.load(std::sync::atomic::Ordering::SeqCst));
    }

    /// The order in which `pool` (one worker) runs `jobs` (robot, count),
    /// all submitted while the worker is held by another job.
    fn service_order(pool: &Pool<String>, jobs: &[(&str, usize)]) -> Vec<String> {
        let gate = Arc::new(std::sync::Barrier::new(2));
        let g = Arc::clone(&gate);
        let hold = pool
            .submit("z", None, move || {
                g.wait();
                Ok("z".into())
            })
            .unwrap();
        while pool.stats().running == 0 {
            std::thread::yield_now();
        }
        let order = Arc::new(Mutex::new(Vec::new()));
        let mut rxs = Vec::new();
        for &(robot, n) in jobs {
            for _ in 0..n {
                let o = Arc::clone(&order);
                let name = robot.to_string();
                rxs.push(
                    pool.submit(robot, None, move || {
                        o.lock().unwrap().push(name.clone());
                        Ok(name)
                    })
                    .unwrap(),
                );
            }
        }
        gate.wait();
        hold.blocking_recv().unwrap().unwrap();
        for rx in rxs {
            rx.blocking_recv().unwrap().unwrap();
        }
        let order = order.lock().unwrap().clone();
        order
    }

    #[test]
    fn round_robin_across_robots() {
        let pool: Pool<String> = Pool::start(limits(1, 100, 100));
        let order = service_order(&pool, &[("a", 4), ("b", 2)]);
        assert_eq!(order, vec!["a", "b", "a", "b", "a", "a"]);
    }

    /// Weight 2 takes two jobs a turn: a, a, b, a, a, b, …
    #[test]
    fn a_heavier_robot_gets_its_multiple() {
        let shares = HashMap::from([(
            "a".to_string(),
            Share {
                weight: 2,
                ..Share::default()
            },
        )]);
        let pool: Pool<String> = Pool::start_with_shares(limits(1, 100, 100), shares);
        let order = service_order(&pool, &[("a", 6), ("b", 4)]);
        assert_eq!(
            order,
            vec!["a", "a", "b", "a", "a", "b", "a", "a", "b", "b"]
        );
    }

    /// A burst of 3 at 2 requests/s: three admitted, the fourth refused
    /// with a Retry-After of 1 s; half a second later one more is admitted.
    #[test]
    fn a_rate_limit_refuses_past_the_burst_and_refills() {
        let shares = HashMap::from([(
            "a".to_string(),
            Share {
                weight: 1,
                rate_per_s: Some(2.0),
                burst: 3.0,
            },
        )]);
        let pool: Pool<()> = Pool::start_with_shares(limits(2, 100, 100), shares);
        let rxs: Vec<_> = (0..3)
            .map(|_| pool.submit("a", None, || Ok(())).unwrap())
            .collect();
        match pool.submit("a", None, || Ok(())) {
            Err(ServiceError::Overloaded {
                what,
                retry_after_s,
            }) => {
                assert!(what.contains("rate limit of 2 requests/s"), "{what}");
                assert_eq!(retry_after_s, 1);
            }
            other => panic!("not refused: {:?}", other.map(|_| ())),
        }
        // Other robots are not limited by a's bucket.
        pool.submit("b", None, || Ok(())).unwrap();
        std::thread::sleep(Duration::from_millis(550));
        pool.submit("a", None, || Ok(())).unwrap();
        for rx in rxs {
            rx.blocking_recv().unwrap().unwrap();
        }
    }
}
