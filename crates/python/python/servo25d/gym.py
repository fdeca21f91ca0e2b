"""A Gymnasium environment over :class:`servo25d.Env`: one camera frame a
step, the action a twist, the verdict the bench's own.

    >>> import servo25d.gym
    >>> env = servo25d.gym.ServoEnv("default")
    >>> observation, info = env.reset(seed=1)

Observation (a ``Dict`` of float64 arrays, N the target's features):

- ``feature_error``: (N, 2) current minus desired pixel of each feature, 0
  where the feature is not seen;
- ``seen``: (N,) 1 where the feature is measured this frame, else 0;
- ``rotation``: (3, 3) the homography's R; ``x_h``: (3,); ``normal``: (3,);
- ``alpha``: (N,) the depth ratios (0 where not seen);
- ``measured``: (1,) 1 when the frame has a measurement (not dropped or
  rejected); the other entries are 0 when it does not;
- ``image``: (H, W, 3) uint8, the rendered frame, only when
  ``camera.features = "rendered"``.

Action: the twist ``[v_e, w_e]`` (base frame, m/s and rad/s), clipped to
``max_twist``.

Reward: ``reward(observation, event)``, replaceable; the default
:func:`feature_error_reward` is ``-e / (e + 100 px)``, ``e`` the mean pixel
error over the seen features (within (-1, 0], -0.5 at 100 px, and it still
falls with the error far from the goal), -1 on a frame without a
measurement; a stop by a fault costs 10 more plus 1 for each frame
the run had left (``event["frames_left"]``), so that no fault pays better than
servoing on to the end. It reads only what the controller measures (the
images, the time).

``terminated`` is the bench's verdict (converged, or stopped by a fault),
``truncated`` the duration spent; ``info`` holds the true pose error
(``true_error``), the stop reason, the fault and at the end the run's
summary, for evaluation only.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional, Sequence, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import spaces

from . import Env, Scenario

__all__ = ["ServoEnv", "feature_error_reward"]

Reward = Callable[[Dict[str, np.ndarray], Dict[str, Any]], float]

#: Twist bounds of the default action space: 0.2 m/s, 1 rad/s.
DEFAULT_MAX_TWIST = (0.2, 0.2, 0.2, 1.0, 1.0, 1.0)


def feature_error_reward(observation: Dict[str, np.ndarray], event: Dict[str, Any]) -> float:
    """``-e / (e + 100)``, ``e`` the mean pixel error of the seen features; -1
    on a frame without a measurement; a fault costs 10 more plus 1 a frame
    left, more than any way of servoing on could."""
    if observation["measured"][0] > 0:
        seen = observation["seen"] > 0
        errors = np.linalg.norm(observation["feature_error"][seen], axis=1)
        mean = float(errors.mean()) if errors.size else None
        reward = -mean / (mean + 100.0) if mean is not None else -1.0
    else:
        reward = -1.0
    if event.get("stop_reason") == "fault":
        reward -= 10.0 + float(event.get("frames_left", 0))
    return reward


class ServoEnv(gymnasium.Env):
    """The bench as a Gymnasium environment (see the module's docstring)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        scenario: Union[Scenario, str] = "default",
        *,
        set: Optional[Dict[str, Any]] = None,
        reward: Optional[Reward] = None,
        max_twist: Sequence[float] = DEFAULT_MAX_TWIST,
        render_mode: Optional[str] = None,
    ) -> None:
        if isinstance(scenario, str):
            scenario = Scenario.load(scenario, set=set)
        elif set is not None:
            scenario = scenario.with_overrides(set)
        self.scenario = scenario
        self.render_mode = render_mode
        self._env = Env(scenario)
        self._reward = reward if reward is not None else feature_error_reward
        self._n = self._env.feature_count
        self._image_shape = self._env.image_shape
        inf = np.inf
        entries: Dict[str, spaces.Space] = {
            "feature_error": spaces.Box(-inf, inf, (self._n, 2), np.float64),
            "seen": spaces.Box(0.0, 1.0, (self._n,), np.float64),
            "rotation": spaces.Box(-inf, inf, (3, 3), np.float64),
            "x_h": spaces.Box(-inf, inf, (3,), np.float64),
            "normal": spaces.Box(-inf, inf, (3,), np.float64),
            "alpha": spaces.Box(0.0, inf, (self._n,), np.float64),
            "measured": spaces.Box(0.0, 1.0, (1,), np.float64),
        }
        if self._image_shape is not None:
            height, width = self._image_shape
            entries["image"] = spaces.Box(0, 255, (height, width, 3), np.uint8)
        self.observation_space = spaces.Dict(entries)
        bound = np.asarray(max_twist, dtype=np.float64)
        if bound.shape != (6,) or not np.all(np.isfinite(bound)) or np.any(bound <= 0):
            raise ValueError(f"max_twist: 6 finite positive bounds [v, w], got {list(max_twist)}")
        self.action_space: spaces.Box = spaces.Box(-bound, bound, (6,), np.float64)
        self._last_image: Optional[np.ndarray] = None

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[Dict[str, np.ndarray], Dict[str, Any]]:
        """Starts a run. ``seed`` seeds the environment's generator, which
        draws the run's seed (every random stream of the run): the same seed
        gives the same run, and resets without one continue the sequence."""
        super().reset(seed=seed)
        frame = self._env.reset(seed=int(self.np_random.integers(0, 2**53)))
        return self._observe(frame), {"time_s": frame["time_s"]}

    def step(
        self, action: np.ndarray
    ) -> Tuple[Dict[str, np.ndarray], float, bool, bool, Dict[str, Any]]:
        twist = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        frame, event = self._env.step(twist)
        observation = self._observe(frame)
        reward = float(self._reward(observation, event))
        reason = event["stop_reason"]
        terminated = reason in ("converged", "fault")
        truncated = reason in ("timeout", "interrupted")
        info = {key: value for key, value in event.items() if key != "stopped"}
        return observation, reward, terminated, truncated, info

    def render(self) -> Optional[np.ndarray]:
        """The last rendered frame (rendered feature mode), else None."""
        return self._last_image

    def _observe(self, frame: Dict[str, Any]) -> Dict[str, np.ndarray]:
        n = self._n
        observation = {
            "feature_error": np.zeros((n, 2)),
            "seen": np.zeros(n),
            "rotation": np.zeros((3, 3)),
            "x_h": np.zeros(3),
            "normal": np.zeros(3),
            "alpha": np.zeros(n),
            "measured": np.zeros(1),
        }
        measurement = frame["measurement"]
        if measurement is not None:
            rows = measurement.ids.astype(np.intp)
            observation["feature_error"][rows] = measurement.pixels - measurement.desired_pixels
            observation["seen"][rows] = 1.0
            observation["alpha"][rows] = measurement.alpha
            observation["rotation"] = np.array(measurement.rotation)
            observation["x_h"] = np.array(measurement.x_h)
            observation["normal"] = np.array(measurement.normal)
            observation["measured"][0] = 1.0
        if self._image_shape is not None:
            image = frame["image"]
            if image is None:
                image = np.zeros((*self._image_shape, 3), dtype=np.uint8)
            self._last_image = image
            observation["image"] = image
        return observation
