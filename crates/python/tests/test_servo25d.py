"""The Python package against the bench: the same scenarios, judge and files
as the `servo` command line (issue 22)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import servo25d
from servo25d import laws

KINEMATIC = {"mode": "kinematic"}
# Fields of a summary that time the run rather than describe it.
TIMING = ("teach_wall_time_s", "wall_time_s", "real_time_factor")


def untimed(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING}


@pytest.fixture(scope="module")
def kinematic() -> servo25d.Scenario:
    return servo25d.Scenario.load("default", set=KINEMATIC)


# --- scenarios -----------------------------------------------------------


def test_scenario_load_check_and_toml(kinematic: servo25d.Scenario) -> None:
    assert kinematic.name == "default"
    assert kinematic.overrides == ['mode="kinematic"']
    assert kinematic.controller == "robust"
    assert kinematic.check() == []
    text = kinematic.to_toml()
    assert 'mode = "kinematic"' in text
    # The lines of `servo run --set` are taken as they are.
    again = servo25d.Scenario.load("default", set=['mode="kinematic"'])
    assert again.to_toml() == text
    assert "default" in servo25d.shipped_scenarios()


def test_set_values_become_toml(kinematic: servo25d.Scenario) -> None:
    s = kinematic.with_overrides({"camera.noise_px": 0.0, "duration_s": 12, "camera.quantize": True})
    assert s.overrides[1:] == ["camera.noise_px=0.0", "duration_s=12", "camera.quantize=true"]
    assert s.duration_s == 12.0


@pytest.mark.parametrize(
    ("set_", "message"),
    [
        ({"camera.nosie_px": 0.0}, "unknown field `nosie_px`"),
        ({"camera.noise_px": float("nan")}, "noise_px"),
        ({"controller.k_v": -1.0}, "k_v"),
    ],
)
def test_bad_key_or_value_is_value_error_with_the_cli_message(
    servo_cli: str, set_: dict, message: str
) -> None:
    with pytest.raises(ValueError, match=message) as raised:
        servo25d.Scenario.load("default", set=set_)
    key, value = next(iter(set_.items()))
    # str() of these values is their TOML spelling (nan included).
    cli = subprocess.run(
        [servo_cli, "scenario", "check", "default", "--set", f"{key}={value}"],
        capture_output=True,
        text=True,
    )
    assert cli.returncode == 2
    assert str(raised.value) in cli.stderr


def test_a_set_value_that_is_no_toml_value_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="not a TOML value"):
        servo25d.Scenario.load("default", set={"duration_s": object()})


# --- runs ----------------------------------------------------------------


def test_run_gives_the_summary_of_servo_run_json(servo_cli: str, kinematic: servo25d.Scenario) -> None:
    summary = servo25d.run(kinematic)
    cli = subprocess.run(
        [servo_cli, "run", "default", "--json", "--set", 'mode="kinematic"'],
        capture_output=True,
        text=True,
        check=True,
    )
    assert summary["schema"] == servo25d.SUMMARY_SCHEMA
    assert untimed(summary) == untimed(json.loads(cli.stdout))
    assert summary["stop_reason"] == "converged" and summary["true_check"]["converged"]


def test_a_python_controller_that_calls_the_built_in_law_gives_its_summary(
    kinematic: servo25d.Scenario,
) -> None:
    law = laws.of(kinematic)
    seen: list = []

    def wrapped(m: servo25d.Measurement) -> np.ndarray:
        seen.append(m.time_s)
        return law(m)

    own = servo25d.run(kinematic)
    python = servo25d.run(kinematic, wrapped)
    assert python["controller"] == "wrapped"
    assert python["robust_law"] is None  # a given controller gets no law checks
    for key in ("stop_reason", "sim_time_s", "time_to_converge_s", "final_error", "true_check"):
        assert python[key] == own[key], key
    assert len(seen) > 100 and seen == sorted(seen)


def test_an_object_controller_is_named_by_its_name(kinematic: servo25d.Scenario) -> None:
    class Still:
        name = "still"

        def __call__(self, m: servo25d.Measurement) -> list:
            return [0.0] * 6

    summary = servo25d.run(kinematic.with_overrides({"duration_s": 1.0}), Still())
    assert summary["controller"] == "still"
    assert summary["stop_reason"] == "timeout"


def test_the_measurement_is_read_only_and_holds_what_a_controller_may_see(
    kinematic: servo25d.Scenario,
) -> None:
    frames: list = []

    def look(m: servo25d.Measurement) -> list:
        frames.append(m)
        return [0.0] * 6

    servo25d.run(kinematic.with_overrides({"duration_s": 0.1}), look)
    m = frames[0]
    n = len(m.ids)
    assert n >= 4 and m.valid
    assert m.pixels.shape == m.desired_pixels.shape == m.normalized.shape == (n, 2)
    assert m.alpha.shape == (n,) and np.all(m.alpha > 0)
    assert m.rotation.shape == m.flange_rotation.shape == (3, 3)
    np.testing.assert_allclose(m.rotation @ m.rotation.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.norm(m.normal) - 1.0) < 1e-12 and m.x_h.shape == (3,)
    assert m.camera_period_s == pytest.approx(kinematic.camera_period_s)
    with pytest.raises(ValueError, match="read-only"):
        m.pixels[0, 0] = 1.0
    names = {name for name in dir(m) if not name.startswith("_")}
    assert not names & {"true_pose", "camera_pose", "truth", "mount"}


def _fault(summary: dict) -> dict:
    assert summary["stop_reason"] == "fault", summary["stop_reason"]
    assert summary["fault"]["kind"] == "controller"
    return summary["fault"]


def test_a_controller_that_raises_is_a_controller_fault_with_its_traceback() -> None:
    def broken(m: servo25d.Measurement) -> list:
        raise RuntimeError("boom at the first frame")

    # Dynamic mode: the safe stop follows the fault.
    summary = servo25d.run(servo25d.Scenario.load("default"), broken)
    detail = _fault(summary)["detail"]
    assert "Traceback (most recent call last)" in detail
    assert "in broken" in detail and "RuntimeError: boom at the first frame" in detail
    assert summary["safe_stop"] is not None and summary["safe_stop"]["time_to_rest_s"] is not None


@pytest.mark.parametrize(
    ("answer", "message"),
    [
        ([float("nan")] * 6, "non-finite twist: component 0 is NaN"),
        (np.zeros(5), "shape [5]"),
        (np.zeros((6, 1)), "shape [6, 1]"),
        ([0.0] * 7, "7 numbers"),
        ("fast", "a twist is 6 numbers"),
        (None, "a twist is 6 numbers"),
    ],
)
def test_a_wrong_twist_is_a_clear_controller_fault(
    kinematic: servo25d.Scenario, answer: object, message: str
) -> None:
    detail = _fault(servo25d.run(kinematic, lambda m: answer))["detail"]
    assert message in detail


def test_a_controller_that_is_not_callable_is_refused(kinematic: servo25d.Scenario) -> None:
    with pytest.raises(TypeError, match="not callable"):
        servo25d.run(kinematic, 3)  # type: ignore[arg-type]


def _iterations_beside(call: Callable[[], object]) -> int:
    """How many times a Python thread ran while `call` ran in this one.

    The switch interval is raised to 100 s, so a thread that waits for the
    GIL gets it only when its holder lets it go by itself: a call that holds
    the GIL through its Rust leaves the counter at (nearly) nothing, one that
    releases it lets the counter run on the other core. The counter lets the
    GIL go every iteration (`sleep(0)` does), so the call takes it back at once.
    """
    done = threading.Event()
    counted = [0]

    def count() -> None:
        while not done.is_set():
            counted[0] += 1
            time.sleep(0)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(100.0)
    counter = threading.Thread(target=count)
    try:
        counter.start()
        time.sleep(0.05)
        before = counted[0]
        call()
        return counted[0] - before
    finally:
        done.set()
        counter.join()
        sys.setswitchinterval(interval)


def test_the_gil_is_released_while_rust_runs() -> None:
    scenario = servo25d.Scenario.load("default")  # dynamic: about 0.3 s of Rust
    # Held through the Rust, the counter measured 0; released, thousands.
    assert _iterations_beside(lambda: servo25d.run(scenario)) > 10


def test_the_gil_is_released_while_an_env_teaches_and_steps() -> None:
    env = servo25d.Env(servo25d.Scenario.load("default"))
    # The teach: about 70 ms of Rust in one call (held: 0, released: ~1300).
    assert _iterations_beside(env.reset) > 10
    zero = np.zeros(6)

    def steps() -> None:
        for _ in range(50):
            env.step(zero)

    # 50 camera periods, each a call that lets go of the GIL for its physics
    # and the next frame's perception (held: 0, released: ~400).
    assert _iterations_beside(steps) > 10


def test_laws_are_callable_and_validate() -> None:
    classic = laws.Law(
        servo25d.Scenario.load(
            "default", set={"controller.name": "classic", "controller.z_guess_m": 0.45}
        )
    )
    assert classic.name == "classic-2.5d"
    assert isinstance(classic.validate(), list)
    assert set(laws.law_names()) == {"robust", "classic", "ibvs", "pbvs"}


INTERRUPTED = textwrap.dedent(
    """
    import sys
    import servo25d
    scenario = servo25d.Scenario.load(
        "default", set={"duration_s": 3600, "stop.hold_s": 3600, "stop.hold_max_s": 3600})
    try:
        servo25d.run(scenario, rrd=sys.argv[1])
    except KeyboardInterrupt:
        print("KeyboardInterrupt")
        sys.exit(0)
    print("no interrupt")
    sys.exit(1)
    """
)


def test_ctrl_c_leaves_a_valid_recording_and_raises_keyboard_interrupt(
    tmp_path: Path, rerun_cli: str
) -> None:
    rrd = tmp_path / "interrupted.rrd"
    child = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED, str(rrd)], stdout=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not rrd.exists() or rrd.stat().st_size < 65536):
        time.sleep(0.1)
    child.send_signal(signal.SIGINT)
    out, _ = child.communicate(timeout=120)
    assert child.returncode == 0 and out.strip() == "KeyboardInterrupt", out
    subprocess.run([rerun_cli, "rrd", "verify", str(rrd)], check=True)


# --- stepping ------------------------------------------------------------


def test_env_steps_a_run_to_the_verdict_of_run(kinematic: servo25d.Scenario) -> None:
    env = servo25d.Env(kinematic)
    law = laws.of(kinematic)
    frame = env.reset()
    assert env.running and env.desired_pixels.shape == (env.feature_count, 2)
    steps = 0
    while True:
        m = frame["measurement"]
        frame, event = env.step(law(m) if m is not None else np.zeros(6))
        steps += 1
        if event["stopped"]:
            break
    own = servo25d.run(kinematic)
    summary = event["summary"]
    assert event["stop_reason"] == "converged"
    for key in ("stop_reason", "sim_time_s", "final_error", "true_check"):
        assert summary[key] == own[key], key
    assert event["true_error"]["translation_m"] < 1e-3
    assert not env.running
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6))


def test_env_reset_with_a_seed_is_reproducible(kinematic: servo25d.Scenario) -> None:
    env = servo25d.Env(kinematic)
    a = env.reset(seed=5)["measurement"].pixels.copy()
    b = env.reset(seed=6)["measurement"].pixels.copy()
    c = env.reset(seed=5)["measurement"].pixels.copy()
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a, b)  # default has pixel noise


def test_gymnasium_env_passes_check_env() -> None:
    gymnasium = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    import servo25d.gym

    env = servo25d.gym.ServoEnv("default", set={"mode": "kinematic", "duration_s": 2.0})
    check_env(env, skip_render_check=True)
    observation, info = env.reset(seed=3)
    assert env.observation_space.contains(observation)
    total, done = 0.0, False
    while not done:
        observation, reward, terminated, truncated, info = env.step(np.zeros(6))
        total += reward
        done = terminated or truncated
    assert truncated and not terminated and info["stop_reason"] == "timeout"
    assert "true_error" in info and info["summary"]["stop_reason"] == "timeout"
    assert total < 0
    assert isinstance(gymnasium.Env, type)


def test_gymnasium_rendered_observation_has_the_image() -> None:
    pytest.importorskip("gymnasium")
    import servo25d.gym

    env = servo25d.gym.ServoEnv("rendered", set={"duration_s": 0.5})
    observation, _ = env.reset(seed=1)
    height, width = env.observation_space["image"].shape[:2]
    assert observation["image"].shape == (height, width, 3) and observation["image"].dtype == np.uint8
    assert observation["image"].max() > observation["image"].min()
    assert env.observation_space.contains(observation)


def test_the_reward_is_replaceable() -> None:
    pytest.importorskip("gymnasium")
    import servo25d.gym

    env = servo25d.gym.ServoEnv(
        "default", set={"mode": "kinematic", "duration_s": 0.2}, reward=lambda o, e: 7.0
    )
    env.reset()
    assert env.step(np.zeros(6))[1] == 7.0


def test_the_default_reward_never_pays_for_a_fault() -> None:
    pytest.importorskip("gymnasium")
    from servo25d.gym import feature_error_reward

    def observed(error_px: float) -> dict:
        return {
            "measured": np.ones(1),
            "seen": np.ones(4),
            "feature_error": np.tile([error_px, 0.0], (4, 1)),
        }

    running = {"stop_reason": None, "frames_left": 30}
    assert feature_error_reward(observed(100.0), running) == pytest.approx(-0.5)
    # Bounded, a far start costing less a frame than a lost one, yet graded.
    far, farther = feature_error_reward(observed(500.0), running), feature_error_reward(observed(900.0), running)
    assert -1.0 < farther < far < -0.5
    lost = {"measured": np.zeros(1), "seen": np.zeros(4), "feature_error": np.zeros((4, 2))}
    assert feature_error_reward(lost, running) == -1.0
    for frames_left in (0, 1, 30, 1000):
        fault = {"stop_reason": "fault", "frames_left": frames_left}
        # Servoing on costs at most -1 now and -1 for every frame left.
        assert feature_error_reward(observed(0.0), fault) < -1.0 - frames_left


def test_frames_left_counts_down_to_the_duration() -> None:
    pytest.importorskip("gymnasium")
    import servo25d.gym

    env = servo25d.gym.ServoEnv("default", set={"mode": "kinematic", "duration_s": 0.5})
    env.reset(seed=2)
    left = []
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(6))
        left.append(info["frames_left"])
        if terminated or truncated:
            break
    assert left == list(range(len(left) - 1, -1, -1))
    # A fault says what it forfeited, and the default reward charges it.
    env.reset(seed=2)
    push = np.asarray(env.action_space.high)
    while True:
        _, reward, terminated, truncated, info = env.step(push)
        if terminated or truncated:
            break
    assert info["stop_reason"] == "fault" and info["frames_left"] > 0, info
    assert reward < -10.0 - info["frames_left"]


# --- sweeps --------------------------------------------------------------

SWEEP = dict(
    set=['mode="kinematic"', "duration_s=2.0", "teach_frames=10"],
    vary=["mount=rotation(0,60)"],
    controllers=["robust", "ibvs,controller.z_guess_m=0.45"],
)


def test_sweep_writes_what_servo_sweep_writes_and_reads_back(tmp_path: Path, servo_cli: str) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    calls: list = []
    outcome = servo25d.sweep(
        "default", 3, tmp_path / "py", seed=4, progress=lambda *a: calls.append(a), **SWEEP
    )
    assert outcome["complete"] and outcome["finished"] == 6 and outcome["fresh"] == 6
    assert sorted(c[0] for c in calls) == list(range(1, 7)) and all(c[1] == 6 for c in calls)
    table = servo25d.read_sweep(tmp_path / "py")
    assert table.equals(pq.read_table(tmp_path / "py" / "episodes.parquet"))
    assert sorted(table.column("id").to_pylist()) == list(range(6))
    cli = [servo_cli, "sweep", "default", "--runs", "3", "--seed", "4", "--out", str(tmp_path / "cli")]
    for flag, values in (("--set", SWEEP["set"]), ("--vary", SWEEP["vary"]), ("--controller", SWEEP["controllers"])):
        for value in values:
            cli += [flag, value]
    subprocess.run(cli, check=True, capture_output=True)
    theirs = pq.read_table(tmp_path / "cli" / "episodes.parquet").sort_by("id")
    ours = table.sort_by("id")
    assert ours.schema == theirs.schema
    untimed_columns = [c for c in ours.column_names if c not in TIMING]
    assert ours.select(untimed_columns).equals(theirs.select(untimed_columns))
    # Resumed: nothing left to run.
    again = servo25d.sweep("default", 3, tmp_path / "py", seed=4, progress=False, **SWEEP)
    assert again["fresh"] == 0 and again["earlier"] == 6


def test_a_sweep_with_another_manifest_is_refused(tmp_path: Path) -> None:
    servo25d.sweep("default", 1, tmp_path, progress=False, **SWEEP)
    with pytest.raises(ValueError, match="sweep"):
        servo25d.sweep("default", 1, tmp_path, seed=99, progress=False, **SWEEP)


# --- examples ------------------------------------------------------------


@pytest.mark.parametrize("example", ["ibvs.py", "classic.py"])
def test_examples_converge(root: Path, example: str) -> None:
    run = subprocess.run(
        [sys.executable, str(root / "examples" / "python" / example)], capture_output=True, text=True
    )
    assert run.returncode == 0, run.stdout + run.stderr
    if example == "classic.py":
        assert run.stdout.strip().endswith("equal")


def test_a_sweep_runs_a_python_controller_beside_the_built_in_laws(
    tmp_path: Path, servo_cli: str, rerun_cli: str
) -> None:
    base = servo25d.Scenario.load("default", set=SWEEP["set"])
    robust = laws.of(base)
    controllers = ["robust", ("mine", lambda m: robust(m))]
    outcome = servo25d.sweep(
        "default", 3, tmp_path, seed=4, set=SWEEP["set"], vary=SWEEP["vary"],
        controllers=controllers, progress=False, record=[1, 2],
    )
    assert outcome["complete"] and outcome["finished"] == 6
    # Recorded as any episode: the Python controller's (1) and a built-in law's (2).
    episodes = {
        e["id"]: e for e in map(json.loads, (tmp_path / "episodes.jsonl").read_text().splitlines())
    }
    for id_ in (1, 2):
        rrd = tmp_path / "rrd" / f"episode-{id_}.rrd"
        assert episodes[id_]["summary"]["recording"] == str(rrd)
        subprocess.run([rerun_cli, "rrd", "verify", str(rrd)], check=True)
    assert episodes[0]["summary"]["recording"] is None
    rows = servo25d.read_sweep(tmp_path).sort_by("id").to_pylist()
    assert [r["controller"] for r in rows] == ["robust", "mine"] * 3
    # The same law, from Python: each case's two episodes agree.
    for own, mine in zip(rows[0::2], rows[1::2]):
        for key in ("stop_reason", "sim_time_s", "final_error_window_m", "mount.angle_deg"):
            assert own[key] == mine[key], key
    manifest = json.loads((tmp_path / "sweep.json").read_text())
    assert manifest["controllers"] == ["robust", "mine:python"]
    # The command line has no Python controller to give: a clear refusal.
    cli = subprocess.run(
        [servo_cli, "sweep", "default", "--runs", "1", "--out", str(tmp_path / "cli"),
         "--controller", "mine:python"],
        capture_output=True, text=True,
    )
    assert cli.returncode != 0 and "servo25d.sweep" in cli.stderr, cli.stderr


def test_gymnasium_resets_draw_run_seeds_from_the_env_seed() -> None:
    pytest.importorskip("gymnasium")
    import servo25d.gym

    env = servo25d.gym.ServoEnv("default", set={"mode": "kinematic", "duration_s": 1.0})
    first = env.reset(seed=11)[0]["feature_error"].copy()
    second = env.reset()[0]["feature_error"].copy()
    again = env.reset(seed=11)[0]["feature_error"].copy()
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, second)  # pixel noise of another run seed
