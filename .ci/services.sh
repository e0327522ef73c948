# Services the test suite talks to, started and stopped in one place.
# Source this file, then `services_up` (starts all) and `services_down` (stops what we
# started, by PID). Later features add a start_* function and a line in services_up.
# Recipes: ../shared/PLATFORM.md.

LIVEDANCE_SERVICE_PIDS=()
export LIVEDANCE_JACK_SERVER="${LIVEDANCE_JACK_SERVER:-livedance_ci}"
export LIVEDANCE_XDISPLAY="${LIVEDANCE_XDISPLAY:-:42}"

start_jack() {
  # A JACK server with the dummy driver: a real, clocked audio device and MIDI bus.
  command -v jackd >/dev/null || { echo "services: jackd not installed" >&2; return 1; }
  export JACK_DEFAULT_SERVER="$LIVEDANCE_JACK_SERVER"
  # JACK keeps a registry of servers in /dev/shm with a handful of slots; servers that
  # were killed leave theirs taken ("Too many servers already active"). With no jackd
  # running, all of that state is stale.
  if ! pidof jackd >/dev/null 2>&1; then
    rm -rf /dev/shm/jack-* /dev/shm/jack_* 2>/dev/null || true
  fi
  jackd -n "$LIVEDANCE_JACK_SERVER" --no-realtime -d dummy -r 48000 -p 256 \
    >"${TMPDIR:-/tmp}/livedance-jackd.log" 2>&1 &
  LIVEDANCE_SERVICE_PIDS+=($!)
  if ! jack_wait -w -t 10 >/dev/null 2>&1; then
    echo "services: jackd did not come up; log:" >&2
    cat "${TMPDIR:-/tmp}/livedance-jackd.log" >&2
    return 1
  fi
  echo "services: jackd '$LIVEDANCE_JACK_SERVER' up (pid ${LIVEDANCE_SERVICE_PIDS[-1]})"
}

start_xvfb() {
  # A real X server for window tests; offscreen GL uses EGL and needs no display.
  command -v Xvfb >/dev/null || { echo "services: Xvfb not installed" >&2; return 1; }
  Xvfb "$LIVEDANCE_XDISPLAY" -screen 0 1920x1080x24 -nolisten tcp \
    >"${TMPDIR:-/tmp}/livedance-xvfb.log" 2>&1 &
  LIVEDANCE_SERVICE_PIDS+=($!)
  for _ in $(seq 1 50); do
    DISPLAY="$LIVEDANCE_XDISPLAY" xdpyinfo >/dev/null 2>&1 && {
      echo "services: Xvfb $LIVEDANCE_XDISPLAY up (pid ${LIVEDANCE_SERVICE_PIDS[-1]})"
      return 0
    }
    sleep 0.2
  done
  echo "services: Xvfb did not come up" >&2
  return 1
}

services_up() {
  start_jack && start_xvfb
}

services_down() {
  local pid
  for pid in "${LIVEDANCE_SERVICE_PIDS[@]}"; do
    kill "$pid" 2>/dev/null || true
  done
  for pid in "${LIVEDANCE_SERVICE_PIDS[@]}"; do
    wait "$pid" 2>/dev/null || true
  done
  LIVEDANCE_SERVICE_PIDS=()
}
