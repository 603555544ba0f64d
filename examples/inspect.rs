//! Plans on one cloud in a loop, for profiling: `cargo run --release --example inspect FILE [N]`.
fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("usage: inspect FILE [N]");
    let n: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(20);
    let cloud = graspd::cloud::read_cloud(std::path::Path::new(&path)).expect("readable cloud");
    let config = graspd::planner::PlannerConfig::default();
    let t = std::time::Instant::now();
    let mut last = None;
    for _ in 0..n {
        last = Some(graspd::planner::plan(
            &cloud,
            &cloud.cloud_from_sensor,
            &config,
        ));
    }
    let plan = last.expect("n > 0");
    println!(
        "{}: {} in {:.2} ms per plan",
        path,
        plan.outcome.name(),
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    );
}
