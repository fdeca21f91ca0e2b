"""Classic 2.5D visual servoing in numpy, a port of the bench's Rust `classic`
law (crates/control/src/baselines.rs), run on the same scenario as the Rust
law: the two summaries must agree (final error to 1e-9 relative, the same
stop time), which checks the Python path end to end.

    python examples/python/classic.py [SCENARIO]
"""

from __future__ import annotations

import sys
from typing import Dict, Union

import numpy as np

import servo25d

K_V, K_W, Z_GUESS_M = 0.3, 0.3, 0.45
CLASSIC: Dict[str, Union[str, float]] = {
    "controller.name": "classic",
    "controller.k_v": K_V,
    "controller.k_w": K_W,
    "controller.z_guess_m": Z_GUESS_M,
}


def log_rotation(r: np.ndarray) -> np.ndarray:
    """u theta of a rotation matrix (eq. 17), through Shepperd's quaternion."""
    t = np.trace(r)
    m00, m11, m22 = r[0, 0], r[1, 1], r[2, 2]
    if t >= m00 and t >= m11 and t >= m22:
        s = 2.0 * np.sqrt(1.0 + t)
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * np.sqrt(1.0 + m00 - m11 - m22)
        q = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
    elif m11 >= m22:
        s = 2.0 * np.sqrt(1.0 - m00 + m11 - m22)
        q = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
    else:
        s = 2.0 * np.sqrt(1.0 - m00 - m11 + m22)
        q = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    norm = np.sqrt(sum(c * c for c in q))
    w, v = q[0] / norm, np.array(q[1:]) / norm
    if w < 0.0:
        w, v = -w, -v
    s = np.sqrt(v @ v)
    if s < 1e-8 * w:
        x2 = (s / w) ** 2
        return v * (2.0 / w * (1.0 - x2 / 3.0))
    return v * (2.0 * np.arctan2(s, w) / s)


class Classic25D:
    """v_c = (z1 / alpha_1) L_v^-1 (k_v e_v + L_vw w_c), w_c = k_w e_w
    (eqs. 17-31 with a guessed depth z1 of the reference point)."""

    name = "classic-python"

    def __init__(self, k_v: float, k_w: float, z1_guess_m: float) -> None:
        self.k_v, self.k_w, self.z1 = k_v, k_w, z1_guess_m

    def __call__(self, m: servo25d.Measurement) -> np.ndarray:
        # O_1: the feature whose desired point is nearest the principal point, lowest id on ties.
        order = np.lexsort((m.ids, np.sum(m.desired_normalized**2, axis=1)))
        i = order[0]
        x, y = m.normalized[i]
        xs, ys = m.desired_normalized[i]
        alpha = m.alpha[i]
        e_w = log_rotation(m.rotation)
        e_v = np.array([x - xs, y - ys, -np.log(alpha)])
        l_v_inv = np.array([[1.0, 0.0, x], [0.0, 1.0, y], [0.0, 0.0, 1.0]])
        l_vw = np.array([[x * y, -1.0 - x * x, y], [1.0 + y * y, -x * y, -x], [-y, x, 0.0]])
        w_c = self.k_w * e_w
        v_c = (self.z1 / alpha) * (l_v_inv @ (self.k_v * e_v + l_vw @ w_c))
        r0 = m.flange_rotation
        return np.concatenate([r0 @ v_c, r0 @ w_c])


def main() -> int:
    scenario = servo25d.Scenario.load(sys.argv[1] if len(sys.argv) > 1 else "default", set=CLASSIC)
    rust = servo25d.run(scenario)
    python = servo25d.run(scenario, Classic25D(K_V, K_W, Z_GUESS_M))
    for label, s in (("rust classic", rust), ("python port", python)):
        e = s["final_error"]
        print(
            f"{label:13s} {s['stop_reason']} at {s['sim_time_s']:.3f} s: "
            f"{e['translation_m'] * 1e3:.6f} mm, {e['rotation_deg']:.6f} deg"
        )
    same_stop = (rust["stop_reason"], rust["sim_time_s"]) == (python["stop_reason"], python["sim_time_s"])
    close = all(
        np.isclose(python["final_error"][k], rust["final_error"][k], rtol=1e-9, atol=0.0)
        for k in ("translation_m", "rotation_deg")
    )
    print("equal" if same_stop and close else "DIFFERENT")
    return 0 if same_stop and close and rust["stop_reason"] == "converged" else 1


if __name__ == "__main__":
    sys.exit(main())
