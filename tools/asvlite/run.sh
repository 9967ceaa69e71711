#!/usr/bin/env bash
# One ASVLite swarm-speed measurement, to set beside `marine-sitl bench --swarm` (README.md).
#   ASVLITE_DIR=<clone> tools/asvlite/run.sh N COMPONENTS SIM_SECONDS [--hs H --heading DEG --seed S --spacing M --no-thrust --verbose]
# Prints one line: vehicles=N components=C steps=S wall_s=W us_per_vehicle_step=U …
# ASVLite's step is 40 ms, fixed in its code; one thread. COMPONENTS must be one compiled in
# (odd): 3 5 7 9 11 13 15 21 31 51 75 99 101 151 201 251 261 301.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
: "${ASVLITE_DIR:?set ASVLITE_DIR to a clone of resilient-swarms/ASVLite (tools/asvlite/README.md)}"
build="${ASVLITE_BUILD:-${TMPDIR:-/tmp}/asvlite-swarm-bench}"
if [[ $# -lt 3 ]]; then
  sed -n '2,6p' "${BASH_SOURCE[0]}" >&2
  exit 2
fi
if [[ ! -x "$build/swarm_bench" ]]; then
  echo "building $build/swarm_bench …" >&2
  cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release -DASVLITE_DIR="$ASVLITE_DIR" >/dev/null
  cmake --build "$build" -j2 >/dev/null
fi
exec "$build/swarm_bench" "$@"
