"""Run every benchmark script in turn (each in its own process) and print their tables.

`make bench` or `python benchmarks/run_all.py [name ...]` (names without `bench_`/`.py`).
Results land in benchmarks/results/<name>.json. Run on an otherwise idle machine.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# Long measurements (tens of minutes), or ones that need inputs, run only when named.
ON_REQUEST = {"planner_quality", "sim_settings"}  # sim_settings needs stored simulate runs (--input)


def main(argv: list[str]) -> int:
    scripts = sorted(HERE.glob("bench_*.py"))
    if argv:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in argv]
    else:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") not in ON_REQUEST]
    failed = []
    for s in scripts:
        print(f"=== {s.stem}", flush=True)
        rc = subprocess.run([sys.executable, str(s)], cwd=HERE.parent).returncode
        if rc:
            failed.append(s.stem)
    if failed:
        print("failed:", ", ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
