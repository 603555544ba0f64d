# A stand-in for docker.io/library/rust:1.95-bookworm on machines that reach
# no container registry: Debian bookworm plus this machine's own Rust
# toolchain (passed as the build context `rusttc`). Used by test.sh only.
FROM localhost/debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends gcc libc6-dev ca-certificates pkg-config \
 && rm -rf /var/lib/apt/lists/*
COPY --from=rusttc bin /usr/local/rust/bin
COPY --from=rusttc lib /usr/local/rust/lib
COPY --from=rusttc libexec /usr/local/rust/libexec
ENV PATH=/usr/local/rust/bin:/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    CARGO_HOME=/usr/local/cargo
