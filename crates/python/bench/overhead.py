"""The Python package's overhead against `servo run`, ABAB (issue 22).

    python crates/python/bench/overhead.py [--rounds 5] [--servo PATH] [SCENARIO]

Per round, in turn: `servo run SCENARIO --json` (its summary's
`wall_time_s`, servoing only, and `teach_wall_time_s`, the teach before it);
`servo25d.run(scenario)` timed around the call; `servo25d.run` with a Python
controller that calls the built-in law (timed around the call), whose
callbacks are counted. The import is timed once, apart. A call timed around
teaches too, so each is set against both references: `wall_time_s` alone (as
issue 22 words its target) and the teach plus the servoing. Prints each round
and the medians, and the microseconds a callback costs over the built-in run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time

started = time.perf_counter()
import servo25d  # noqa: E402

IMPORT_S = time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario", nargs="?", default="default")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--servo", default="target/release/servo")
    args = parser.parse_args()
    scenario = servo25d.Scenario.load(args.scenario)
    law = servo25d.laws.of(scenario)
    calls = [0]

    def wrapped(m: servo25d.Measurement):
        calls[0] += 1
        return law(m)

    rows = []
    for k in range(args.rounds):
        summary = json.loads(
            subprocess.run(
                [args.servo, "run", args.scenario, "--json"], capture_output=True, text=True
            ).stdout
        )
        cli, teach = summary["wall_time_s"], summary["teach_wall_time_s"]
        t = time.perf_counter()
        own = servo25d.run(scenario)
        builtin = time.perf_counter() - t
        calls[0] = 0
        t = time.perf_counter()
        python = servo25d.run(scenario, wrapped)
        callback = time.perf_counter() - t
        assert own["final_error"] == python["final_error"]
        per_call_us = (callback - builtin) / calls[0] * 1e6
        rows.append((cli, teach, builtin, callback, calls[0], per_call_us))
        print(
            f"round {k + 1}: servo run {cli:.3f} s + teach {teach:.3f} s, "
            f"run() {builtin:.3f} s ({builtin / cli:.3f}x, {builtin / (cli + teach):.3f}x), "
            f"python controller {callback:.3f} s ({callback / cli:.3f}x, "
            f"{callback / (cli + teach):.3f}x; {calls[0]} calls, {per_call_us:.1f} us each)"
        )
    cli, teach, builtin, callback, _, per_call_us = (
        statistics.median(r[i] for r in rows) for i in range(6)
    )
    paired = [
        statistics.median(r[i] / (r[0] + r[1]) for r in rows) for i in (2, 3)
    ]
    print(
        f"median of the rounds' own ratios to teach + wall: run() {paired[0]:.3f}x, "
        f"python controller {paired[1]:.3f}x"
    )
    print(
        f"import {IMPORT_S * 1e3:.0f} ms; medians: servo run {cli:.3f} s + teach {teach:.3f} s, "
        f"run() {builtin:.3f} s ({builtin / cli:.3f}x of wall_time_s, "
        f"{builtin / (cli + teach):.3f}x of teach + wall), python controller {callback:.3f} s "
        f"({callback / cli:.3f}x, {callback / (cli + teach):.3f}x), {per_call_us:.1f} us per callback"
    )


if __name__ == "__main__":
    main()
