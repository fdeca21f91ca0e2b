"""The table of tools/sweep-torque.sh from its cell directories' episodes.jsonl.

Per cell and interface: the true-converged rate (the summary's
`true_check.converged`) with its Wilson 95% interval, the median time to
converge of the truly converged runs, the median and largest peak torque
ratio, and how the other runs ended.

Usage: python3 tools/torque-table.py SWEEP_DIR
"""
import json
import math
import statistics
import sys
from collections import Counter
from pathlib import Path


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def cell_rows(path: Path):
    by_law: dict[str, list[dict]] = {}
    for line in path.open():
        if not line.endswith("\n"):
            break  # a torn last line
        record = json.loads(line)
        by_law.setdefault(record["controller"], []).append(record)
    for law, records in by_law.items():
        summaries = [r["summary"] for r in records if r.get("summary")]
        refused = len(records) - len(summaries)
        true = [s for s in summaries if s["true_check"]["converged"]]
        times = [s["time_to_converge_s"] for s in true if s["time_to_converge_s"] is not None]
        torque = [s["max_torque_ratio"] for s in summaries if s.get("max_torque_ratio") is not None]
        ends = Counter(
            (s["fault"]["kind"] if s.get("fault") else s["stop_reason"])
            for s in summaries
            if not s["true_check"]["converged"]
        )
        if refused:
            ends["refused"] = refused
        n = len(records)
        lo, hi = wilson(len(true), n)
        yield law, n, len(true), lo, hi, times, torque, ends


def main() -> None:
    root = Path(sys.argv[1])
    print("| model error | payload | interface | cases | true-converged | 95% interval | median time to converge | peak torque ratio (median / max) | other ends |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for error in (0, 10, 30):
        for payload in (0, 1, 3):
            cell = root / f"cell-e{error}-p{payload}" / "episodes.jsonl"
            if not cell.exists():
                continue
            for law, n, k, lo, hi, times, torque, ends in cell_rows(cell):
                time = f"{statistics.median(times):.1f} s" if times else "-"
                peak = f"{statistics.median(torque):.2f} / {max(torque):.2f}" if torque else "-"
                other = ", ".join(f"{kind} {count}" for kind, count in ends.most_common()) or "-"
                print(
                    f"| {error}% | {payload} kg | {law} | {n} | {100 * k / n:.1f}% | "
                    f"{100 * lo:.1f}-{100 * hi:.1f}% | {time} | {peak} | {other} |"
                )


if __name__ == "__main__":
    main()
