# Three graspd replicas behind HAProxy (gRPC balanced per request), with
# Prometheus scraping every replica's /metrics.
#   docker compose -f deploy/compose.yaml up -d --build
#   graspd call --addr 127.0.0.1:50051 --synthetic bottle
# Robots connect to the balancer on 50051; Prometheus is on 9090.
x-graspd: &graspd
  build:
    context: ..
    dockerfile: Dockerfile
  image: graspd:latest
  command: ["serve", "--config", "/etc/graspd/graspd.toml", "--listen", "0.0.0.0:50051"]
  volumes:
    - ../examples/graspd.toml:/etc/graspd/graspd.toml:ro
  environment:
    RUST_LOG: info
  # The image's HEALTHCHECK (graspd health, grpc.health.v1) applies.
  stop_signal: SIGTERM
  stop_grace_period: 30s
  restart: unless-stopped
  deploy:
    resources:
      limits:
        cpus: "2"
        memory: 1g

services:
  graspd-1: *graspd
  graspd-2: *graspd
  graspd-3: *graspd

  balancer:
    image: docker.io/library/haproxy:2.6
    # The same file deploy/haproxy/test.sh runs on loopback in CI.
    volumes:
      - ./haproxy/haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    environment:
      GRASPD_LB_LISTEN: "0.0.0.0:50051"
      GRASPD_LB_STATS: /tmp/haproxy.sock
      GRASPD_1: graspd-1:50051
      GRASPD_2: graspd-2:50051
      GRASPD_3: graspd-3:50051
    ports:
      - "127.0.0.1:50051:50051"
    depends_on:
      graspd-1:
        condition: service_healthy
      graspd-2:
        condition: service_healthy
      graspd-3:
        condition: service_healthy

  prometheus:
    image: docker.io/prom/prometheus:v2.53.0
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ports:
      - "127.0.0.1:9090:9090"
    depends_on: [graspd-1, graspd-2, graspd-3]
