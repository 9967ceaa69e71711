#!/usr/bin/env bash
# The interop matrix: every vehicle file against every real autopilot frame it names, and the
# table of what came out (vehicle × autopilot × check, PASS/FAIL, figures).
#
#   ARDUPILOT_DIR=~/ardupilot PX4_BUILD_DIR=~/PX4-Autopilot/build/px4_sitl_default tools/interop.sh [FILTER]
#
# ARDUPILOT_DIR: an ArduPilot tree with build/sitl/bin/{ardusub,ardurover} (README, "ArduPilot");
# PX4_BUILD_DIR: a PX4 build with bin/px4 (README, "PX4"). Either may be left out: its cases
# are then skipped. FILTER selects cases by test name (e.g. `px4_`, `rover_`, `ardusub`).
# Cases run one at a time (each is an autopilot, marine-sitl and a pilot); about 20 minutes.
set -uo pipefail
cd "$(dirname "$0")/.."
log=$(mktemp)
# libtest may print "test NAME ... " in front of a case's first line: take rows from anywhere.
cargo test --release --test interop -- --nocapture --test-threads=1 ${1:-} 2>&1 | tee "$log" | grep -oE '(INTEROP\|.*|test result.*|skipped.*)'
echo
printf '%-24s %-34s %-30s %-5s %s\n' vehicle autopilot check pass figures
grep -o 'INTEROP|.*' "$log" | while IFS='|' read -r _ vehicle frame check pass figures; do
  printf '%-24s %-34s %-30s %-5s %s\n' "$vehicle" "$frame" "$check" "$pass" "$figures"
done
failed=$(grep -o 'INTEROP|.*' "$log" | grep -c '|FAIL|')
rm -f "$log"
[ "$failed" -eq 0 ]
