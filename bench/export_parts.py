"""Seconds to export all parts of a design (meshes, BOM, assembly preview and the assembly check),
per mode, on the stock Daisy and a random design.

    python bench/export_parts.py [--repeats 3]

Target (issue 19): all parts of a design in under 3 s here.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from coadapt_lab.fabrication.export import write_parts
from coadapt_lab.robots.designs import DesignSpace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    space = DesignSpace.for_robot("daisy")
    designs = {
        "stock": space.original(),
        "random": space.validate(space.sample(np.random.default_rng(1), 1)[0]),
    }
    with tempfile.TemporaryDirectory() as folder:
        for name, design in designs.items():
            for mode in ("solid", "tube"):
                times = []
                for k in range(args.repeats):
                    started = time.perf_counter()
                    write_parts(
                        design, "design-0001", "daisy", Path(folder) / f"{name}-{mode}-{k}", mode=mode
                    )
                    times.append(time.perf_counter() - started)
                print(f"{name:<7} {mode:<6} median {np.median(times):.2f} s  (target < 3 s)")


if __name__ == "__main__":
    main()
