"""Time ``import rolling_env`` (which registers the Gymnasium ids) in fresh interpreters.

Reported against two references measured in the same run: a bare interpreter and
``import gymnasium`` (which ``import rolling_env`` needs for registration).

Usage: ``python benchmarks/bench_import.py [--repeats 10]``
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time


def _median_seconds(code: str, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    bare = _median_seconds("pass", args.repeats)
    gym = _median_seconds("import gymnasium", args.repeats)
    ours = _median_seconds("import rolling_env", args.repeats)
    print(f"interpreter start     {bare * 1e3:7.1f} ms")
    print(f"import gymnasium      {gym * 1e3:7.1f} ms  (+{(gym - bare) * 1e3:.1f} ms)")
    print(f"import rolling_env    {ours * 1e3:7.1f} ms  (+{(ours - bare) * 1e3:.1f} ms)")
    print(f"rolling_env / gymnasium import cost: {(ours - bare) / (gym - bare):.2f}")


if __name__ == "__main__":
    main()
