#!/usr/bin/env bash
# Three graspd replicas behind HAProxy on loopback, with the shipped
# deploy/haproxy/haproxy.cfg: spread and failover (deploy/haproxy/failover.py).
#   usage: deploy/haproxy/test.sh PATH/TO/graspd [RATE]
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! command -v haproxy > /dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq haproxy > /dev/null
fi
haproxy -c -f deploy/haproxy/haproxy.cfg > /dev/null 2>&1 || {
  # -c needs the variables set; check again with placeholders to show why.
  GRASPD_LB_LISTEN=127.0.0.1:1 GRASPD_LB_STATS=/tmp/x.sock GRASPD_1=127.0.0.1:2 \
    GRASPD_2=127.0.0.1:3 GRASPD_3=127.0.0.1:4 haproxy -c -f deploy/haproxy/haproxy.cfg
}
python3 deploy/haproxy/failover.py "$@"
