#!/usr/bin/env python3
"""Tests of tools/map-targets.py on small synthetic sweeps in a temporary
directory (standard library only): `python3 tools/test_map_targets.py`.

MAP_TARGETS=path/to/a/copy.py runs them against another copy of the script
(how each test was seen to fail with its logic broken)."""

import importlib.util
import io
import json
import math
import os
import sys
import tempfile
import unittest
from contextlib import redirect_stdout

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.environ.get("MAP_TARGETS", os.path.join(HERE, "map-targets.py"))
_spec = importlib.util.spec_from_file_location("map_targets", SCRIPT)
mt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mt)

CONTROLLERS = [
    "robust-certified",
    "robust-certified-45",
    "robust-45-tuned",
    "classic-tuned",
    "ibvs-tuned",
    "pbvs-tuned",
]


def record(case, controller, angle, declared=True, truly=True, fault=None, ik_scaled=0, ratio=1.0):
    """One line of episodes.jsonl, with only what the targets read."""
    return {
        "id": case * len(CONTROLLERS) + CONTROLLERS.index(controller),
        "case": case,
        "controller": controller,
        "params": {"mount.angle_deg": angle},
        "summary": {
            "stop_reason": "converged" if declared else ("fault" if fault else "timeout"),
            "time_to_converge_s": 10.0 + case if declared else None,
            "true_check": {"converged": truly, "declared_but_wrong": declared and not truly},
            "fault": fault,
            "actuation": {"ticks": 100, "ik_scaled_ticks": ik_scaled},
            "robust_law": {"envelope": {"worst_ratio_above_floor": ratio}},
        },
    }


def write_sweep(root, name, records):
    path = os.path.join(root, name)
    os.makedirs(path)
    with open(os.path.join(path, "episodes.jsonl"), "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
    return path


def every_law(case, angle, **overrides):
    """The case for every controller, `overrides` per controller name."""
    return [record(case, c, angle, **overrides.get(c, {})) for c in CONTROLLERS]


def report(map_31, map_125):
    out = io.StringIO()
    argv = sys.argv
    sys.argv = ["map-targets.py", map_31, map_125]
    try:
        with redirect_stdout(out):
            mt.main()
    finally:
        sys.argv = argv
    return out.getvalue()


def line_of(text, start):
    return next(l for l in text.splitlines() if l.startswith(start))


class Statistics(unittest.TestCase):
    def test_wilson_matches_a_known_interval(self):
        # 10 of 1000 by hand: centre (0.01 + z^2 / 2000) / (1 + z^2 / 1000),
        # half width z sqrt(0.01 0.99 / 1000 + z^2 / 4e6) / (1 + z^2 / 1000).
        low, high = mt.wilson(10, 1000)
        self.assertAlmostEqual(low, 0.0054408, places=6)
        self.assertAlmostEqual(high, 0.0183096, places=6)
        # None of 100 still leaves 3.7%: the 2% bound needs some 200 runs.
        self.assertAlmostEqual(mt.wilson(0, 100)[1], 0.036995, places=5)

    def test_mcnemar_is_twice_the_binomial_tail(self):
        self.assertAlmostEqual(mt.mcnemar_p(1, 9), 22 / 1024, places=15)
        self.assertEqual(mt.mcnemar_p(0, 0), 1.0)


class Targets(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.root = self.dir.name

    def tearDown(self):
        self.dir.cleanup()

    def test_a_partial_sweep_is_judged_on_the_cases_every_controller_finished(self):
        records = every_law(0, 10.0) + every_law(1, 20.0)
        # Case 2 finished for one controller only: it is left out.
        records.append(record(2, "robust-45-tuned", 30.0, declared=False, truly=True))
        sweep = write_sweep(self.root, "31", records)
        runs = mt.load(sweep)
        self.assertEqual({len(v) for v in runs.values()}, {2})

    def test_the_honest_rule_counts_the_gap_and_the_wrong_declarations(self):
        records = []
        for case in range(1000):
            records += every_law(
                case,
                10.0,
                **{
                    # 30 truly converged but undeclared: -3 points, not met.
                    "classic-tuned": {"declared": False, "truly": True} if case < 30 else {},
                    # 11 declared but wrong: 1.1%, over 1% though the Wilson
                    # upper bound (1.96%) is within 2%: not met.
                    "ibvs-tuned": {"declared": True, "truly": False} if case < 11 else {},
                    # 10 undeclared: -1 point, met.
                    "pbvs-tuned": {"declared": False, "truly": True} if case < 10 else {},
                },
            )
        text = report(write_sweep(self.root, "31", records), write_sweep(self.root, "125", records))
        classic = line_of(text, "| classic-tuned |")
        self.assertIn("| -3.0 |", classic)
        self.assertIn("**not met**", classic)
        ibvs = line_of(text, "| ibvs-tuned |")
        self.assertIn("| 11 (1.96%) |", ibvs)
        self.assertIn("**not met**", ibvs)
        self.assertIn("**met**", line_of(text, "| pbvs-tuned |"))
        self.assertIn("**met**", line_of(text, "| robust-45-tuned |"))

    def test_the_actuator_targets_read_the_certified_runs_within_the_bound(self):
        records = []
        for case in range(200):
            angle = 30.0 if case < 100 else 60.0
            overrides = {}
            if case == 0:
                # A plate lost at the start is the case's, not the law's.
                lost_at_start = {"declared": False, "truly": False,
                                 "fault": {"kind": "features_lost", "time_s": 0.0}}
                overrides = {c: lost_at_start for c in CONTROLLERS}
            elif case in (1, 2):
                # Lost after the start, within the bound: 2 of 100, over 1%.
                overrides = {"robust-certified-45": {"declared": False, "truly": False,
                                                     "fault": {"kind": "features_lost", "time_s": 3.0}}}
            elif case == 3:
                overrides = {"robust-certified-45": {"ik_scaled": 5, "ratio": 1.001}}
            records += every_law(case, angle, **overrides)
        text = report(write_sweep(self.root, "31", records), write_sweep(self.root, "125", records))
        section = text.split("### 31.25 Hz", 2)[2]
        lost = line_of(section, "- plate lost after the start, certified gains at 45 deg")
        self.assertIn("2/100", lost)
        self.assertIn("**not met**", lost)
        # Within the bound the certified gains converge on 97 of 100 against
        # robust-45's 99: -2 points, met.
        rate = line_of(section, "- certified gains at 45 deg, R_off <= 45 deg, against robust-45 tuned")
        self.assertIn("97/100", rate)
        self.assertIn("99/100", rate)
        self.assertIn("**met**", rate)
        ik = line_of(section, "- IK rate scale 1 on at least 99% of the ticks, certified gains at 45 deg")
        self.assertIn("99/100", ik)
        self.assertIn("**met**", ik)
        envelope = line_of(section, "- V(t) at most its envelope above the noise floor, certified gains at 45 deg")
        self.assertIn("99/100", envelope)
        self.assertIn("**met**", envelope)


if __name__ == "__main__":
    unittest.main()
