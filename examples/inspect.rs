fn main() {
    for a in std::env::args().skip(1) {
        let t = std::time::Instant::now();
        let pcd = graspd::cloud::pcd::read_pcd(std::path::Path::new(&a)).unwrap();
        let c = &pcd.cloud;
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for p in c.points.iter().filter(|p| graspd::cloud::is_finite(p)) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        println!(
            "{a}: {}x{} finite {} lo {:?} hi {:?} vp {:?} {:?}",
            c.width,
            c.height,
            c.finite_count(),
            lo,
            hi,
            c.cloud_from_sensor.translation.vector,
            c.cloud_from_sensor.rotation,
        );
        println!("  load {:?}", t.elapsed());
    }
}
