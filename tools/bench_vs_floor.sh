#!/usr/bin/env bash
# Times marine-sitl against this machine's floors (tools/floors, measured in the same run:
# these machines are shared and noisy, so compare ratios, not absolute times).
#   floor6dof       a hand-written 6-DOF RK4 step with 8 thrusters (lower bound of a step)
#   udp_echo+probe  the loopback lockstep round trip with an instant answer
set -euo pipefail
cd "$(dirname "$0")/.."
tools=tools/floors
out=$(mktemp -d)
cargo build --release --quiet
cc -O2 -march=native "$tools/floor6dof.c" -lm -o "$out/floor6dof"
cc -O2 "$tools/udp_echo.c" -o "$out/udp_echo"
cc -O2 "$tools/lockstep_probe.c" -o "$out/lockstep_probe"

echo "== physics step"
"$out/floor6dof"
./target/release/marine-sitl bench --frames 0 params/vehicles/bluerov2_heavy.toml params/vehicles/otter.toml params/vehicles/remus100.toml

echo "== ArduPilot JSON lockstep round trip over loopback"
port=$((20000 + RANDOM % 20000))
"$out/udp_echo" "$port" & echo_pid=$!
sleep 0.3
printf 'floor (udp_echo):  '; "$out/lockstep_probe" "$port" 20000
kill "$echo_pid"
port=$((port + 1))
./target/release/marine-sitl run params/vehicles/bluerov2.toml --port "$port" --quiet --exit-after 20 & sim_pid=$!
sleep 0.5
printf 'marine-sitl:       '; "$out/lockstep_probe" "$port" 20000
kill "$sim_pid" 2>/dev/null || true
rm -rf "$out"
