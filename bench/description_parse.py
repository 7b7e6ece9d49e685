"""Parsing a robot description is linear in its size (issue 36 item 3): a chain of N links, each
a sphere hung from the last by a hinge, parsed and validated for N = 500 ... 10,000. Prints the
time per size and per link; target: 10,000 links in under 2 s. Exit 3 when missed.

    python bench/description_parse.py [--sizes 500,1000,2000,10000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from coadapt_lab.robots.description import parse_description

TARGET_S = 2.0  # for 10,000 links

HEAD = """
[robot]
name = "chain"
simulation = "pybullet-sim"
root = "link0"

[task]
kind = "walk-forward"
fall_height = 0.03

[actuators.servo]
mass = 0.2
peak_torque = 5.0
effort_limit = 4.0
position_kp = 10.0
damping = 0.1
max_speed = 5.0
radius = 0.02
length = 0.04

[observation]
base = ["vx", "height"]

[[links]]
name = "link0"
[[links.parts]]
shape = "sphere"
size = [0.01]
mass = 0.1
"""


def chain(n_links: int) -> str:
    parts = [HEAD]
    for i in range(1, n_links):
        parts.append(
            f'\n[[links]]\nname = "link{i}"\n[[links.parts]]\nshape = "sphere"\nsize = [0.01]\nmass = 0.1\n'
        )
    for i in range(1, n_links):
        parts.append(
            f'\n[[joints]]\nname = "hinge{i}"\nparent = "link{i - 1}"\nchild = "link{i}"\norigin = [0.01, 0.0, 0.0]\n'
            'axis = [0.0, 1.0, 0.0]\nactuator = "servo"\nlower = -1.0\nupper = 1.0\nstand = 0.0\naction_range = 0.5\n'
        )
    return "".join(parts)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", default="500,1000,2000,10000")
    sizes = [int(n) for n in parser.parse_args().sizes.split(",")]
    timings = {}
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / "robot.toml"
        for n in sizes:
            path.write_text(chain(n))
            started = time.perf_counter()
            description = parse_description("chain", path)
            timings[n] = time.perf_counter() - started
            assert len(description.links) == n
            print(f"{n:>6} links: {timings[n]:.3f} s ({timings[n] / n * 1e6:.0f} us a link)")
    largest = max(sizes)
    verdict = largest < 10_000 or timings[largest] < TARGET_S
    print(f"verdict: {'PASS' if verdict else 'FAIL'} (target: 10,000 links in under {TARGET_S:g} s)")
    return 0 if verdict else 3


if __name__ == "__main__":
    sys.exit(main())
