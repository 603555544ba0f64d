# Prometheus for deploy/compose.yaml: each replica's /metrics, every 5 s.
global:
  scrape_interval: 5s
scrape_configs:
  - job_name: graspd
    metrics_path: /metrics
    static_configs:
      - targets: ["graspd-1:50051", "graspd-2:50051", "graspd-3:50051"]
