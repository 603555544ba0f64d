//! What `/metrics` shows, in Prometheus' text format (the `prometheus`
//! crate): request counts by robot, transport and code; request durations
//! by stage (queue, decode, plan, total), robot and outcome; cloud bytes
//! received by encoding; the pool's gauges and job counters; credential
//! refusals. Robot labels
//! are the configured profiles' ids only — any other id is `unknown` — so a
//! client cannot grow the label set.

use prometheus::{
    Encoder, HistogramOpts, HistogramVec, IntCounterVec, IntGauge, Opts, Registry, TextEncoder,
};

use super::pool::PoolStats;

/// Seconds: 0.5 ms to 10 s.
const BUCKETS: [f64; 16] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.002, 0.004, 0.006, 0.008, 0.012, 0.02, 0.035, 0.06, 0.1,
    0.25, 1.0, 10.0,
];

pub struct Metrics {
    registry: Registry,
    robots: Vec<String>,
    requests: IntCounterVec,
    durations: HistogramVec,
    bytes: IntCounterVec,
    workers: IntGauge,
    waiting: IntGauge,
    running: IntGauge,
    jobs: IntCounterVec,
    auth_failures: IntCounterVec,
}

impl Metrics {
    pub fn new(robots: Vec<String>) -> Self {
        let registry = Registry::new();
        let requests = IntCounterVec::new(
            Opts::new(
                "graspd_requests_total",
                "Plan requests answered, by robot, transport and gRPC code.",
            ),
            &["robot", "transport", "code"],
        )
        .expect("valid metric");
        let durations = HistogramVec::new(
            HistogramOpts::new(
                "graspd_request_duration_seconds",
                "Where a plan request's time went: queue, decode, plan, total.",
            )
            .buckets(BUCKETS.to_vec()),
            &["stage", "robot", "outcome"],
        )
        .expect("valid metric");
        let bytes = IntCounterVec::new(
            Opts::new(
                "graspd_cloud_bytes_received_total",
                "Cloud body bytes received, as sent (compressed), by encoding.",
            ),
            &["encoding"],
        )
        .expect("valid metric");
        let gauge = |name: &str, help: &str| IntGauge::new(name, help).expect("valid metric");
        let workers = gauge("graspd_workers", "Planner threads.");
        let waiting = gauge("graspd_requests_waiting", "Requests waiting for a worker.");
        let running = gauge("graspd_requests_running", "Requests being planned.");
        let jobs = IntCounterVec::new(
            Opts::new("graspd_jobs_total", "Jobs by how they ended."),
            &["end"],
        )
        .expect("valid metric");
        let auth_failures = IntCounterVec::new(
            Opts::new(
                "graspd_auth_failures_total",
                "Requests refused for their credential: unauthenticated (none, or unknown) or permission_denied (another robot's).",
            ),
            &["reason"],
        )
        .expect("valid metric");
        for c in [&requests, &bytes, &jobs, &auth_failures] {
            registry
                .register(Box::new(c.clone()))
                .expect("unique metric");
        }
        registry
            .register(Box::new(durations.clone()))
            .expect("unique metric");
        for g in [&workers, &waiting, &running] {
            registry
                .register(Box::new(g.clone()))
                .expect("unique metric");
        }
        Self {
            registry,
            robots,
            requests,
            durations,
            bytes,
            workers,
            waiting,
            running,
            jobs,
            auth_failures,
        }
    }

    /// A request refused by the credential check.
    pub fn auth_failure(&self, e: &super::error::ServiceError) {
        let reason = match e {
            super::error::ServiceError::PermissionDenied(_) => "permission_denied",
            _ => "unauthenticated",
        };
        self.auth_failures.with_label_values(&[reason]).inc();
    }

    fn robot<'a>(&'a self, id: &'a str) -> &'a str {
        if self.robots.iter().any(|r| r == id) {
            id
        } else {
            "unknown"
        }
    }

    /// One request answered with `code`.
    pub fn request(&self, robot: &str, transport: &str, code: tonic::Code) {
        let code = format!("{code:?}");
        self.requests
            .with_label_values(&[self.robot(robot), transport, &code])
            .inc();
    }

    /// A planned request's stage times [ms] and outcome.
    pub fn durations(&self, robot: &str, outcome: &str, stages: [(&str, f64); 4]) {
        for (stage, ms) in stages {
            self.durations
                .with_label_values(&[stage, self.robot(robot), outcome])
                .observe(ms / 1e3);
        }
    }

    /// A request refused at admission (overload, the robot's share or
    /// rate), `ms` after it reached the handler: stage `total`, outcome
    /// `refused`.
    pub fn refused(&self, robot: &str, ms: f64) {
        self.durations
            .with_label_values(&["total", self.robot(robot), "refused"])
            .observe(ms / 1e3);
    }

    /// `n` cloud bytes received in `encoding`.
    pub fn received(&self, encoding: &str, n: usize) {
        self.bytes.with_label_values(&[encoding]).inc_by(n as u64);
    }

    /// The text exposition, the pool's state as of now.
    pub fn render(&self, pool: &PoolStats) -> Vec<u8> {
        self.workers.set(pool.workers as i64);
        self.waiting.set(pool.waiting as i64);
        self.running.set(pool.running as i64);
        for (end, n) in [
            ("completed", pool.completed),
            ("expired", pool.expired),
            ("abandoned", pool.abandoned),
            ("panicked", pool.panicked),
        ] {
            let c = self.jobs.with_label_values(&[end]);
            c.inc_by(n.saturating_sub(c.get()));
        }
        let mut out = Vec::new();
        TextEncoder::new()
            .encode(&self.registry.gather(), &mut out)
            .expect("text encoding cannot fail");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats() -> PoolStats {
        PoolStats {
            workers: 2,
            waiting: 0,
            running: 1,
            completed: 5,
            expired: 1,
            abandoned: 0,
            panicked: 0,
        }
    }

    /// A robot id no profile has is `unknown`: clients cannot add labels.
    #[test]
    fn unconfigured_robots_share_one_label() {
        let m = Metrics::new(vec!["ur5".into()]);
        for id in ["ur5", "cell-7", "x".repeat(200).as_str()] {
            m.request(id, "grpc", tonic::Code::NotFound);
        }
        m.durations(
            "ur5",
            "grasp",
            [
                ("queue", 0.1),
                ("decode", 1.0),
                ("plan", 4.0),
                ("total", 5.2),
            ],
        );
        let text = String::from_utf8(m.render(&stats())).unwrap();
        assert!(
            text.contains(
                "graspd_requests_total{code=\"NotFound\",robot=\"unknown\",transport=\"grpc\"} 2"
            ),
            "{text}"
        );
        assert!(
            text.contains(
                "graspd_requests_total{code=\"NotFound\",robot=\"ur5\",transport=\"grpc\"} 1"
            ),
            "{text}"
        );
        assert!(text.contains("graspd_request_duration_seconds_bucket{outcome=\"grasp\",robot=\"ur5\",stage=\"plan\",le=\"0.006\"} 1"), "{text}");
        assert!(
            text.contains("graspd_jobs_total{end=\"completed\"} 5"),
            "{text}"
        );
        // Scraped again, the job counters do not double.
        let again = String::from_utf8(m.render(&stats())).unwrap();
        assert!(
            again.contains("graspd_jobs_total{end=\"completed\"} 5"),
            "{again}"
        );
    }
}
