#!/usr/bin/env python3
"""The first script driver, kept for the commands that name it: `tools/drive.py` with its
old meaning — one --pwm pattern (default all 1500 µs) for --duration wall-clock seconds
(default 5). Everything drive.py takes works here too; see `tools/drive.py --help`.

    python3 tools/mavlink_drive.py --connect udpout:127.0.0.1:14560 \\
        --pwm 1380,1380,1620,1620,1500,1500 --duration 5
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import drive  # noqa: E402


def main(argv):
    if "-h" in argv or "--help" in argv:
        print(__doc__)
        return 0
    given = {a.split("=")[0] for a in argv}
    defaults = ["--clock", "wall"]
    if "--duration" not in given:
        defaults += ["--duration", "5"]
    if not given & {"--pwm", "--controls", "--csv"}:
        defaults += ["--pwm", "1500,1500,1500,1500,1500,1500"]
    return drive.main(defaults + argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
