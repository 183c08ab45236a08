"""Speed and memory of the coupled vehicle-bridge simulation.

Case: the paper's two-axle truck (Table 1) at 20 m/s over the 30 m bridge
(36 t/m, EI = 205 GN m^2, 2 % Rayleigh damping), class A road (seed 1),
1 ms time step, entry at 5 s, 1 s tail: 7781 samples, 1780 of them with the
truck on the bridge.  Meshes of 30 and 200 elements (60 and 400 bridge modes,
all kept).

Run on one core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_simulation.py

Prints, per mesh: steps/s of ``method="modal"`` for the full run, for the
full run integrated with 10 substeps per sample (``--substeps``), and for a
run with the truck on the bridge all the time (entry 0, tail 0; the
iterated part only), steps/s of ``method="direct"`` on a short run, the
agreement of the two methods on that short run, and the peak traced memory
of the modal run.  Timings are CPU time of this process (time.process_time,
robust on a shared machine), best of several repeats.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from vbitools.physics.bridge import BridgeModel  # noqa: E402
from vbitools.physics.road import iso8608_road  # noqa: E402
from vbitools.simulation.coupled import CoarseTimeStepWarning, RunSettings, simulate  # noqa: E402

# The warm-up and the short direct-vs-modal runs use coarse steps on purpose (few steps
# across the bridge); the timed paper runs use 1 ms.
warnings.simplefilter("ignore", CoarseTimeStepWarning)
from vbitools.physics.vehicles import two_axle  # noqa: E402


def best_time(function, repeats: int) -> tuple[float, object]:
    best, value = float("inf"), None
    for _ in range(repeats):
        start = time.process_time()
        value = function()
        best = min(best, time.process_time() - start)
    return best, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--elements", type=int, nargs="+", default=[30, 200])
    parser.add_argument("--substeps", type=int, nargs="*", default=[10],
                        help="also time the paper run integrated with these substeps per sample (the default "
                             "of a scenario that does not give run.substeps is 10 at 1 ms)")
    args = parser.parse_args()

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}; "
          f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    vehicle = two_axle()
    road = iso8608_road("A", seed=1)
    paper_run = RunSettings(speed=20.0, time_step=1e-3, entry_time=5.0, tail_time=1.0)
    on_bridge_run = RunSettings(speed=20.0, time_step=1e-3, entry_time=0.0, tail_time=0.0)
    short_run = RunSettings(speed=20.0, time_step=1e-3, entry_time=0.0, tail_time=0.0)
    for elements in args.elements:
        bridge = BridgeModel(length=30.0, mass_per_length=36000.0, flexural_rigidity=205e9,
                             damping_ratio=0.02, elements=elements)
        simulate(bridge, vehicle, road, RunSettings(speed=20.0, time_step=1e-2))    # warm the caches

        seconds, result = best_time(lambda: simulate(bridge, vehicle, road, paper_run), args.repeats)
        steps = result.time.size - 1
        print(f"{elements:4d} elements, modal, paper run ({steps} steps): {steps / seconds:10,.0f} steps/s "
              f"({seconds * 1e3:.0f} ms)")
        for substeps in args.substeps:
            fine_run = RunSettings(speed=20.0, time_step=1e-3, entry_time=5.0, tail_time=1.0, substeps=substeps)
            seconds, result = best_time(lambda: simulate(bridge, vehicle, road, fine_run), args.repeats)
            steps = (result.time.size - 1) * substeps
            print(f"{elements:4d} elements, modal, paper run at {substeps} substeps ({steps} integration steps): "
                  f"{steps / seconds:10,.0f} steps/s ({seconds * 1e3:.0f} ms)")
        seconds, result = best_time(lambda: simulate(bridge, vehicle, road, on_bridge_run), args.repeats)
        steps = result.time.size - 1
        print(f"{elements:4d} elements, modal, on the bridge only ({steps} steps): "
              f"{steps / seconds:10,.0f} steps/s")

        direct_steps = 300 if elements <= 50 else 100
        short = RunSettings(speed=20.0, time_step=(30.0 + 5.6) / 20.0 / direct_steps,
                            entry_time=short_run.entry_time, tail_time=short_run.tail_time)
        seconds, direct = best_time(lambda: simulate(bridge, vehicle, road, short, method="direct"), 1)
        modal = simulate(bridge, vehicle, road, short)
        agreement = max(float(np.max(np.abs(getattr(modal, name) - getattr(direct, name))))
                        / float(np.max(np.abs(getattr(direct, name))))
                        for name in ("contact_force", "contact_acceleration", "vehicle_acceleration",
                                     "bridge_midspan_displacement"))
        print(f"{elements:4d} elements, direct ({direct.time.size - 1} steps): "
              f"{(direct.time.size - 1) / seconds:10,.0f} steps/s; max |modal - direct| / max|direct| "
              f"= {agreement:.1e}")

        tracemalloc.start()
        simulate(bridge, vehicle, road, paper_run)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(f"{elements:4d} elements, modal, paper run: peak traced memory {peak / 2 ** 20:.1f} MiB")


if __name__ == "__main__":
    main()
