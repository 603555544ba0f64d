# graspd: the grasp-planning service (gRPC and HTTP on one port).
#   docker build -t graspd .
#   docker run -p 50051:50051 graspd
# Built and run on every CI run by deploy/image/test.sh (buildah and podman).

# --- build: the release binary -------------------------------------------
FROM docker.io/library/rust:1.95-bookworm AS build
# Only where the build must trust a proxy's CA (CI mounts the host's
# bundle and points this at it); unset elsewhere.
ARG CARGO_HTTP_CAINFO
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY proto proto
COPY src src
COPY benches benches
# The registry and target folders are build caches: a rebuild after a
# source change compiles graspd only, not its dependencies.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin graspd \
      --config profile.release.debug=false --config profile.release.strip=true \
 && cp target/release/graspd /graspd

# --- runtime: the binary, a config, a user --------------------------------
FROM docker.io/library/debian:bookworm-slim
LABEL org.opencontainers.image.title="graspd" \
      org.opencontainers.image.description="Grasp planning for unknown objects from one or two depth views (Lei and Wisse, IROS 2014), as a gRPC + HTTP service" \
      org.opencontainers.image.licenses="Apache-2.0"
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin graspd
COPY --from=build /graspd /usr/local/bin/graspd
COPY examples/graspd.toml /etc/graspd/graspd.toml
USER 10001:10001
EXPOSE 50051
# graspd drains on SIGTERM: readiness and health go down at once, admitted
# requests are answered, then it exits.
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["graspd", "health", "--addr", "127.0.0.1:50051", "--timeout-ms", "2000"]
ENTRYPOINT ["graspd"]
CMD ["serve", "--config", "/etc/graspd/graspd.toml", "--listen", "0.0.0.0:50051"]
