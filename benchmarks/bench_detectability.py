"""Detectability of a 10 % stiffness loss at mid-span from drive-by passes at changing temperature.

Goal: with the paper's two-axle truck at 20 m/s and 1 % sensor noise, a 10 %
loss of EI over 10 % of the span at mid-span is detected within 50 passes
(in at least 95 % of the monitoring series), with a false-alarm rate of at
most 1 % per pass over 500 healthy passes at 20 +- 10 deg C.

The study (``benchmarks/detectability.toml``, a detectability study of
:mod:`vbitools.studies.detectability`) simulates, estimates (``residual``) and
identifies 40 healthy and 40 damaged passes at random temperatures, road and
sensor seeds; it is resumable, so a rerun into the same ``--out`` only
recomputes the rates (delete the folder to re-identify, e.g. after the
identification changed). Run::

    python benchmarks/bench_detectability.py [--out detectability-out] [--workers 2]

``--study benchmarks/detectability_goal.toml`` runs the goal's case only
(130 healthy and 130 damaged passes at the current simulation defaults,
the EWMA of the passes standardised by their own std, Gaussian limit;
about 11 minutes on 2 workers). ``--chart-only`` charts the passes already
identified in ``--out`` (its ``results.csv``) without running the study, so
that a changed chart costs no identification; ``--splits`` sets the number
of random baseline splits (default 20).

Prints:

1. the finite-element frequency shift of the damage (at the reference
   temperature) and the frequency range the temperature range causes;
2. the per-pass identification: passes in which each mode was found, the
   mean and standard deviation of the identified frequency's error against
   the pass's own finite-element frequency, healthy and damaged, the CPU
   time of a run, and the reported std of f1 with the normalised errors;
3. the detectability table of the study's chart (``[detectability]``) and
   of the charts of :data:`VARIANTS` on the same passes: unweighted (the
   frequencies alone) with the Gaussian and the bootstrap limit and T²;
   weighted by the passes' std with the Gaussian limit at clips 2 and 1.5
   (the study's: 4), the bootstrap limit at clips 4 and 2, and T²;
4. for each of them, the per-pass false-alarm rate and the detection within
   50 passes over random splits of the healthy passes into baseline and
   held-out halves (the limit's false-alarm probability is an average over
   baselines; one split is one draw of it), and whether the goal holds for
   the study's chart: detection, and the false-alarm rate of the run-order
   baseline and its mean over the random ones.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from vbitools.studies.detectability import (
    DetectabilitySettings,
    design_frequencies,
    detectability,
    format_detectability,
    pass_rows,
)
from vbitools.studies.study import load_study, read_results, run_study

HERE = Path(__file__).resolve().parent
GOAL_PASSES = 50
GOAL_DETECTION = 0.95
GOAL_FALSE_ALARMS = 0.01


SPLITS = 20


def _random_splits(data, settings, splits: int = SPLITS, seed: int = 1):
    """Per-pass false-alarm rate and detection within GOAL_PASSES for random baseline / held-out splits."""
    from vbitools.monitoring.chart import control_chart, learn_baseline

    rng = np.random.default_rng(seed)
    condition = np.array(data.condition)
    healthy = np.flatnonzero(condition == "healthy")
    damaged = np.flatnonzero(np.isclose(data.stiffness_loss, 0.1))      # the goal's 10 % loss
    std = data.std if settings.weighted else None
    usable = np.isfinite(data.frequencies) if std is None else np.isfinite(data.frequencies) & (std > 0)
    modes = [j for j in range(data.frequencies.shape[1])
             if usable[healthy, j].mean() >= 0.5]   # as the study: found in half the passes
    f, t = data.frequencies[:, modes], data.temperature
    s = None if std is None else std[:, modes]
    options = {"method": settings.method, "false_alarm_rate": settings.false_alarm_rate,
               "smoothing": settings.smoothing, "clip": settings.clip, "limits": settings.limits}

    def chart(baseline, i):
        return control_chart(baseline, f[i], None if s is None else s[i], t[i], **options)

    rates, detected = [], []
    for _ in range(splits):
        order = rng.permutation(healthy)
        base, held = order[:int(math.ceil(settings.baseline_fraction * healthy.size))], order[
            int(math.ceil(settings.baseline_fraction * healthy.size)):]
        baseline = learn_baseline(f[base], None if s is None else s[base], t[base])
        series = [rng.choice(held, settings.false_alarm_passes) for _ in range(4)]
        rates.append(np.mean([chart(baseline, i).alarm.mean() for i in series]))
        series = [rng.choice(damaged, GOAL_PASSES) for _ in range(50)]   # the goal's damage
        detected.append(np.mean([chart(baseline, i).detected for i in series]))
    return np.array(rates), np.array(detected)


#: The charts compared on the same passes (changes to the study's [detectability] settings).
VARIANTS = (
    ("ewma, Gaussian limit, unweighted", {"method": "ewma", "limits": "gaussian", "weighted": False}),
    ("ewma, bootstrap limit, unweighted", {"method": "ewma", "limits": "bootstrap", "weighted": False}),
    ("t2, unweighted", {"method": "t2", "limits": "gaussian", "weighted": False}),
    ("ewma, Gaussian limit, weighted, clip 2", {"method": "ewma", "limits": "gaussian", "weighted": True,
                                                "clip": 2.0}),
    ("ewma, Gaussian limit, weighted, clip 1.5", {"method": "ewma", "limits": "gaussian", "weighted": True,
                                                  "clip": 1.5}),
    ("ewma, bootstrap limit, weighted", {"method": "ewma", "limits": "bootstrap", "weighted": True, "clip": 4.0}),
    ("ewma, bootstrap limit, weighted, clip 2", {"method": "ewma", "limits": "bootstrap", "weighted": True,
                                                 "clip": 2.0}),
    ("t2, weighted", {"method": "t2", "limits": "gaussian", "weighted": True}),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", default=str(HERE / "detectability.toml"))
    parser.add_argument("--out", default="detectability-out")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--chart-only", action="store_true",
                        help="chart the identified passes already in --out (its results.csv) without running "
                             "the study")
    parser.add_argument("--splits", type=int, default=SPLITS, help="random baseline / held-out splits")
    args = parser.parse_args()

    study = load_study(args.study)
    started = time.perf_counter()
    if not args.chart_only:
        report = run_study(study, args.out, workers=args.workers)
        print(f"{report.summary_line()} ({time.perf_counter() - started:.0f} s; load average "
              f"{', '.join(f'{x:.1f}' for x in os.getloadavg())})")
    rows = [row for row in read_results(args.out) if row["status"] == "ok"]
    data = pass_rows(rows)
    modes = 3
    healthy_fe = design_frequencies(study.base, modes)
    print("\n1. finite-element frequencies at the reference temperature (Hz)")
    print(f"   healthy: {', '.join(f'f{j + 1} {healthy_fe[j]:.4f}' for j in range(modes))}")
    shown = set()
    for label, damage in zip(data.condition, data.damage):
        if not damage or label in shown:
            continue
        shown.add(label)
        damaged_fe = design_frequencies(study.base, modes, damage=damage)
        print(f"   {label}: " + ", ".join(f"f{j + 1} {damaged_fe[j]:.4f} "
                                          f"({100 * (damaged_fe[j] / healthy_fe[j] - 1):+.2f} %)"
                                          for j in range(modes)))
    temperatures = [row["bridge.temperature"] for row in rows]
    bridge_f1 = np.array([row["bridge_f1"] for row in rows if not data.damage[rows.index(row)]])
    print(f"   temperature {min(temperatures):.1f} to {max(temperatures):.1f} deg C moves healthy f1 from "
          f"{bridge_f1.min():.4f} to {bridge_f1.max():.4f} Hz ({100 * (bridge_f1.max() / bridge_f1.min() - 1):.2f} %)")

    print("\n2. per-pass identification (error against the pass's own FE frequency)")
    for label in data.conditions:
        chosen = [row for row, name in zip(rows, data.condition) if name == label]
        parts = []
        for j in range(modes):
            errors = np.array([row[f"frequency_error_f{j + 1}"] for row in chosen], dtype=float)
            ok = np.isfinite(errors)
            if ok.sum() >= 2:
                parts.append(f"f{j + 1} found {ok.sum()}/{errors.size}, mean {100 * errors[ok].mean():+.3f} %, "
                             f"std {100 * errors[ok].std(ddof=1):.3f} %")
            else:
                parts.append(f"f{j + 1} found {ok.sum()}/{errors.size}")
        cpu = np.median([row["cpu_time"] for row in chosen])
        print(f"   {label}: " + "; ".join(parts) + f"; median CPU time of a run {cpu:.1f} s")

    settings = DetectabilitySettings.from_table(study.detectability)
    if data.std is not None:
        healthy = np.array(data.condition) == "healthy"
        ok = healthy & np.isfinite(data.frequencies[:, 0]) & np.isfinite(data.std[:, 0])
        error = data.frequencies[ok, 0] - np.array([row["bridge_f1"] for row in rows])[ok]
        z = error / data.std[ok, 0]
        print(f"   healthy f1 reported std: median {100 * np.median(data.std[ok, 0] / data.frequencies[ok, 0]):.3f} "
              f"%, 5-95 % range {100 * np.quantile(data.std[ok, 0] / data.frequencies[ok, 0], 0.05):.3f}-"
              f"{100 * np.quantile(data.std[ok, 0] / data.frequencies[ok, 0], 0.95):.3f} % of f1; "
              f"z = error / std after the mean error: RMS {np.sqrt(np.mean((z - z.mean()) ** 2)):.2f}, "
              f"|z| > 3 in {np.mean(np.abs(z - z.mean()) > 3):.1%}")
    results, splits = {}, {}
    variants = [("the study's chart", {})] + list(VARIANTS)
    for name, changes in variants:
        chosen = dataclasses.replace(settings, **changes)
        started = time.perf_counter()
        result = detectability(data, chosen)
        results[name] = result
        print(f"\n3. {name} ({time.perf_counter() - started:.1f} s to resample)")
        print("   " + format_detectability(result).replace("\n", "\n   "))
        line = (f"   baseline: {result.baseline.n_passes} passes, residual std "
                f"{', '.join(f'{100 * s / m:.3f} %' for s, m in zip(result.baseline.std_hz, result.baseline.mean_hz))}"
                f" of the mean, slope "
                f"{', '.join(f'{100 * b / m:+.3f} %/degC' for b, m in zip(result.baseline.slope_hz_per_degc, result.baseline.mean_hz))}")
        if result.baseline.weighted:
            line += (", between-pass std tau " + ", ".join(f"{100 * b / m:.3f} %" for b, m in zip(
                result.baseline.between_std_hz, result.baseline.mean_hz)) + " of the mean")
        print(line)
    print(f"\n4. over {args.splits} random splits of the healthy passes into baseline and held-out "
          f"halves (the limit's false-alarm probability is an average over baselines)")
    for name, changes in variants:
        chosen = dataclasses.replace(settings, **changes)
        print(f"   {name}:")
        started = time.perf_counter()
        rates, detected = _random_splits(data, chosen, splits=args.splits)
        print(f"     per-pass false-alarm rate: median {np.median(rates):.4f}, mean {np.mean(rates):.4f}, quartiles "
              f"{np.quantile(rates, 0.25):.4f}-{np.quantile(rates, 0.75):.4f}, range {min(rates):.4f}-"
              f"{max(rates):.4f}; above {GOAL_FALSE_ALARMS} in {np.mean(rates > GOAL_FALSE_ALARMS):.0%} of the splits")
        print(f"     detected within {GOAL_PASSES} passes: mean {np.mean(detected):.3f}, worst split "
              f"{min(detected):.3f} ({time.perf_counter() - started:.0f} s)")
        splits[name] = rates, detected

    result = results["the study's chart"]
    goal = next(label for label, zones in zip(data.condition, data.damage)
                if zones and math.isclose(max(z["stiffness_loss"] for z in zones), 0.1))
    damaged = [entry for entry in result.table if entry["condition"] == goal and entry["passes"] == GOAL_PASSES]
    rate = damaged[0]["detection_rate"] if damaged else math.nan
    delay = damaged[0]["median_delay"] if damaged else math.nan
    false_alarms = result.per_pass_false_alarm_rate
    rates, detected = splits["the study's chart"]
    holds = rate >= GOAL_DETECTION and false_alarms <= GOAL_FALSE_ALARMS and np.mean(rates) <= GOAL_FALSE_ALARMS
    print(f"\ngoal ({settings.method}, {settings.limits} limit, {'weighted' if result.baseline.weighted else 'unweighted'}"
          f"): detected within {GOAL_PASSES} passes in {rate:.3f} of the series "
          f"(>= {GOAL_DETECTION}), median delay {delay:g} passes; per-pass false-alarm rate "
          f"{false_alarms:.4f} over {settings.false_alarm_series} x {settings.false_alarm_passes} healthy passes "
          f"for the run-order baseline, {np.median(rates):.4f} median and {np.mean(rates):.4f} mean over "
          f"{rates.size} random baselines (<= {GOAL_FALSE_ALARMS}, run order and mean): "
          f"{'holds' if holds else 'does not hold'}")


if __name__ == "__main__":
    main()
