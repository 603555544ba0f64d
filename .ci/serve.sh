# Sourced by the CI scripts that need a live graspd: `start_serve GRASPD
# WORK [ARGS...]` runs `graspd serve ARGS` on a free port of 127.0.0.1 (one worker, or
# $GRASPD_WORKERS; 0 = one per core) with
# its stdout in WORK/serve.out and its log in WORK/serve.err, waits for the
# address it prints, and sets $server (the pid) and $addr. `stop_serve`
# ends it. Sourcing also makes $work, a fresh temporary directory, and an
# EXIT trap that stops the server and removes $work.
server=""
addr=""
work=$(mktemp -d)
start_serve() {
  local graspd=$1 work=$2
  shift 2
  # Made here, not by the background job's redirection, which may not have
  # run yet when the loop below first reads the file (seen on a busy host).
  : > "$work/serve.out"
  ${GRASPD_SERVE_PREFIX:-} "$graspd" serve --listen 127.0.0.1:0 --workers "${GRASPD_WORKERS:-1}" "$@" > "$work/serve.out" 2> "$work/serve.err" &
  server=$!
  for _ in $(seq 200); do
    addr=$(sed -n 's/^graspd listening on //p' "$work/serve.out")
    [ -n "$addr" ] && return 0
    kill -0 "$server" 2>/dev/null || { cat "$work/serve.err" >&2; return 1; }
    sleep 0.05
  done
  echo "graspd serve printed no address" >&2
  return 1
}
stop_serve() {
  if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
  server=""
}
serve_cleanup() {
  stop_serve
  rm -rf "$work"
}
trap serve_cleanup EXIT
