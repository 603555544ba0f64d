# Sourced by the CI scripts that need a live graspd: `start_serve GRASPD
# WORK` runs `graspd serve` on a free port of 127.0.0.1 (one worker) with
# its stdout in WORK/serve.out and its log in WORK/serve.err, waits for the
# address it prints, and sets $server (the pid) and $addr. `stop_serve`
# ends it; scripts call it from their EXIT trap.
server=""
addr=""
start_serve() {
  "$1" serve --listen 127.0.0.1:0 --workers 1 > "$2/serve.out" 2> "$2/serve.err" &
  server=$!
  for _ in $(seq 200); do
    addr=$(sed -n 's/^graspd listening on //p' "$2/serve.out")
    [ -n "$addr" ] && return 0
    kill -0 "$server" 2>/dev/null || { cat "$2/serve.err" >&2; return 1; }
    sleep 0.05
  done
  echo "graspd serve printed no address" >&2
  return 1
}
stop_serve() {
  if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
  server=""
}
