#!/usr/bin/env python3
"""Plot a marine-sitl run as one PNG: the track seen from above (east across, north up, equal
axes), depth, attitude (roll, pitch, yaw in degrees), speeds (u, v, w and the yaw rate) and
the actuator commands, all against time.

    marine-sitl simulate params/vehicles/remus100.toml --duration 60 --set propeller=1 \\
        --set rudder=0.5@10:40 --out run.csv
    python3 tools/plot.py run.csv --out run.png
    python3 tools/plot.py run.csv --compare tests/reference/pvs_remus100_rudder_stern_steps.csv --relative

Input: a CSV from `marine-sitl simulate --out`, `run --log` or `tools/drive.py --out`
(columns t,x,y,z,phi,theta,psi,u,v,w,p,q,r, then one per actuator command; angles in rad,
NED metres; `#` lines are comments, as in tests/reference/), or an MCAP recording from
`marine-sitl run --record`, whose JSON topics /state {"t","x",…,"r","depth"} and
/actuators {"t","command":{NAME: value}} it reads (other topics are skipped). A column
`depth` (a pressure sensor's) is drawn beside z; every other column is a command.

A fleet (a world's run) is drawn as one chart of every vehicle's track, start marked, the
contacts where they happened, and each vehicle's depth against time: give the directory of
`marine-sitl simulate --world … --out DIR` (NAME.csv each, contacts.csv) or of `launch --world`
(NAME/truth.csv each, contacts.csv), or a world's MCAP recording (/NAME/state, /contacts):

    marine-sitl simulate --world two_boats_crossing --duration 60 --out crossing/
    python3 tools/plot.py crossing/ --out crossing.png

--compare OTHER overlays a second run dashed, e.g. a reference trajectory; its commands are
drawn only where their names match the first run's (the references' u_cmd1… are in their
own units: rad, rpm). A file with other column names is read with --map / --compare-map
NAME=COLUMN, e.g. --compare-map x=north --compare-map y=east.
"""
import argparse
import csv
import json
import math
import os
import struct
import sys
from dataclasses import dataclass, field

STATE = ["t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
# Columns beside the state that are measurements, not actuator commands.
MEASUREMENTS = {"depth"}
# The environment at the vehicle that `simulate`/`run --log` add after the commands (read,
# not drawn), and text columns (the active faults).
ENVIRONMENT = {"zeta", "current_n", "current_e", "wind_speed_rel", "wind_angle_rel"}
TEXT = {"faults"}
MCAP_MAGIC = b"\x89MCAP0\r\n"
# Colours per quantity, the same in both runs: the line style tells the runs apart.
COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:gray", "tab:olive", "tab:cyan"]


class InputError(Exception):
    """A file or argument that cannot be plotted: one line naming it, exit status 2."""


@dataclass
class Run:
    label: str
    series: dict  # name -> list of floats: "t", the STATE names, and "depth" if measured
    command_t: list = field(default_factory=list)
    commands: dict = field(default_factory=dict)  # actuator name -> values at command_t


# ---------------------------------------------------------------------------- reading


def parse_mapping(pairs, flag):
    """NAME=COLUMN pairs into {COLUMN: NAME}: which file column stands for which name."""
    mapping = {}
    for pair in pairs or []:
        name, eq, column = pair.partition("=")
        if not eq or name not in STATE + sorted(MEASUREMENTS) or not column:
            raise InputError(f"{flag} {pair}: expected NAME=COLUMN with NAME one of {','.join(STATE)},depth")
        mapping[column] = name
    return mapping


def number(cell, path, line, column):
    # An empty cell is a value not known yet (drive.py's depth before the first pressure).
    if cell.strip() == "":
        return math.nan
    try:
        return float(cell)
    except ValueError:
        raise InputError(f"{path} line {line}: column {column}: {cell.strip()!r} is not a number")


def read_csv_run(path, mapping, label, map_flag):
    try:
        with open(path, newline="") as f:
            lines = [(n, line) for n, line in enumerate(f, start=1) if line.strip() and not line.startswith("#")]
    except UnicodeDecodeError:
        raise InputError(f"{path}: neither a CSV nor an MCAP file")
    if not lines:
        raise InputError(f"{path}: empty (expected a header t,x,y,z,…)")
    header = [mapping.get(h.strip(), h.strip()) for h in next(csv.reader([lines[0][1]]))]
    missing = [name for name in STATE if name not in header]
    if missing:
        raise InputError(f"{path}: no column {', '.join(missing)} (it has {','.join(header)}; "
                         f"{map_flag} NAME=COLUMN reads another name)")
    columns = {name: [] for name in header}
    for n, line in lines[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(header):
            raise InputError(f"{path} line {n}: {len(cells)} values for {len(header)} columns")
        for name, cell in zip(header, cells):
            if name not in TEXT:
                columns[name].append(number(cell, path, n, name))
    if not columns["t"]:
        raise InputError(f"{path}: no rows after the header")
    series = {name: columns[name] for name in STATE + sorted(MEASUREMENTS) if name in columns}
    commands = {name: values for name, values in columns.items()
                if name not in series and name not in ENVIRONMENT and name not in TEXT}
    return Run(label, series, columns["t"], commands)


def read_mcap_run(path, label):
    """The JSON topics of a `marine-sitl run --record` file: /state and /actuators."""
    try:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader
    except ImportError:
        raise InputError(f"{path}: reading MCAP needs the mcap package (pip install -r tools/requirements.txt)")
    series = {name: [] for name in STATE + ["depth"]}
    command_t, commands = [], {}
    try:
        with open(path, "rb") as f:
            for _schema, channel, message in make_reader(f).iter_messages(topics=["/state", "/actuators"]):
                if channel.message_encoding != "json":
                    raise InputError(f"{path}: {channel.topic} is {channel.message_encoding}-encoded, not json")
                data = json.loads(message.data)
                if channel.topic == "/state":
                    take_state(series, data, path)
                else:
                    take_actuators(command_t, commands, data, path)
    except (McapError, OSError, EOFError, struct.error) as e:
        # A truncated or damaged file (a recording cut short) fails in the reader's seeks
        # and unpacking as much as in its own checks.
        raise InputError(f"{path}: not a readable MCAP file ({e or type(e).__name__})")
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: a message that is not JSON ({e})")
    if not series["t"]:
        raise InputError(f"{path}: no /state messages (the JSON topic marine-sitl run --record writes)")
    if not any(math.isfinite(d) for d in series["depth"]):
        del series["depth"]
    return Run(label, series, command_t, commands)


def take_state(series, data, path):
    for name in STATE:
        if not isinstance(data.get(name), (int, float)):
            raise InputError(f"{path}: a /state message without a number {name!r}: {json.dumps(data)[:120]}")
        series[name].append(float(data[name]))
    depth = data.get("depth")
    series["depth"].append(float(depth) if isinstance(depth, (int, float)) else math.nan)


def take_actuators(command_t, commands, data, path):
    command = data.get("command")
    if not isinstance(data.get("t"), (int, float)) or not isinstance(command, dict):
        raise InputError(f"{path}: an /actuators message without \"t\" and \"command\": {json.dumps(data)[:120]}")
    command_t.append(float(data["t"]))
    # An actuator first named in a later message has no value before it.
    for name in command:
        commands.setdefault(name, [math.nan] * (len(command_t) - 1))
    for name, values in commands.items():
        value = command.get(name)
        values.append(float(value) if isinstance(value, (int, float)) else math.nan)


def read_run(path, mapping, label, map_flag):
    try:
        with open(path, "rb") as f:
            magic = f.read(len(MCAP_MAGIC))
    except OSError as e:
        raise InputError(f"{path}: {e.strerror}")
    if magic == MCAP_MAGIC:
        if mapping:
            raise InputError(f"{map_flag} renames CSV columns; {path} is an MCAP recording")
        return read_mcap_run(path, label)
    return read_csv_run(path, mapping, label, map_flag)


# ---------------------------------------------------------------------------- fleets


def read_fleet_dir(path):
    """Every vehicle's trajectory in a world's output directory, and its contacts."""
    runs = []
    for entry in sorted(os.listdir(path)):
        full = os.path.join(path, entry)
        if entry.endswith(".csv") and entry != "contacts.csv":
            runs.append(read_csv_run(full, {}, entry[:-4], "--map"))
        elif os.path.isfile(os.path.join(full, "truth.csv")):
            runs.append(read_csv_run(os.path.join(full, "truth.csv"), {}, entry, "--map"))
    if not runs:
        raise InputError(f"{path}: no NAME.csv or NAME/truth.csv (a world's --out or run directory)")
    contacts = []
    contacts_file = os.path.join(path, "contacts.csv")
    if os.path.isfile(contacts_file):
        with open(contacts_file, newline="") as f:
            for row in csv.DictReader(f):
                contacts.append((float(row["t"]), row["a"], row["b"], row["event"]))
    return runs, contacts


def read_fleet_mcap(path):
    """A world's recording: /NAME/state for each vehicle, /contacts."""
    try:
        from mcap.reader import make_reader
    except ImportError:
        raise InputError(f"{path}: reading MCAP needs the mcap package (pip install -r tools/requirements.txt)")
    series, contacts = {}, []
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            topic = channel.topic
            if topic == "/contacts":
                d = json.loads(message.data)
                contacts.append((float(d["t"]), d["a"], d["b"], d["event"]))
            elif topic.endswith("/state") and topic.count("/") == 2:
                name = topic.split("/")[1]
                s = series.setdefault(name, {k: [] for k in STATE + ["depth"]})
                take_state(s, json.loads(message.data), path)
    if not series:
        raise InputError(f"{path}: no /NAME/state topics (a world's recording)")
    return [Run(name, s) for name, s in sorted(series.items())], contacts


def is_fleet_mcap(path):
    try:
        from mcap.reader import make_reader
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:
        return False
    topics = {c.topic for c in summary.channels.values()} if summary else set()
    return "/state" not in topics and any(t.endswith("/state") for t in topics)


def draw_fleet(runs, contacts, out, title):
    try:
        import matplotlib
    except ImportError:
        raise InputError("plotting needs matplotlib (pip install -r tools/requirements.txt)")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 8), layout="constrained")
    grid = fig.add_gridspec(1, 3)
    track, depth = fig.add_subplot(grid[0, 0:2]), fig.add_subplot(grid[0, 2])
    many = len(runs) > 12
    for k, run in enumerate(runs):
        s = run.series
        colour = COLOURS[k % len(COLOURS)]
        # A swarm: thin lines, no legend; a few vehicles: each named.
        track.plot(s["y"], s["x"], color=colour, linewidth=0.6 if many else 1.5,
                   label=None if many else run.label)
        track.plot(s["y"][:1], s["x"][:1], "o", color=colour, markersize=2 if many else 5)
        if not many:
            depth.plot(s["t"], s["z"], color=colour, label=run.label)
    by_name = {run.label: run for run in runs}
    met = [c for c in contacts if c[3] == "start"]
    for t, a, b, _ in met:
        run = by_name.get(a)
        if run is None or not run.series["t"]:
            continue
        ts = run.series["t"]
        i = min(range(len(ts)), key=lambda j: abs(ts[j] - t))
        track.plot(run.series["y"][i], run.series["x"][i], "x", color="black", markersize=10, markeredgewidth=2)
    track.set_xlabel("east (m)")
    track.set_ylabel("north (m)")
    track.set_aspect("equal", adjustable="datalim")
    track.grid(True, alpha=0.3)
    track.set_title(f"{len(runs)} vehicles" + (f", {len(met)} contacts (×)" if met else ""))
    if not many:
        track.legend(loc="best", fontsize="small")
        depth.legend(loc="best", fontsize="small")
    depth.set_xlabel("t (s)")
    depth.set_ylabel("z (m, down)")
    depth.invert_yaxis()
    depth.grid(True, alpha=0.3)
    depth.set_title("depth" if not many else "depth (drawn for up to 12 vehicles)")
    if title:
        fig.suptitle(title)
    try:
        fig.savefig(out, dpi=90)
    except OSError as e:
        raise InputError(f"--out {out}: {e.strerror}")
    finally:
        plt.close(fig)


# ---------------------------------------------------------------------------- preparing


def unwrapped(angles):
    """Removes 2π jumps, so a heading that turns past ±180° stays continuous."""
    out, previous = [], None
    for a in angles:
        if previous is not None and math.isfinite(a):
            a += 2.0 * math.pi * round((previous - a) / (2.0 * math.pi))
        out.append(a)
        if math.isfinite(a):
            previous = a
    return out


def make_relative(run):
    """Position from the run's own start: runs that started in different places compare."""
    for name in ("x", "y", "z"):
        first = run.series[name][0]
        run.series[name] = [v - first for v in run.series[name]]
    if "depth" in run.series:
        first = next((d for d in run.series["depth"] if math.isfinite(d)), 0.0)
        run.series["depth"] = [d - first for d in run.series["depth"]]


def degrees(values):
    return [math.degrees(v) for v in values]


# ---------------------------------------------------------------------------- drawing


# One run: plain lines. Two: the first wide and pale, the compared one thin and dashed on top
# of it, so that where they agree (a good match with a reference) both stay visible.
ALONE = {"linestyle": "-", "linewidth": 1.3, "alpha": 1.0, "marks": ("o", "x")}
LINES = [
    {"linestyle": "-", "linewidth": 2.2, "alpha": 0.6, "marks": ("o", "x")},
    {"linestyle": "--", "linewidth": 1.1, "alpha": 1.0, "marks": ("s", "+")},
]
ATTITUDE_LABELS = {"phi": "roll φ", "theta": "pitch θ", "psi": "yaw ψ"}


def draw(runs, out, title, relative):
    try:
        import matplotlib
    except ImportError:
        raise InputError("plotting needs matplotlib (pip install -r tools/requirements.txt)")
    matplotlib.use("Agg")  # no display needed: write the file only
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig = plt.figure(figsize=(13, 10), layout="constrained")
    grid = fig.add_gridspec(3, 2)
    axes = {
        "track": fig.add_subplot(grid[0:2, 0]),
        "depth": fig.add_subplot(grid[0, 1]),
        "attitude": fig.add_subplot(grid[1, 1]),
        "speeds": fig.add_subplot(grid[2, 0]),
        "commands": fig.add_subplot(grid[2, 1]),
    }
    yaw_rate = axes["speeds"].twinx()
    for k, (run, line) in enumerate(zip(runs, LINES if len(runs) > 1 else [ALONE])):
        only = None if k == 0 else list(runs[0].commands)
        draw_run(axes, yaw_rate, run, line, only, first=k == 0)
    decorate(axes, yaw_rate, " from the start" if relative else "")
    if title:
        fig.suptitle(title)
    if len(runs) > 1:
        handles = [Line2D([], [], color="black", linestyle=line["linestyle"], linewidth=line["linewidth"],
                          alpha=line["alpha"], label=run.label) for run, line in zip(runs, LINES)]
        fig.legend(handles=handles, loc="outside lower center", ncols=len(runs), frameon=False)
    try:
        fig.savefig(out, dpi=90)
    except OSError as e:
        raise InputError(f"--out {out}: {e.strerror}")
    finally:
        plt.close(fig)


def draw_run(axes, yaw_rate, run, line, only_commands, first):
    s, t = run.series, run.series["t"]
    style = {k: line[k] for k in ("linestyle", "linewidth", "alpha")}
    # Labels from the first run only: each legend names quantities, the figure's names runs.
    label = (lambda text: text) if first else (lambda text: None)
    track = axes["track"]
    track.plot(s["y"], s["x"], color="tab:blue", label=label("track"), **style)
    start_mark, end_mark = line["marks"]
    track.plot(s["y"][0], s["x"][0], start_mark, color="tab:green", label=label("start"))
    track.plot(s["y"][-1], s["x"][-1], end_mark, color="tab:red", markersize=9, label=label("end"))
    axes["depth"].plot(t, s["z"], color="tab:blue", label=label("z (down)"), **style)
    if "depth" in s:
        axes["depth"].plot(t, s["depth"], color="tab:orange", label="depth (pressure)", **style)
    for name, colour in zip(["phi", "theta", "psi"], COLOURS):
        values = unwrapped(s[name]) if name == "psi" else s[name]
        axes["attitude"].plot(t, degrees(values), color=colour, label=label(ATTITUDE_LABELS[name]), **style)
    for name, colour in zip(["u", "v", "w"], COLOURS):
        axes["speeds"].plot(t, s[name], color=colour, label=label(name), **style)
    yaw_rate.plot(t, degrees(s["r"]), color="tab:red", label=label("r (right axis)"), **style)
    for name, colour in zip(runs_command_names(run, only_commands), COLOURS * 4):
        axes["commands"].plot(run.command_t, run.commands[name], color=colour, drawstyle="steps-post",
                              label=label(name), **style)


def runs_command_names(run, only):
    """All of the first run's commands; of a compared run, only those the first run has."""
    return [n for n in run.commands if only is None or n in only]


def decorate(axes, yaw_rate, from_start):
    track = axes["track"]
    track.set_aspect("equal", adjustable="datalim")
    track.set(xlabel=f"east (m){from_start}", ylabel=f"north (m){from_start}", title="track")
    axes["depth"].set(ylabel=f"down (m){from_start}", title="depth")
    axes["depth"].invert_yaxis()  # deeper is lower on the page
    axes["attitude"].set(ylabel="deg", title="attitude")
    axes["speeds"].set(xlabel="t (s)", ylabel="m/s", title="speeds (body) and yaw rate")
    yaw_rate.set_ylabel("r (°/s)", color="tab:red")
    axes["commands"].set(xlabel="t (s)", ylabel="command", title="actuator commands")
    for ax in axes.values():
        ax.grid(True, alpha=0.3)
    for name, ax in axes.items():
        handles, labels = ax.get_legend_handles_labels()
        if name == "speeds":
            more = yaw_rate.get_legend_handles_labels()
            handles, labels = handles + more[0], labels + more[1]
        unique = {}
        for label, handle in zip(labels, handles):
            unique.setdefault(label, handle)  # one entry per quantity, drawn as the first run's
        if unique:
            ax.legend(unique.values(), unique.keys(), fontsize="small", loc="best")


# ---------------------------------------------------------------------------- main


def parse_args(argv):
    p = argparse.ArgumentParser(prog="plot.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a trajectory CSV or an MCAP recording; or a world's output directory or recording")
    p.add_argument("--out", metavar="PNG", help="the picture to write (default: the input's name with .png)")
    p.add_argument("--compare", metavar="OTHER", help="a second run (CSV or MCAP) drawn dashed over the first")
    p.add_argument("--relative", action="store_true",
                   help="positions from each run's own start (references start at 0, our vehicles where they float)")
    p.add_argument("--label", help="the first run's name in the legend (default its file name)")
    p.add_argument("--compare-label", help="the second run's name in the legend (default its file name)")
    p.add_argument("--map", action="append", metavar="NAME=COLUMN", help="read NAME from the first run's COLUMN")
    p.add_argument("--compare-map", action="append", metavar="NAME=COLUMN", help="read NAME from the second run's COLUMN")
    p.add_argument("--title", help="a title over the plots")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    try:
        mapping, compare_mapping = parse_mapping(args.map, "--map"), parse_mapping(args.compare_map, "--compare-map")
        if (compare_mapping or args.compare_label) and not args.compare:
            raise InputError("--compare-map and --compare-label need --compare OTHER")
        fleet = None
        if os.path.isdir(args.run):
            fleet = read_fleet_dir(args.run)
        elif is_fleet_mcap(args.run):
            fleet = read_fleet_mcap(args.run)
        if fleet is not None:
            if args.compare or mapping:
                raise InputError("--compare and --map are for one vehicle's run, not a fleet")
            runs, contacts = fleet
            out = args.out or args.run.rstrip("/") + ".png"
            draw_fleet(runs, contacts, out, args.title)
            met = sum(1 for c in contacts if c[3] == "start")
            print(f"wrote {out} from a fleet of {len(runs)} vehicles ({sum(len(r.series['t']) for r in runs)} states, {met} contacts)")
            return 0
        runs = [read_run(args.run, mapping, args.label or os.path.basename(args.run), "--map")]
        if args.compare:
            label = args.compare_label or os.path.basename(args.compare)
            runs.append(read_run(args.compare, compare_mapping, label, "--compare-map"))
        if args.relative:
            for run in runs:
                make_relative(run)
        out = args.out or os.path.splitext(args.run)[0] + ".png"
        draw(runs, out, args.title, args.relative)
    except InputError as e:
        print(f"plot.py: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out} from " + " and ".join(summary(run, runs[0]) for run in runs))
    return 0


def summary(run, first):
    """What was read and drawn, so that a script (and its test) can check it."""
    drawn = runs_command_names(run, None if run is first else list(first.commands))
    return f"{run.label} ({len(run.series['t'])} states, {len(drawn)} commands)"


if __name__ == "__main__":
    sys.exit(main())
