#!/usr/bin/env bash
# What marine-sitl costs beside a real ArduPilot SITL running in real time (--speedup 1): the
# CPU time `marine-sitl run` uses over SECONDS of wall time (getrusage of the finished child,
# through GNU time), as a share of one core, the frame rate it served, and ArduSub's own CPU
# (from /proc) for how many such pairs a machine can carry.
#
#   ARDUPILOT_DIR=~/ardupilot [INSTANCE=7] tools/cpu_realtime.sh [SECONDS] [VEHICLE]
# Several at once (one per instance) tell how many pairs a machine carries in real time.
set -euo pipefail
cd "$(dirname "$0")/.."
: "${ARDUPILOT_DIR:?set ARDUPILOT_DIR to an ArduPilot tree with build/sitl/bin/ardusub}"
seconds=${1:-60}
vehicle=${2:-params/vehicles/bluerov2.toml}
instance=${INSTANCE:-7}
cargo build --release --quiet
scratch=$(mktemp -d)
ap_pid=
trap 'if [ -n "$ap_pid" ]; then kill -9 "$ap_pid" 2>/dev/null; wait "$ap_pid" 2>/dev/null; fi; rm -rf "$scratch"' EXIT
(cd "$scratch" && exec "$ARDUPILOT_DIR/build/sitl/bin/ardusub" -w --model JSON:127.0.0.1 --speedup 1 \
    -I "$instance" --defaults "$ARDUPILOT_DIR/Tools/autotest/default_params/sub.parm" \
    --serial0 tcp:0 >"$scratch/ardusub.log" 2>&1) &
ap_pid=$!
/usr/bin/time -f "%U %S %e" -o "$scratch/time" ./target/release/marine-sitl run "$vehicle" \
    --instance "$instance" --exit-after "$seconds" >"$scratch/run.log" 2>&1 || true
# ArduSub's own CPU time so far (utime + stime, in clock ticks), for the per-pair figure.
ap_ticks=$(awk '{print $14 + $15}' "/proc/$ap_pid/stat" 2>/dev/null || echo 0)
ap_cpu=$(python3 -c "import os; print($ap_ticks / os.sysconf('SC_CLK_TCK'))")
read -r user sys wall <"$scratch/time"
frames=$(tr '\r' '\n' <"$scratch/run.log" | grep -oE 'frames [0-9]+' | tail -1 | grep -oE '[0-9]+' || echo "?")
python3 - "$user" "$sys" "$wall" "$frames" "$ap_cpu" <<'PY'
import sys
user, sys_, wall = map(float, sys.argv[1:4]); frames = sys.argv[4]; ap_cpu = float(sys.argv[5])
cpu = user + sys_
print(f"marine-sitl: {cpu:.2f} s CPU ({user:.2f} user + {sys_:.2f} sys) in {wall:.1f} s wall "
      f"= {100 * cpu / wall:.2f} % of one core; frames served: {frames}"
      + (f" ({int(frames) / wall:.0f} /s)" if frames.isdigit() else ""))
print(f"ardusub:     {ap_cpu:.2f} s CPU since it started = {100 * ap_cpu / wall:.1f} % of one core")
PY
tr "\r" "\n" <"$scratch/run.log" | grep -E "connected|Hz" | head -3
