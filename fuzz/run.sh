#!/usr/bin/env bash
# Coverage-guided fuzzing of every input surface (cargo-fuzz, libFuzzer).
#   bash fuzz/run.sh SECONDS [TARGET...]   each target SECONDS on its corpus
# Installs cargo-fuzz if missing; runs on the stable toolchain with
# RUSTC_BOOTSTRAP=1 (docs/testing.md). The corpora live in fuzz/corpus/
# (not committed): seeded each run from ../shared/data (never copied into
# the repository) and the repository's own inputs, then grown by the runs.
# Memory blow-ups (-rss_limit_mb) and hangs (-timeout) count as findings;
# a finding stops the run, leaves its input in fuzz/artifacts/TARGET/, and
# fails this script.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:?usage: run.sh SECONDS [TARGET...]}
shift
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(pcd pcd_lzf ply plan_request plan_request_json rtde config urdf)
data=${GRASPD_DATA:-../../shared/data}
export RUSTC_BOOTSTRAP=1
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked --version 0.13.2

# Real plan requests, every encoding and codec, posed both ways
# (examples/fuzz_seeds.rs): into corpus/plan_request and corpus/plan_request_json.
real_requests() { (cd .. && cargo run --quiet --locked --example fuzz_seeds -- fuzz/corpus >/dev/null); }

seed() { # TARGET: the seed inputs
    local c=corpus/$1
    mkdir -p "$c"
    case $1 in
    pcd) cp -f "$data"/clouds/milk.pcd "$data"/clouds/krylon.pcd "$c"/ 2>/dev/null || true
         printf 'VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n0 0 1\n0.1 0 1\n' > "$c"/ascii.pcd ;;
    pcd_lzf) printf '\x0c\x00\x00\x00\x00\x03\x00\x00\x0b\x00\x00\x80\x3f\x00\x00\x00\x00\x00\x00\x80\x3f' > "$c"/short ;;
    ply) printf 'ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 1\n0.1 0 1\n' > "$c"/ascii.ply ;;
    plan_request) printf '\x0a\x03ur5' > "$c"/robot
         real_requests ;;
    plan_request_json) printf '{"robot_id":"ur5","world_from_sensor":{"position":{"x":0,"y":0,"z":1},"orientation":{"x":0,"y":0,"z":0,"w":1}},"point_cloud":{"height":1,"width":1,"point_step":12,"row_step":12,"fields":[{"name":"x","offset":0,"datatype":7,"count":1},{"name":"y","offset":4,"datatype":7,"count":1},{"name":"z","offset":8,"datatype":7,"count":1}],"data":"AAAAAAAAAAAAAIA/"}}' > "$c"/cloud.json
         real_requests ;;
    rtde) printf '\x00\x24\x55\x01\x3f\xf0\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00' > "$c"/data
          printf '\x00\x23\x4f\x01DOUBLE,VECTOR6D,VECTOR6D,UINT32' > "$c"/setup ;;
    config) cp -f ../examples/graspd.toml "$c"/ ;;
    urdf) cp -f ../src/robot/ur5.urdf "$c"/ ;;
    esac
}

cargo fuzz build -O
for t in "${targets[@]}"; do
    seed "$t"
    echo "== $t (${secs} s)"
    cargo fuzz run -O "$t" "corpus/$t" -- \
        -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -max_len=262144 \
        -print_final_stats=1 2>&1 | grep -E "^(stat::number_of_executed_units|stat::peak_rss_mb)|DONE|ERROR|SUMMARY|Test unit written" || true
    if [ -n "$(ls -A "artifacts/$t" 2>/dev/null)" ]; then
        echo "fuzz/$t: finding(s) in fuzz/artifacts/$t" >&2
        exit 1
    fi
done
