#!/usr/bin/env bash
# SDU's ur_rtde (PyPI `ur-rtde`, in a throw-away venv) against
# `graspd ur-sim`: it reads the simulated arm's joints, its default recipe
# and the dashboard; then it watches the arm move while `graspd ur5
# --robot-host ... --execute` grasps (views: the krylon cloud), and the
# joints it last saw must be the simulator's own.
#   usage: examples/ur-rtde/ci_test.sh PATH/TO/graspd
set -euo pipefail
cd "$(dirname "$0")/../.."
graspd=${1:?usage: $0 PATH/TO/graspd}
data=${GRASPD_DATA:-../shared/data}
work=$(mktemp -d)
sim=""
cleanup() {
  if [ -n "$sim" ]; then kill "$sim" 2>/dev/null || true; wait "$sim" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check -r examples/ur-rtde/requirements.txt
py="$work/venv/bin/python"

# ur_rtde dials the real ports (30004, 29999): give the simulator a
# loopback address of its own, trying another if those ports are taken.
home="0,-1.9,1.9,-1.57,-1.57,0"
for _ in $(seq 20); do
  host="127.0.$((RANDOM % 200 + 20)).$((RANDOM % 200 + 20))"
  "$graspd" ur-sim --host "$host" --joints "$home" > "$work/sim.out" 2> "$work/sim.err" &
  sim=$!
  for _ in $(seq 100); do
    grep -q '^Ctrl-C' "$work/sim.out" && break
    kill -0 "$sim" 2>/dev/null || break
    sleep 0.05
  done
  grep -q '^Ctrl-C' "$work/sim.out" && break
  wait "$sim" 2>/dev/null || true
  sim=""
done
[ -n "$sim" ] || { cat "$work/sim.err" >&2; echo "ur-sim did not start" >&2; exit 1; }
cat "$work/sim.out"

"$py" examples/ur-rtde/check_sim.py read "$host" "$home"

"$py" examples/ur-rtde/check_sim.py watch "$host" 60 > "$work/watch.out" &
watcher=$!
sleep 0.5
"$graspd" ur5 --robot-host "$host" --execute \
  --capture-cmd "cp '$data/clouds/krylon.pcd' \"\$GRASPD_CAPTURE\"" > "$work/ur5.out"
grep -q "done: grasped and lifted" "$work/ur5.out" || { cat "$work/ur5.out" >&2; exit 1; }
wait "$watcher"
cat "$work/watch.out"

kill -TERM "$sim"
wait "$sim"
sim=""
cat "$work/sim.out"
seen=$(sed -n 's/^final //p' "$work/watch.out")
# ur-sim prints its joints at the end as [+a, +b, ...] to 3 decimals.
ours=$(sed -n 's/^stopped: .* joints \[\(.*\)\]/\1/p' "$work/sim.out" | tr -d ' +')
"$py" - "$seen" "$ours" <<'PY'
import sys
seen = [float(v) for v in sys.argv[1].split(",")]
ours = [float(v) for v in sys.argv[2].split(",")]
if len(seen) != 6 or any(abs(a - b) > 6e-4 for a, b in zip(seen, ours)):
    sys.exit(f"ur_rtde saw {seen}, the simulator ended at {ours}")
print("ur_rtde's last joints are the simulator's:", ours)
PY
echo "ur-rtde: all checks passed"
