"""The Python package's overhead against `servo run`, ABAB (issue 22).

    python crates/python/bench/overhead.py [--rounds 5] [--servo PATH] [SCENARIO]

Per round, in turn: `servo run SCENARIO --json` (its summary's wall_time_s);
`servo25d.run(scenario)` timed around the call; `servo25d.run` with a Python
controller that calls the built-in law (timed around the call), whose
callbacks are counted. The import is timed once, apart. Prints each round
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
        cli = json.loads(
            subprocess.run(
                [args.servo, "run", args.scenario, "--json"], capture_output=True, text=True
            ).stdout
        )["wall_time_s"]
        t = time.perf_counter()
        own = servo25d.run(scenario)
        builtin = time.perf_counter() - t
        calls[0] = 0
        t = time.perf_counter()
        python = servo25d.run(scenario, wrapped)
        callback = time.perf_counter() - t
        assert own["final_error"] == python["final_error"]
        per_call_us = (callback - builtin) / calls[0] * 1e6
        rows.append((cli, builtin, callback, calls[0], per_call_us))
        print(
            f"round {k + 1}: servo run {cli:.3f} s, run() {builtin:.3f} s ({builtin / cli:.3f}x), "
            f"python controller {callback:.3f} s ({callback / cli:.3f}x, {calls[0]} calls, "
            f"{per_call_us:.1f} us each)"
        )
    med = [statistics.median(r[i] for r in rows) for i in range(5)]
    print(
        f"import {IMPORT_S * 1e3:.0f} ms; medians: servo run {med[0]:.3f} s, run() {med[1]:.3f} s "
        f"({med[1] / med[0]:.3f}x), python controller {med[2]:.3f} s ({med[2] / med[0]:.3f}x), "
        f"{med[4]:.1f} us per callback"
    )


if __name__ == "__main__":
    main()
