//! `graspd load`: load against a graspd server as a fleet of robots sees it.
//!
//! R simulated robots, each with its own robot id and its own pre-rendered
//! scene (encoded once, so the generator is not the bottleneck). Open loop:
//! requests leave at a fixed total rate and each latency is measured from its
//! *intended* send time, so a stalled server cannot hide its queueing
//! (coordinated omission). Closed loop: C callers, each sending its next
//! request when the last is answered. Latencies go into an HDR histogram.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde::Serialize;

use crate::cloud::wire::Codec;
use crate::service::client::{self, Encoding};
use crate::service::proto::{self, grasp_planner_client::GraspPlannerClient};
use crate::sim::{tabletop_view, Camera, Shape};

/// How to load the server.
#[derive(Debug, Clone)]
pub struct LoadSpec {
    pub addr: String,
    /// Robot ids to use, one simulated robot each.
    pub robots: Vec<String>,
    pub encoding: Encoding,
    pub codec: Codec,
    pub http: bool,
    /// `Some(rate)`: open loop at this many requests per second in total;
    /// `None`: closed loop with `concurrency` callers.
    pub rate: Option<f64>,
    /// Open loop with a rate of its own per robot (requests per second, in
    /// `robots` order); overrides `rate`.
    pub rates: Option<Vec<f64>>,
    pub concurrency: usize,
    pub duration: Duration,
    /// Token and TLS for every request.
    pub security: client::Security,
}

/// One robot's share of the run.
#[derive(Debug, Clone, Serialize)]
pub struct RobotReport {
    pub robot: String,
    pub ok: u64,
    pub errors: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
}

/// What the run measured.
#[derive(Debug, Clone, Serialize)]
pub struct LoadReport {
    pub mode: String,
    pub robots: usize,
    pub encoding: String,
    pub transport: String,
    pub requests: u64,
    pub ok: u64,
    /// Errors by gRPC code or HTTP status.
    pub errors: BTreeMap<String, u64>,
    pub duration_s: f64,
    pub achieved_rate_per_s: f64,
    pub p50_ms: f64,
    pub p90_ms: f64,
    pub p99_ms: f64,
    pub p999_ms: f64,
    pub max_ms: f64,
    /// Refusals (any error answer): how fast they came back.
    pub refused_p50_ms: f64,
    pub refused_p99_ms: f64,
    /// Answers whose `request_id` or `robot_id` was not the request's (a
    /// swapped or misrouted answer): counted as errors `MISMATCH` too.
    pub mismatched: u64,
    /// Cloud bytes per request on the wire.
    pub body_bytes: usize,
    /// Each robot's answers and latencies.
    pub per_robot: Vec<RobotReport>,
}

struct Tally {
    hist: Histogram<u64>,
    refused: Histogram<u64>,
    ok: u64,
    errors: BTreeMap<String, u64>,
    /// Per robot: latencies of its answers, its errors.
    robots: Vec<(Histogram<u64>, u64)>,
}

enum Wire {
    Grpc(Box<proto::PlanRequest>),
    Http(Vec<u8>),
}

/// A gRPC status code by its canonical name (as the gRPC documentation and
/// graspd's README write it).
fn code_name(code: tonic::Code) -> &'static str {
    use tonic::Code::*;
    match code {
        Ok => "OK",
        Cancelled => "CANCELLED",
        Unknown => "UNKNOWN",
        InvalidArgument => "INVALID_ARGUMENT",
        DeadlineExceeded => "DEADLINE_EXCEEDED",
        NotFound => "NOT_FOUND",
        AlreadyExists => "ALREADY_EXISTS",
        PermissionDenied => "PERMISSION_DENIED",
        ResourceExhausted => "RESOURCE_EXHAUSTED",
        FailedPrecondition => "FAILED_PRECONDITION",
        Aborted => "ABORTED",
        OutOfRange => "OUT_OF_RANGE",
        Unimplemented => "UNIMPLEMENTED",
        Internal => "INTERNAL",
        Unavailable => "UNAVAILABLE",
        DataLoss => "DATA_LOSS",
        Unauthenticated => "UNAUTHENTICATED",
    }
}

/// Calls `at(i, intended)` at each intended send time `started + i · period`
/// before `duration` ends, on the calling thread, and returns how many.
/// An open-loop generator counts latency from the intended time, so its own
/// timer is in every figure: tokio's wakes on the next whole millisecond
/// (up to 1 ms late), a thread's sleep within tens of microseconds — what a
/// refusal in well under a millisecond needs to be measured at all.
fn paced(
    started: Instant,
    period: Duration,
    duration: Duration,
    mut at: impl FnMut(u64, Instant),
) -> u64 {
    let mut i = 0u64;
    loop {
        let intended = started + period.mul_f64(i as f64);
        if intended.duration_since(started) >= duration {
            return i;
        }
        if let Some(wait) = intended.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        at(i, intended);
        i += 1;
    }
}

/// Runs the load; blocks until done.
pub fn run(spec: &LoadSpec) -> Result<LoadReport, String> {
    if spec.robots.is_empty() {
        return Err("--robots: at least one".into());
    }
    // One scene per robot, rendered and encoded before the clock starts.
    let shapes = Shape::BUILTIN;
    let mut bodies = Vec::new();
    let mut body_bytes = 0;
    for (k, robot) in spec.robots.iter().enumerate() {
        let shape = Shape::builtin(shapes[k % shapes.len()]).expect("built-in");
        let v = tabletop_view(
            shape,
            0.3 * k as f64,
            0.7,
            0.5,
            0.2 * k as f64,
            &Camera::kinect(),
        );
        let req = client::plan_request(
            robot,
            &v.cloud,
            spec.encoding,
            spec.codec,
            None,
            Some(&v.world_from_sensor),
            &format!("load-{robot}"),
        )?;
        body_bytes = client::body_bytes(&req);
        bodies.push(if spec.http {
            // Each request's id goes in `x-request-id`, so the body is
            // encoded once.
            let mut req = req;
            req.request_id.clear();
            Wire::Http(
                serde_json::to_vec(&client::plan_request_json(&req)).map_err(|e| e.to_string())?,
            )
        } else {
            Wire::Grpc(Box::new(req))
        });
    }
    let bodies = Arc::new(bodies);
    if let Some(r) = &spec.rates {
        if r.len() != spec.robots.len() || r.iter().any(|x| !(*x > 0.0 && *x <= 100_000.0)) {
            return Err(format!(
                "--rates: one rate per robot ({} robots), each more than 0 and at most 100000 req/s",
                spec.robots.len()
            ));
        }
    }
    let hist = || Histogram::new_with_bounds(1, 60_000_000, 3).map_err(|e| e.to_string());
    let tally = Arc::new(Mutex::new(Tally {
        hist: hist()?,
        refused: hist()?,
        ok: 0,
        errors: BTreeMap::new(),
        robots: spec
            .robots
            .iter()
            .map(|_| hist().map(|h| (h, 0)))
            .collect::<Result<_, _>>()?,
    }));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let addr = spec.addr.clone();
    let clients: Vec<GraspPlannerClient<tonic::transport::Channel>> = if spec.http {
        Vec::new()
    } else {
        rt.block_on(async {
            let mut v = Vec::new();
            for _ in &spec.robots {
                let ch = crate::service::client::connect_replicas_with(
                    &addr,
                    std::time::Duration::from_secs(5),
                    &spec.security,
                )
                .await?;
                v.push(
                    GraspPlannerClient::new(ch)
                        .max_encoding_message_size(64 << 20)
                        .max_decoding_message_size(64 << 20),
                );
            }
            Ok::<_, String>(v)
        })?
    };
    // Every request gets its own id, and its answer must carry that id and
    // its robot's: a swapped or misrouted answer is an error, `MISMATCH`.
    let next_id = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let robots = Arc::new(spec.robots.clone());
    let send = {
        let bodies = Arc::clone(&bodies);
        let addr = addr.clone();
        let security = spec.security.clone();
        move |k: usize, mut grpc: Option<GraspPlannerClient<tonic::transport::Channel>>| {
            let bodies = Arc::clone(&bodies);
            let addr = addr.clone();
            let security = security.clone();
            let robot = robots[k].clone();
            let id = format!(
                "load-{robot}-{}",
                next_id.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            );
            async move {
                let matches = |got_id: &str, got_robot: &str| {
                    if got_id == id && got_robot == robot {
                        Ok(())
                    } else {
                        Err("MISMATCH".to_string())
                    }
                };
                match (&bodies[k], grpc.as_mut()) {
                    (Wire::Grpc(req), Some(c)) => {
                        let mut req = (**req).clone();
                        req.request_id.clone_from(&id);
                        match client::plan_retrying_with(c, &req, None, &security).await {
                            Ok(r) => matches(&r.request_id, &r.robot_id),
                            Err(s) => Err(code_name(s.code()).to_string()),
                        }
                    }
                    (Wire::Http(body), _) => {
                        let body = body.clone();
                        let header = id.clone();
                        let r = tokio::task::spawn_blocking(move || {
                            client::http_request_with(
                                &addr,
                                "POST",
                                "/v1/plan",
                                &[
                                    ("content-type", "application/json"),
                                    ("x-request-id", &header),
                                ],
                                &body,
                                &security,
                            )
                        })
                        .await
                        .map_err(|e| e.to_string())?;
                        match r {
                            Ok((200, _, body)) => {
                                let v: serde_json::Value =
                                    serde_json::from_slice(&body).unwrap_or_default();
                                matches(
                                    v["request_id"].as_str().unwrap_or(""),
                                    v["robot_id"].as_str().unwrap_or(""),
                                )
                            }
                            Ok((status, _, _)) => Err(format!("HTTP {status}")),
                            Err(e) => Err(format!("io: {e}")),
                        }
                    }
                    _ => Err("no client".into()),
                }
            }
        }
    };
    let record = |tally: &Arc<Mutex<Tally>>, k: usize, r: Result<(), String>, latency: Duration| {
        let mut t = tally.lock().unwrap_or_else(|e| e.into_inner());
        match r {
            Ok(()) => {
                t.ok += 1;
                let us = (latency.as_micros() as u64).max(1);
                let _ = t.hist.record(us);
                let _ = t.robots[k].0.record(us);
            }
            Err(code) => {
                let _ = t.refused.record((latency.as_micros() as u64).max(1));
                *t.errors.entry(code).or_insert(0) += 1;
                t.robots[k].1 += 1;
            }
        }
    };
    let started = Instant::now();
    let requests = rt.block_on(async {
        let mut tasks = Vec::new();
        let mut n: u64 = 0;
        match (&spec.rates, spec.rate) {
            (Some(rates), _) => {
                // One generator per robot, each at its own rate.
                let mut gens = Vec::new();
                for (k, rate) in rates.iter().enumerate() {
                    let period = Duration::from_secs_f64(1.0 / rate);
                    let (send, tally) = (send.clone(), Arc::clone(&tally));
                    let grpc = clients.get(k).cloned();
                    let duration = spec.duration;
                    let rt = tokio::runtime::Handle::current();
                    gens.push(tokio::task::spawn_blocking(move || {
                        let mut inner = Vec::new();
                        let sent = paced(started, period, duration, |_, intended| {
                            let fut = send(k, grpc.clone());
                            let tally = Arc::clone(&tally);
                            inner.push(rt.spawn(async move {
                                let r = fut.await;
                                record(&tally, k, r, intended.elapsed());
                            }));
                        });
                        (sent, inner)
                    }));
                }
                for g in gens {
                    if let Ok((sent, inner)) = g.await {
                        n += sent;
                        tasks.extend(inner);
                    }
                }
            }
            (None, Some(rate)) => {
                let period = Duration::from_secs_f64(1.0 / rate.max(1e-3));
                let (send, tally) = (send.clone(), Arc::clone(&tally));
                let clients = clients.clone();
                let robots = spec.robots.len();
                let duration = spec.duration;
                let rt = tokio::runtime::Handle::current();
                let generator = tokio::task::spawn_blocking(move || {
                    let mut inner = Vec::new();
                    let sent = paced(started, period, duration, |i, intended| {
                        let k = i as usize % robots;
                        let fut = send(k, clients.get(k).cloned());
                        let tally = Arc::clone(&tally);
                        inner.push(rt.spawn(async move {
                            let r = fut.await;
                            // From the intended send time: queueing in the generator counts too.
                            record(&tally, k, r, intended.elapsed());
                        }));
                    });
                    (sent, inner)
                });
                if let Ok((sent, inner)) = generator.await {
                    n = sent;
                    tasks = inner;
                }
            }
            (None, None) => {
                let sent = Arc::new(std::sync::atomic::AtomicU64::new(0));
                for c in 0..spec.concurrency.max(1) {
                    let k = c % spec.robots.len();
                    let grpc = clients.get(k).cloned();
                    let send = send.clone();
                    let tally = Arc::clone(&tally);
                    let sent = Arc::clone(&sent);
                    let end = started + spec.duration;
                    tasks.push(tokio::spawn(async move {
                        while Instant::now() < end {
                            let t = Instant::now();
                            let r = send(k, grpc.clone()).await;
                            record(&tally, k, r, t.elapsed());
                            sent.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        }
                    }));
                }
                for t in tasks.drain(..) {
                    let _ = t.await;
                }
                n = sent.load(std::sync::atomic::Ordering::Relaxed);
            }
        }
        for t in tasks {
            let _ = t.await;
        }
        n
    });
    let elapsed = started.elapsed().as_secs_f64();
    let t = tally.lock().unwrap_or_else(|e| e.into_inner());
    let q = |p: f64| t.hist.value_at_quantile(p) as f64 / 1e3;
    Ok(LoadReport {
        mode: match (&spec.rates, spec.rate) {
            (Some(r), _) => format!("open loop at {r:?} req/s per robot"),
            (None, Some(r)) => format!("open loop at {r} req/s"),
            (None, None) => format!("closed loop, {} callers", spec.concurrency.max(1)),
        },
        robots: spec.robots.len(),
        encoding: format!("{} + {}", spec.encoding.as_str(), spec.codec),
        transport: if spec.http {
            "HTTP/JSON".into()
        } else {
            "gRPC".into()
        },
        requests,
        ok: t.ok,
        errors: t.errors.clone(),
        duration_s: elapsed,
        achieved_rate_per_s: t.ok as f64 / elapsed,
        p50_ms: q(0.5),
        p90_ms: q(0.9),
        p99_ms: q(0.99),
        p999_ms: q(0.999),
        max_ms: t.hist.max() as f64 / 1e3,
        refused_p50_ms: t.refused.value_at_quantile(0.5) as f64 / 1e3,
        refused_p99_ms: t.refused.value_at_quantile(0.99) as f64 / 1e3,
        mismatched: t.errors.get("MISMATCH").copied().unwrap_or(0),
        body_bytes,
        per_robot: spec
            .robots
            .iter()
            .zip(&t.robots)
            .map(|(robot, (h, errors))| RobotReport {
                robot: robot.clone(),
                ok: h.len(),
                errors: *errors,
                p50_ms: h.value_at_quantile(0.5) as f64 / 1e3,
                p99_ms: h.value_at_quantile(0.99) as f64 / 1e3,
            })
            .collect(),
    })
}

impl LoadReport {
    pub fn text(&self) -> String {
        let errors = if self.errors.is_empty() {
            "no errors".to_string()
        } else {
            self.errors
                .iter()
                .map(|(code, n)| format!("{n} × {code}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "{} · {} robot(s) · {} over {} · {} B/request\n{} requests, {} ok, {errors}, {:.1} s, {:.1} answers/s\nlatency ms: p50 {:.2}  p90 {:.2}  p99 {:.2}  p99.9 {:.2}  max {:.2}\nrefusals ms: p50 {:.2}  p99 {:.2} · answers not matching their request: {}\n",
            self.mode, self.robots, self.encoding, self.transport, self.body_bytes, self.requests, self.ok, self.duration_s, self.achieved_rate_per_s,
            self.p50_ms, self.p90_ms, self.p99_ms, self.p999_ms, self.max_ms, self.refused_p50_ms, self.refused_p99_ms, self.mismatched
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every intended time before the end gets exactly one call, in order,
    /// and none is made before its time (a call early would send faster
    /// than the rate asked).
    #[test]
    fn the_pacer_calls_once_per_period_and_never_early() {
        let started = Instant::now();
        let period = Duration::from_millis(2);
        let mut calls = Vec::new();
        let n = paced(started, period, Duration::from_millis(21), |i, intended| {
            calls.push((i, intended, Instant::now()));
        });
        assert_eq!(n, 11, "0, 2, …, 20 ms are before 21 ms");
        assert_eq!(calls.len(), 11);
        for (k, (i, intended, at)) in calls.iter().enumerate() {
            assert_eq!(*i, k as u64);
            assert_eq!(*intended, started + period * k as u32);
            assert!(at >= intended, "call {k} came before its intended time");
        }
    }
}
