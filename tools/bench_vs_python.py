#!/usr/bin/env python3
"""Times `marine-sitl simulate` against Fossen's Python Vehicle Simulator (PVS), side by side.

The same two runs as the reference trajectories in tests/reference/ (see its README):
  otter     both propellers at 100 rad/s, 100 s   (pvs_otter_n100_100.csv)
  remus100  rudder and stern plane 0, 1525 rpm, 100 s (pvs_remus100_straight_1525rpm.csv)

Python: the loop those CSVs were made with, a pre-allocated copy of PVS's simulate() (N steps
of h = 20 ms: vehicle.dynamics, then gnc.attitudeEuler, each step's row stored), timed inside
Python around the loop alone: no interpreter start-up, no numpy import, no vehicle set-up.
PVS's stock simulate() (np.vstack every step) is timed too, for reference.

marine-sitl: the whole process, `simulate` of the same vehicle and commands for 100 s with a CSV
row every 20 ms (as Python stores every step), start-up, vehicle loading and output included;
and, from its summary line, its step loop alone.

The ratio is Python's loop over marine-sitl's whole process: the conservative one. The two run
in rounds, one Python loop then one marine-sitl process, --repeat rounds. Each time is the best
of its runs (a shared machine is noisy; the best is the least disturbed), in wall time and in
CPU time (user + system: Python's loop by time.process_time, the process by its rusage), which a
machine busy with other work disturbs much less; and each round's own ratio is shown, as a
range and its median.
Not used by `cargo test`. Needs numpy (and PVS: --pvs or $PVS_DIR, its checkout; its `src/`
goes on sys.path, or install it with `pip install -e DIR`, e.g. into a venv).

  python3 tools/bench_vs_python.py [--pvs DIR] [--repeat 7] [--no-build]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
H = 0.02  # s, the reference's step
DURATION = 100.0  # s
N = int(round(DURATION / H))


def import_pvs(pvs_dir):
    if pvs_dir:
        sys.path.insert(0, str(Path(pvs_dir) / "src"))
    try:
        import numpy as np  # noqa: F401
        from python_vehicle_simulator.lib.gnc import attitudeEuler  # noqa: F401
        from python_vehicle_simulator.vehicles.otter import otter  # noqa: F401
        from python_vehicle_simulator.vehicles.remus100 import remus100  # noqa: F401
    except ImportError as e:
        sys.exit(
            f"bench_vs_python: cannot import the Python Vehicle Simulator ({e}); give its "
            "checkout with --pvs DIR or $PVS_DIR, or `python3 -m venv /work/venv-pvs && "
            "/work/venv-pvs/bin/pip install -e DIR` and run this script with that python"
        )


def pvs_loop(make_vehicle, u_control):
    """The reference CSVs' loop: pre-allocated simulate(). Returns (seconds, last row)."""
    import numpy as np
    from python_vehicle_simulator.lib.gnc import attitudeEuler

    vehicle = make_vehicle()
    u_control = np.array(u_control, float)
    eta = np.zeros(6)
    nu = np.array(vehicle.nu, float)
    u_actual = np.array(vehicle.u_actual, float)
    data = np.empty((N + 1, 12 + 2 * vehicle.dimU))
    start, cpu = time.perf_counter(), time.process_time()
    for i in range(N + 1):
        data[i, 0:6] = eta
        data[i, 6:12] = nu
        data[i, 12 : 12 + vehicle.dimU] = u_control
        data[i, 12 + vehicle.dimU :] = u_actual
        [nu, u_actual] = vehicle.dynamics(eta, nu, u_actual, u_control, H)
        eta = attitudeEuler(eta, nu, H)
    return time.perf_counter() - start, time.process_time() - cpu, data[N]


def pvs_stock(make_vehicle):
    """PVS's own simulate() (its step inputs, np.vstack per step)."""
    from python_vehicle_simulator.lib.mainLoop import simulate

    vehicle = make_vehicle()
    start = time.perf_counter()
    simulate(N, H, vehicle)
    return time.perf_counter() - start


def reference_row(name, t):
    """The reference CSV's row at time t, as a dict."""
    path = REPO / "tests" / "reference" / name
    header = None
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            continue
        if header is None:
            header = line.split(",")
            continue
        row = dict(zip(header, map(float, line.split(","))))
        if abs(row["t"] - t) < 1e-9:
            return row
    raise SystemExit(f"bench_vs_python: no row at t = {t} in {path}")


def shaft_speed_max(vehicle_file, actuator):
    """shaft_speed_max of an actuator in a vehicle file (the command 1 means that)."""
    text = (REPO / vehicle_file).read_text()
    block = text.split(f'name = "{actuator}"', 1)[1]
    return float(re.search(r"shaft_speed_max\s*=\s*([0-9.eE+-]+)", block).group(1))


def marine_sitl(binary, args, out_csv):
    """Wall and CPU time of one whole `simulate` process, its summary's loop steps/s, its steps
    and step (µs), and its stderr."""
    env = dict(os.environ, MARINE_SITL_SUMMARY="1")
    cmd = [str(binary), "simulate", *args, "--duration", str(DURATION), "--every", str(H)]
    cmd += ["--out", str(out_csv)]
    start = time.perf_counter()
    p = subprocess.Popen(
        cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    stdout, stderr = p.communicate()
    took = time.perf_counter() - start
    # The child's own CPU time (communicate() reaped it; its rusage went to RUSAGE_CHILDREN).
    if p.returncode != 0:
        raise SystemExit(f"bench_vs_python: {' '.join(cmd)} failed:\n{stderr}")
    speed = re.search(r"speed\s+(\d+) steps/s", stdout)
    steps = re.search(r"in (\d+) steps of (\d+) µs", stdout)
    return took, float(speed.group(1)), int(steps.group(1)), int(steps.group(2)), stderr.strip()


def children_cpu():
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pvs", default=os.environ.get("PVS_DIR"), help="PVS checkout (has src/)")
    ap.add_argument("--binary", default=str(REPO / "target" / "release" / "marine-sitl"))
    ap.add_argument("--repeat", type=int, default=7, help="runs of each; the best counts")
    ap.add_argument("--no-build", action="store_true", help="skip `cargo build --release`")
    a = ap.parse_args()
    if not a.no_build:
        subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=REPO, check=True)
    import_pvs(a.pvs)
    from python_vehicle_simulator.vehicles.otter import otter
    from python_vehicle_simulator.vehicles.remus100 import remus100
    import numpy as np
    import platform

    n_otter = shaft_speed_max("params/vehicles/otter.toml", "port")
    cases = [
        (
            "otter",
            otter,
            [100.0, 100.0],
            "pvs_otter_n100_100.csv",
            ["params/vehicles/otter.toml", "--set", f"port={100.0 / n_otter!r}",
             "--set", f"starboard={100.0 / n_otter!r}"],
        ),
        (
            "remus100",
            remus100,
            [0.0, 0.0, 1525.0],
            "pvs_remus100_straight_1525rpm.csv",
            # At depth, as the fidelity tests run it (the reference has no free surface).
            ["params/vehicles/remus100.toml", "--start", "0,0,40", "--set", "propeller=1"],
        ),
    ]
    print(
        f"python {platform.python_version()}, numpy {np.__version__}; {os.cpu_count()} cores; "
        f"best of {a.repeat}; {DURATION:.0f} s simulated, Python at h = {H * 1e3:.0f} ms "
        f"({N} steps)"
    )
    print(
        f"{'vehicle':9} {'python loop':>12} {'python stock':>13} {'marine-sitl':>12} "
        f"{'(its loop)':>11} {'steps':>11} {'ratio':>8} {'loop ratio':>11}"
    )
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, make, u, ref, args in cases:
            # Rounds of one Python loop then one marine-sitl process, back to back, so that
            # both sides of a round meet the same machine (its speed swings ×2 within a
            # minute on a shared VM: all of one side, then all of the other, measured that).
            py, runs, cpus = [], [], []
            for _ in range(a.repeat):
                py.append(pvs_loop(make, u))
                before = children_cpu()
                runs.append(marine_sitl(a.binary, args, Path(tmp) / f"{name}.csv"))
                cpus.append(children_cpu() - before)
            py_loop = min(t for t, _, _ in py)
            py_cpu = min(c for _, c, _ in py)
            last = py[0][2]
            # The same scenario as the reference: its u at 100 s, reproduced.
            u_ref = reference_row(ref, DURATION)["u"]
            if abs(last[6] - u_ref) > 1e-9 * max(1.0, abs(u_ref)):
                print(f"  warning: Python's u(100 s) {last[6]} is not the reference's {u_ref}")
            py_stock = min(pvs_stock(make) for _ in range(max(1, a.repeat // 3)))
            rounds = sorted(p[0] / r[0] for p, r in zip(py, runs))
            rounds_cpu = sorted(p[1] / c for p, c in zip(py, cpus))
            ours = min(r[0] for r in runs)
            ours_cpu = min(cpus)
            loop_speed = max(r[1] for r in runs)
            steps, dt_us = runs[0][2], runs[0][3]
            ours_loop = steps / loop_speed
            ratio, loop_ratio = py_loop / ours, py_loop / ours_loop
            cpu_ratio = py_cpu / ours_cpu
            median, median_cpu = rounds[len(rounds) // 2], rounds_cpu[len(rounds_cpu) // 2]
            ratios.append((name, ratio, cpu_ratio, median, median_cpu))
            print(
                f"{name:9} {py_loop * 1e3:9.1f} ms {py_stock * 1e3:10.1f} ms "
                f"{ours * 1e3:9.2f} ms {ours_loop * 1e3:8.2f} ms {steps:5} × {dt_us / 1e3:g} ms"
                f" {ratio:7.0f}× {loop_ratio:10.0f}×"
            )
            print(
                f"  CPU time: Python's loop {py_cpu * 1e3:.1f} ms, marine-sitl's process "
                f"{ours_cpu * 1e3:.2f} ms: {cpu_ratio:.0f}×"
            )
            print(
                f"  round by round (Python's run over the marine-sitl run after it): "
                f"{rounds[0]:.0f}–{rounds[-1]:.0f}×, median {median:.0f}× "
                f"(CPU {rounds_cpu[0]:.0f}–{rounds_cpu[-1]:.0f}×, median {median_cpu:.0f}×)"
            )
            print(f"  marine-sitl: {runs[0][4]}")
    print(
        "ratio: Python's loop / marine-sitl's whole process (start-up, loading, CSV included); "
        "loop ratio: loop against loop"
    )
    for label, k in (("wall", 1), ("CPU", 2), ("median round's wall", 3), ("median round's CPU", 4)):
        worst = min(r[k] for r in ratios)
        verdict = "meets" if worst >= 100 else "BELOW"
        print(f"slowest {label}-time ratio {worst:.0f}× ({verdict} the 100× target)")


if __name__ == "__main__":
    main()
