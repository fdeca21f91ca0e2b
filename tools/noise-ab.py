#!/usr/bin/env python3
"""The rendered loop against sensor noise (issue 23): `servo run SCENARIO`
at each read noise in turn, A B C D A B C D ... over ROUNDS, one thread each.

    tools/noise-ab.py SERVO [--scenario rendered] [--rounds 5] [--noise 0 2 5 8]
                      [--set KEY=VALUE ...]

Per noise level: whether every round converged by the bench's measured rule
and by the truth (`true_check.converged`: 1 mm / 0.1 deg by default), the
median true window error, the median real-time factor, and that factor over
the first level's (the noiseless one by default). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys


def run(servo: str, scenario: str, sets: list[str]) -> dict:
    args = [servo, "run", scenario, "--json"]
    for assignment in sets:
        args += ["--set", assignment]
    done = subprocess.run(
        args, capture_output=True, text=True, env={**os.environ, "RAYON_NUM_THREADS": "1"}
    )
    if not done.stdout.strip():
        sys.exit(f"{' '.join(args)}: no summary\n{done.stderr}")
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("servo")
    parser.add_argument("--scenario", default="rendered")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 2.0, 5.0, 8.0])
    parser.add_argument("--set", action="append", default=[], dest="sets")
    args = parser.parse_args()

    rows: dict[float, list[dict]] = {sigma: [] for sigma in args.noise}
    for round_ in range(args.rounds):
        for sigma in args.noise:
            summary = run(args.servo, args.scenario, args.sets + [f"camera.intensity_noise={sigma}"])
            rows[sigma].append(summary)
            print(
                f"round {round_ + 1}, {sigma} DN: {summary['stop_reason']}, "
                f"true {summary['true_check']['converged']}, "
                f"{summary['real_time_factor']:.2f}x real time",
                file=sys.stderr,
            )

    base = statistics.median(s["real_time_factor"] for s in rows[args.noise[0]])
    print(f"`{args.scenario}`, {args.rounds} rounds interleaved, `{' '.join(args.sets) or 'no --set'}`:\n")
    print("| read noise (DN) | converged (measured / true) | true window error, median | time to converge, median | real-time factor, median | over the first |")
    print("| --- | --- | --- | --- | --- | --- |")
    for sigma, summaries in rows.items():
        measured = sum(s["converged"] for s in summaries)
        true = sum(bool(s["true_check"]["converged"]) for s in summaries)
        error_mm = statistics.median(s["final_error_window"]["translation_m"] * 1e3 for s in summaries)
        error_deg = statistics.median(s["final_error_window"]["rotation_deg"] for s in summaries)
        times = [s["time_to_converge_s"] for s in summaries if s["time_to_converge_s"] is not None]
        converge = f"{statistics.median(times):.1f} s" if times else "-"
        rtf = statistics.median(s["real_time_factor"] for s in summaries)
        print(
            f"| {sigma:g} | {measured}/{len(summaries)} / {true}/{len(summaries)} | "
            f"{error_mm:.3f} mm, {error_deg:.4f} deg | {converge} | {rtf:.2f} | {rtf / base:.2f} |"
        )


if __name__ == "__main__":
    main()
