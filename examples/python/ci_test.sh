#!/usr/bin/env bash
# The Python example client against a live graspd: installs grpcio and
# grpcio-tools from PyPI into a throw-away venv, generates the stubs from
# proto/, starts `graspd serve` on a free port and runs the client, which
# must get a grasp for its synthetic bottle.
#   usage: examples/python/ci_test.sh PATH/TO/graspd
set -euo pipefail
cd "$(dirname "$0")/../.."
graspd=${1:?usage: $0 PATH/TO/graspd}
work=$(mktemp -d)
. .ci/serve.sh
cleanup() {
  stop_serve
  rm -rf "$work"
}
trap cleanup EXIT

python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check -r examples/python/requirements.txt
mkdir "$work/gen"
"$work/venv/bin/python" -m grpc_tools.protoc -I proto \
  --python_out="$work/gen" --grpc_python_out="$work/gen" proto/grasp/v1/planner.proto

start_serve "$graspd" "$work"

PYTHONPATH="$work/gen" "$work/venv/bin/python" examples/python/graspd_client.py \
  --addr "http://$addr/" --expect grasp
