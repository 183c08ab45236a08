"""Speed of `vbitools derive` (symbolic derivation) for the two-axle truck and the five-axle articulated truck.

Cases, each with the paper's sensor set (every DOF acceleration and every
suspension elongation):

* ``two-axle``: the paper's Table 1 truck (preset ``two-axle``, paper symbols);
* ``articulated``: the tractor-semitrailer of ``examples/articulated_truck.toml``
  (generic description, two hinged bodies, five axles, 36 symbols).

For each case the benchmark runs the command in a fresh process (so that no
cache helps and the import of vbitools and SymPy is included), once for
``vbitools derive CASE`` (derivation and printing) and once for ``vbitools
derive CASE --substitute --json`` (derivation, substitution, discretisation),
and prints the CPU time of the child process (user + system, robust on a
shared machine) and the wall-clock time.  Targets:
derive < 60 s, --substitute < 10 s on one core for the articulated truck.

Run on one core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_derive.py
"""

from __future__ import annotations

import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = {"two-axle": "two-axle", "articulated": str(ROOT / "examples" / "articulated_truck.toml")}
COMMANDS = {"derive": [], "derive --substitute --json": ["--substitute", "--json"]}


def run_once(arguments: list[str]) -> tuple[float, float]:
    """(CPU seconds of the child, wall seconds) of one `vbitools` run."""
    environment = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
                       PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "vbitools.cli", *arguments], check=True, env=environment,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main(repeats: int = 2) -> None:
    print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs; best of {repeats}")
    print(f"{'case':<12} {'command':<28} {'CPU s':>7} {'wall s':>7}")
    for case, target in CASES.items():
        for label, extra in COMMANDS.items():
            runs = [run_once(["derive", target, *extra]) for _ in range(repeats)]
            cpu, wall = min(runs)
            print(f"{case:<12} {label:<28} {cpu:7.2f} {wall:7.2f}")


if __name__ == "__main__":
    main()
