#!/usr/bin/env python3
"""MoorDyn references for the tether's lumped-mass line (tests/tether_moordyn.rs).

MoorDyn (Hall & Goupee 2015, NREL's mooring model in OpenFAST; `pip install moordyn`, the
Python wheel of MoorDyn v2) runs the same line as the test: a 10 mm, armoured (negatively
buoyant) tether of 0.5 kg/m (4.1 N/m in sea water), EA = 10 kN, internal damping BA = 50 N·s,
C_dn = 1.2, C_dt = 0.008 (MoorDyn's CdAx, on π·d), C_an = 1, C_at = 0, 20 segments, its top
end 20 m from its anchor and 5 m down, over a flat seabed 20 m down (k_bot = 3 MPa/m,
c_bot = 10 kPa·s/m, no friction), in three runs:

- `top_sinusoid`: 24 m of it, anchored 15 m down (clear of the seabed), its top end moved
  through a sinusoid of 6 s — 1 m toward the anchor and back, 0.5 m down and back, 1 m across
  — in still water; taut all along all the time (the CSV's `slack_segments` is 0 in every
  row), where MoorDyn's rules and ours agree;
- `settling_current`: 30 m, anchored on the seabed, both ends fixed, released at t = 0 from
  its shape at rest in still water into a uniform 0.5 m/s current at right angles to it (a
  third of it on the seabed; taut all the time);
- `slack_sinusoid`: 30 m, its top end swung 3 m toward the anchor and back, 1 m down, 2 m
  across in 6 s, from MoorDyn's catenary at rest: segments go slack, where MoorDyn's internal
  damping pushes and ours does not; the test replays it with the line under MoorDyn's rule
  (`SlackRule::MoorDyn`).

`top_sinusoid` and `settling_current` start at rest as MoorDyn's dynamic relaxation leaves the
line (`Init`; its node velocities, a few µm/s, are in the JSON), `slack_sinusoid` from its
catenary (`Init_NoIC`). MoorDyn integrates with RK4 at dtM = 0.1 ms; the top end's motion is
handed to it every 5 ms (position and velocity, which it extrapolates linearly over the 5 ms,
as it does for any coupled point: the test moves our top end the same way).

Written: tests/reference/moordyn_tether_<case>.csv, every 0.05 s: t, the top end's place,
the signed tension of the segment at each end ((T + T_d)·q, MoorDyn's GetLineNodeTen at nodes
0 and N along the segment), how many segments are slack, and every node's place; all in the
simulator's NED frame (north = MoorDyn's x, east = −y, down = −z) with node 0 the anchor. And
tests/reference/moordyn_tether.json: the line, the cases, the initial velocities and the
MoorDyn version.

Run from the repository's root:  python3 tests/reference/tether_moordyn.py
"""

import json
import math
import os
import tempfile
from importlib.metadata import version

import moordyn

OUT = os.path.dirname(os.path.abspath(__file__))

LINE = {
    "segments": 20,
    "diameter_m": 0.01,
    "mass_per_m_kg": 0.5,
    "ea_n": 1.0e4,
    "internal_damping_n_s": 50.0,
    "cd_normal": 1.2,
    "cd_tangential": 0.008,
    "ca_normal": 1.0,
    "ca_tangential": 0.0,
    "seabed_stiffness_pa_m": 3.0e6,
    "seabed_damping_pa_s_m": 1.0e4,
}
WATER = {"density_kg_m3": 1025.0, "gravity_m_s2": 9.80665, "depth_m": 20.0}
TOP = (20.0, 0.0, -5.0)
DT_M = 1.0e-4
COUPLING_DT = 0.005
ROW_DT = 0.05
CURRENT = (0.0, 0.5, 0.0)

# The top end's excursion (m, MoorDyn's frame: x toward the top from the anchor, z up).
CASES = {
    "top_sinusoid": {
        "length_m": 24.0,
        "anchor": (0.0, 0.0, -15.0),
        "duration_s": 30.0,
        "current": None,
        "period_s": 6.0,
        "swing": (-1.0, 1.0, -0.5),
        "relaxed": True,
        "slack_rule": "never_push",
    },
    "settling_current": {
        "length_m": 30.0,
        "anchor": (0.0, 0.0, -20.0),
        "duration_s": 40.0,
        "current": CURRENT,
        "relaxed": True,
        "slack_rule": "never_push",
    },
    "slack_sinusoid": {
        "length_m": 30.0,
        "anchor": (0.0, 0.0, -20.0),
        "duration_s": 30.0,
        "current": None,
        "period_s": 6.0,
        "swing": (-3.0, 2.0, -1.0),
        "relaxed": False,
        "slack_rule": "moordyn",
    },
}


def top_motion(case, t):
    """The top end at t: x and z as A·(1 − cos ωt) (at rest at t = 0, so that nothing starts
    with a jump), y as A·sin ωt·(1 − cos ωt)/2; and its velocity."""
    if case["current"] is not None:
        return TOP, (0.0, 0.0, 0.0)
    w = 2.0 * math.pi / case["period_s"]
    c, s = math.cos(w * t), math.sin(w * t)
    ax, ay, az = case["swing"]
    pos = (
        TOP[0] + ax * (1.0 - c),
        TOP[1] + ay * s * (1.0 - c) / 2.0,
        TOP[2] + az * (1.0 - c),
    )
    vel = (
        ax * w * s,
        ay * w * (c * (1.0 - c) + s * s) / 2.0,
        az * w * s,
    )
    return pos, vel


def input_file(path, coupled, current, length, anchor):
    p = LINE
    top_type = "Coupled" if coupled else "Fixed"
    text = f"""--------------------- MoorDyn Input File ------------------------------------
marine-sitl tether reference (tests/reference/tether_moordyn.py)
----------------------- LINE TYPES ------------------------------------------
TypeName   Diam    Mass/m     EA         BA/-zeta    EI         Cd     Ca     CdAx    CaAx
(name)     (m)     (kg/m)     (N)        (N-s/-)     (N-m^2)    (-)    (-)    (-)     (-)
tether     {p['diameter_m']}    {p['mass_per_m_kg']}    {p['ea_n']}    {p['internal_damping_n_s']}    0    {p['cd_normal']}    {p['ca_normal']}    {p['cd_tangential']}    {p['ca_tangential']}
---------------------- POINT PROPERTIES --------------------------------
ID    Type      X       Y       Z       Mass   Volume  CdA    Ca
(#)   (-)       (m)     (m)     (m)     (kg)   (m^3)   (m^2)  (-)
1     Fixed     {anchor[0]}     {anchor[1]}     {anchor[2]}    0      0       0      0
2     {top_type}     {TOP[0]}    {TOP[1]}     {TOP[2]}     0      0       0      0
---------------------- LINES ----------------------------------------
ID   LineType   AttachA  AttachB  UnstrLen  NumSegs  LineOutputs
(#)   (name)     (#)      (#)       (m)       (-)     (-)
1     tether     1        2         {length}      {p['segments']}      -
---------------------- OPTIONS -----------------------------------------
0             writeLog
{DT_M}        dtM
RK4           tScheme
{p['seabed_stiffness_pa_m']}         kBot
{p['seabed_damping_pa_s_m']}         cBot
{WATER['density_kg_m3']}        WtrDnsty
{WATER['gravity_m_s2']}        g
{WATER['depth_m']}            WtrDpth
{1 if current else 0}             Currents
0             WaveKin
4.0           CdScaleIC
1.0           dtIC
300.0         TmaxIC
1.0e-7        threshIC
1             disableOutput
1             disableOutTime
------------------------- need this line --------------------------------------
"""
    with open(path, "w") as f:
        f.write(text)
    if current:
        with open(os.path.join(os.path.dirname(path), "current_profile.txt"), "w") as f:
            f.write("--------------------- MoorDyn steady currents File -----------\n")
            f.write("Tabulated file with the water currents components\n")
            f.write("z (m), ux (m/s), uy (m/s), uz (m/s)\n")
            for z in (-WATER["depth_m"] - 1.0, 0.0):
                f.write(f"{z} {current[0]} {current[1]} {current[2]}\n")


def ned(p):
    return (p[0], -p[1], -p[2])


def norm(v):
    return math.sqrt(sum(c * c for c in v))


def sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def slack_segments(line, n, length):
    pos = [moordyn.GetLineNodePos(line, i) for i in range(n + 1)]
    l = length / n
    return sum(1 for i in range(n) if norm(sub(pos[i + 1], pos[i])) <= l)


def signed_tension(line, n, end):
    """(T + T_d)·q of the segment at this end: positive when it pulls."""
    i, j = (0, 1) if end == 0 else (n - 1, n)
    q = sub(moordyn.GetLineNodePos(line, j), moordyn.GetLineNodePos(line, i))
    t = moordyn.GetLineNodeTen(line, 0 if end == 0 else n)
    return sum(a * b for a, b in zip(t, q)) / norm(q)


def run(name, case):
    coupled = case["current"] is None
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "tether.txt")
        input_file(path, coupled, case["current"], case["length_m"], case["anchor"])
        system = moordyn.Create(path)
        init = moordyn.Init if case["relaxed"] else moordyn.Init_NoIC
        x, v = top_motion(case, 0.0)
        init(system, list(x) if coupled else [], list(v) if coupled else [])
        line = moordyn.GetLine(system, 1)
        n = moordyn.GetLineN(line)
        case["initial_velocity_ned_m_s"] = [
            ned(moordyn.GetLineNodeVel(line, i)) for i in range(n + 1)
        ]
        rows = []
        steps = round(case["duration_s"] / COUPLING_DT)
        every = round(ROW_DT / COUPLING_DT)
        for k in range(steps + 1):
            t = k * COUPLING_DT
            top = top_motion(case, t)[0]
            if k % every == 0:
                # MoorDyn's tensions come from its last evaluation: none before the first.
                ten = [signed_tension(line, n, e) if k else 0.0 for e in (0, 1)]
                nodes = [ned(moordyn.GetLineNodePos(line, i)) for i in range(n + 1)]
                slack = slack_segments(line, n, case["length_m"])
                rows.append([t, *ned(top), *ten, slack, *[c for p in nodes for c in p]])
            if k == steps:
                break
            x, v = top_motion(case, t)
            if coupled:
                moordyn.Step(system, list(x), list(v), t, COUPLING_DT)
            else:
                moordyn.Step(system, [], [], t, COUPLING_DT)
        moordyn.Close(system)
    header = ["t", "top_n", "top_e", "top_d", "tension_anchor", "tension_top", "slack_segments"]
    header += [f"n{i}_{c}" for i in range(n + 1) for c in ("n", "e", "d")]
    out = os.path.join(OUT, f"moordyn_tether_{name}.csv")
    with open(out, "w") as f:
        f.write(f"# MoorDyn {version('moordyn')}: {name}; see tether_moordyn.py and moordyn_tether.json\n")
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(f"{x:.6f}" for x in r) + "\n")
    print(f"{out}: {len(rows)} rows, slack segments in {sum(1 for r in rows if r[6] > 0)} of them")


def main():
    for name, case in CASES.items():
        run(name, case)
        case["anchor_ned_m"] = ned(case.pop("anchor"))
        if "swing" in case:
            case["swing_ned_m"] = ned(case.pop("swing"))
    meta = {
        "made_by": "tests/reference/tether_moordyn.py",
        "moordyn": version("moordyn"),
        "line": LINE,
        "water": WATER,
        "top_ned_m": ned(TOP),
        "top_motion": "north, down: A(1 - cos wt); east: A sin wt (1 - cos wt)/2, A = swing",
        "current_ned_m_s": ned(CURRENT),
        "dt_moordyn_s": DT_M,
        "coupling_dt_s": COUPLING_DT,
        "row_dt_s": ROW_DT,
        "cases": CASES,
    }
    with open(os.path.join(OUT, "moordyn_tether.json"), "w") as f:
        json.dump(meta, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
