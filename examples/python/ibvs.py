"""Image-based visual servoing in ten lines of numpy, judged by the bench:
v = -lambda L^+ (s - s*) on every seen point, depths from the homography's
depth ratios and a guessed desired depth, the mount taken as identity.

    python examples/python/ibvs.py [SCENARIO]

Exits 0 when the run converges (the bench's measured verdict) and prints
the truth's verdict beside it.
"""

from __future__ import annotations

import sys

import numpy as np

import servo25d

GAIN, Z_GUESS_M = 0.5, 0.45


def ibvs(m: servo25d.Measurement) -> np.ndarray:
    """The twist [v_e, w_e] of IBVS with the interaction at the current points."""
    x, y = m.normalized[:, 0], m.normalized[:, 1]
    z = Z_GUESS_M / m.alpha  # z_i = z_i* / alpha_i, with z_i* guessed
    rows = []
    for xi, yi, zi in zip(x, y, z):
        rows.append([-1 / zi, 0, xi / zi, xi * yi, -(1 + xi * xi), yi])
        rows.append([0, -1 / zi, yi / zi, 1 + yi * yi, -xi * yi, -xi])
    error = (m.normalized - m.desired_normalized).reshape(-1)
    twist_c = -GAIN * np.linalg.pinv(np.array(rows)) @ error
    r0 = m.flange_rotation
    return np.concatenate([r0 @ twist_c[:3], r0 @ twist_c[3:]])


def main() -> int:
    scenario = servo25d.Scenario.load(sys.argv[1] if len(sys.argv) > 1 else "default")
    summary = servo25d.run(scenario, ibvs)
    e, truth = summary["final_error"], summary["true_check"]
    print(
        f"ibvs on {summary['scenario']}: {summary['stop_reason']} at {summary['sim_time_s']:.2f} s, "
        f"final error {e['translation_m'] * 1e3:.3f} mm {e['rotation_deg']:.3f} deg; "
        f"truth: {'within' if truth['converged'] else 'NOT within'} tolerance"
    )
    return 0 if summary["converged"] else 1


if __name__ == "__main__":
    sys.exit(main())
