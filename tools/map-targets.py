#!/usr/bin/env python3
"""Judge the held-out map against the targets of issues 20 and 21.

Reads the `episodes.jsonl` of the held-out sweeps that `tools/sweep-map.sh`
writes (standard library only) and prints Markdown: for every controller the
measured and true verdicts (issue 20's honest-rule targets), and for the
certified gains the velocity-level targets of issue 21 against the tuned
robust-45 on the same cases. A partial sweep is judged on the cases every
controller has finished.

Usage: tools/map-targets.py MAP_31HZ_DIR MAP_125HZ_DIR [--before PARQUET]
  --before: the Parquet file of a map run by an earlier rule on the same cases
            (the same seed and `--vary`s); the medians of the time to converge
            are compared on the cases both rules declared converged (needs
            pyarrow).
"""

import argparse
import json
import math
import statistics
import sys
from collections import defaultdict
from pathlib import Path

Z95 = 1.959963984540054
# A run "loses the plate after the start" when it stops on this fault after
# its first frame (at t = 0 the start view itself lacks the plate: the case,
# not the law, fails, and every law of the case with it).
PLATE_LOST = "features_lost"
# Issue 21: the IK layer may scale on at most this share of a run's ticks.
IK_SCALED_SHARE = 0.01
# Issue 21 asks for V(t) at most its envelope while above the noise floor,
# with no allowance; how many runs stay within this larger ratio is printed
# beside the verdict, for the size of the excess.
ENVELOPE_CONTEXT = 1.01


def wilson(successes, n):
    """Wilson's 95% interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / (1 + Z95**2 / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar_p(only_first, only_second):
    """The exact two-sided McNemar test on the discordant pairs."""
    n = only_first + only_second
    if n == 0:
        return 1.0
    k = min(only_first, only_second)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


class Run:
    """What the targets read from one episode."""

    def __init__(self, record):
        s = record["summary"]
        self.case = record["case"]
        self.angle = record["params"].get("mount.angle_deg")
        self.valid = s is not None
        s = s or {}
        self.converged = s.get("stop_reason") == "converged"
        check = s.get("true_check") or {}
        self.truly = bool(check.get("converged"))
        self.declared_but_wrong = bool(check.get("declared_but_wrong"))
        self.time = s.get("time_to_converge_s")
        fault = s.get("fault") or {}
        self.plate_lost = fault.get("kind") == PLATE_LOST and fault.get("time_s", 0.0) > 0.0
        actuation = s.get("actuation") or {}
        ticks = actuation.get("ticks") or 0
        self.ik_scaled_share = actuation.get("ik_scaled_ticks", 0) / ticks if ticks else None
        envelope = ((s.get("robust_law") or {}).get("envelope")) or {}
        self.envelope_ratio = envelope.get("worst_ratio_above_floor")


def load(directory):
    """controller -> case -> Run, on the cases every controller finished."""
    by_controller = defaultdict(dict)
    with open(Path(directory) / "episodes.jsonl") as lines:
        for line in lines:
            record = json.loads(line)
            by_controller[record["controller"]][record["case"]] = Run(record)
    common = set.intersection(*(set(c) for c in by_controller.values()))
    return {k: {c: r for c, r in v.items() if c in common} for k, v in by_controller.items()}


def percent(x):
    return f"{100 * x:.1f}"


def rate(count, n):
    low, high = wilson(count, n)
    return f"{count}/{n} = {percent(count / n if n else 0)}% [{percent(low)}, {percent(high)}]"


def verdict(ok):
    return "**met**" if ok else "**not met**"


def honest_rule(runs_by_controller, before):
    """Issue 20: declared-but-wrong, measured against true, time to converge."""
    print("| controller | runs | measured | truly | measured - truly, pts | declared but wrong (Wilson upper) | median time, s | before, s (cases) | targets |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, runs in sorted(runs_by_controller.items()):
        rs = list(runs.values())
        n = len(rs)
        measured = sum(r.converged for r in rs)
        truly = sum(r.truly for r in rs)
        wrong = sum(r.declared_but_wrong for r in rs)
        gap = 100 * (measured - truly) / n
        upper = wilson(wrong, n)[1]
        times = [r.time for r in rs if r.converged]
        median = statistics.median(times) if times else float("nan")
        ok = wrong <= 0.01 * n and upper <= 0.02 and gap >= -2.0
        before_cell = "-"
        old = before.get(name, {})
        both = [(r.time, old[c]) for c, r in runs.items() if r.converged and c in old]
        if both:
            new_median = statistics.median(t for t, _ in both)
            old_median = statistics.median(t for _, t in both)
            ratio = new_median / old_median
            before_cell = f"{new_median:.1f} against {old_median:.1f}: {ratio:.2f}x ({len(both)})"
            ok = ok and ratio <= 1.2
        print(
            f"| {name} | {n} | {percent(measured / n)}% | {percent(truly / n)}% | {gap:+.1f} "
            f"| {wrong} ({100 * upper:.2f}%) | {median:.1f} | {before_cell} | {verdict(ok)} |"
        )


def compare(label, first, second, cases):
    """A paired comparison of true convergence on the same cases."""
    a = sum(first[c].truly for c in cases)
    b = sum(second[c].truly for c in cases)
    only_a = sum(first[c].truly and not second[c].truly for c in cases)
    only_b = sum(second[c].truly and not first[c].truly for c in cases)
    n = len(cases)
    gap = 100 * (a - b) / n if n else 0.0
    print(
        f"- {label}: truly converged {rate(a, n)} against {rate(b, n)}, "
        f"{gap:+.1f} pts (discordant {only_a} / {only_b}, McNemar p = {mcnemar_p(only_a, only_b):.3g}): "
        f"{verdict(gap >= -2.0)} (at least the tuned robust-45 minus 2 points)"
    )
    return a / n if n else 0.0


def actuator(runs_by_controller, hz):
    """Issue 21's velocity-level targets, at one camera rate."""
    certified_45 = runs_by_controller["robust-certified-45"]
    certified = runs_by_controller["robust-certified"]
    tuned = runs_by_controller["robust-45-tuned"]
    within = sorted(c for c, r in certified_45.items() if r.angle is not None and r.angle <= 45.0)
    beyond = sorted(c for c, r in certified.items() if r.angle is not None and r.angle > 45.0)
    print(f"\n### {hz}\n")
    rate_45 = compare("certified gains at 45 deg, R_off <= 45 deg, against robust-45 tuned", certified_45, tuned, within)
    compare("certified gains at the oracle bound, every case, against robust-45 tuned", certified, tuned, sorted(certified))
    lost = sum(certified_45[c].plate_lost for c in within)
    n = len(within)
    print(
        f"- plate lost after the start, certified gains at 45 deg, R_off <= 45 deg: {rate(lost, n)}: "
        f"{verdict(lost <= 0.01 * n)} (at most 1%)"
    )
    lost_beyond = sum(certified[c].plate_lost for c in beyond)
    baselines = {
        name: sum(runs_by_controller[name][c].plate_lost for c in beyond)
        for name in ("classic-tuned", "ibvs-tuned", "pbvs-tuned")
    }
    cells = ", ".join(f"{k} {v}" for k, v in baselines.items())
    print(
        f"- plate lost after the start beyond 45 deg, certified gains at the oracle bound: "
        f"{lost_beyond} of {len(beyond)} (tuned baselines: {cells}): "
        f"{verdict(lost_beyond <= min(baselines.values()))} (no more than the tuned baselines)"
    )
    for label, runs, cases in (
        ("certified gains at 45 deg, R_off <= 45 deg", certified_45, within),
        ("certified gains at the oracle bound, every case", certified, sorted(certified)),
    ):
        valid = [runs[c] for c in cases if runs[c].ik_scaled_share is not None]
        unscaled = sum(r.ik_scaled_share <= IK_SCALED_SHARE for r in valid)
        print(
            f"- IK rate scale 1 on at least 99% of the ticks, {label}: {rate(unscaled, len(valid))} of the runs: "
            f"{verdict(unscaled >= 0.99 * len(valid))} (at least 99%)"
        )
        enveloped = [runs[c] for c in cases if runs[c].envelope_ratio is not None]
        under = sum(r.envelope_ratio <= 1.0 for r in enveloped)
        near = sum(r.envelope_ratio <= ENVELOPE_CONTEXT for r in enveloped)
        worst = max((r.envelope_ratio for r in enveloped), default=float("nan"))
        print(
            f"- V(t) at most its envelope above the noise floor, {label}: "
            f"{rate(under, len(enveloped))} of the runs ({near} within {ENVELOPE_CONTEXT:g} of it, "
            f"worst ratio {worst:.4g}): {verdict(under >= 0.99 * len(enveloped))} (at least 99%)"
        )
    return rate_45, n


def read_before(path):
    """controller -> case -> time to converge, from an earlier rule's Parquet."""
    import pyarrow.parquet as pq

    times = defaultdict(dict)
    for row in pq.read_table(path, columns=["case", "controller", "converged", "time_to_converge_s"]).to_pylist():
        if row["converged"]:
            times[row["controller"]][row["case"]] = row["time_to_converge_s"]
    return times


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("map_31hz")
    parser.add_argument("map_125hz")
    parser.add_argument("--before", help="an earlier rule's episodes.parquet on the 31.25 Hz cases")
    args = parser.parse_args()
    before = read_before(args.before) if args.before else {}
    maps = {"31.25 Hz": load(args.map_31hz), "125 Hz": load(args.map_125hz)}
    print("## Issue 20: the honest measured rule\n")
    print("Targets per controller: declared but wrong at most 1% with a Wilson upper bound of at most 2%; "
          "measured at least truly minus 2 points; the median time to converge at most 1.2x the earlier "
          "rule's on the cases both declared converged (where `--before` has the controller).\n")
    for hz, runs in maps.items():
        print(f"### {hz}\n")
        honest_rule(runs, before if hz == "31.25 Hz" else {})
        print()
    print("## Issue 21: the velocity-level targets")
    rates = {hz: actuator(runs, hz) for hz, runs in maps.items()}
    (slow, n_slow), (fast, n_fast) = rates["31.25 Hz"], rates["125 Hz"]
    print(
        f"\n- the 125 Hz rate no lower than the 31.25 Hz rate (certified gains at 45 deg, R_off <= 45 deg): "
        f"{percent(fast)}% ({n_fast} cases) against {percent(slow)}% ({n_slow} cases): {verdict(fast >= slow)}"
    )


if __name__ == "__main__":
    sys.exit(main())
