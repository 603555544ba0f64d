//! Plans on a synthetic VGA view in a loop, for profiling:
//! `cargo run --release --example profile_plan [OBJECT] [N]`.
fn main() {
    let mut args = std::env::args().skip(1);
    let object = args.next().unwrap_or_else(|| "bottle".into());
    let n: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(200);
    let view = graspd::sim::tabletop_view(
        graspd::sim::Shape::builtin(&object).expect("a built-in object"),
        0.0,
        0.7,
        30f64.to_radians(),
        0.0,
        &graspd::sim::Camera::kinect(),
    );
    let config = graspd::planner::PlannerConfig::default();
    let t = std::time::Instant::now();
    let mut last = None;
    for _ in 0..n {
        last = Some(graspd::planner::plan(
            &view.cloud,
            &view.world_from_sensor,
            &config,
        ));
    }
    let plan = last.expect("n > 0");
    println!(
        "{object}: {} in {:.2} ms per plan",
        plan.outcome.name(),
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    );
}
