"""``pianoverse/Piano-v0``: the RP1M piano task as a gymnasium env with LeRobot's observation keys.

* Observation: ``{"agent_pos": (76,), "environment_state": (1068,)}`` float32, laid out by
  :mod:`pianoverse.env.layout` (concatenated, the 1144-d RP1M observation).
* Action: ``Box([-1, 1]^39)``, rescaled linearly to the dm_control action spec (joint-target ranges, sustain
  in [0, 1]) and clipped, as robopianist-rl's ``CanonicalSpecWrapper(clip=True)`` does.
* Episode: the song (segment) after trim / stretch / buffer sets the length (``terminated`` at its end);
  ``options.max_episode_steps`` (RP1M: 550) caps it (``truncated``). ``max_episode_steps`` is the smaller one.
* ``info`` every step: the unweighted reward terms ``r_ot, r_press, r_sustain, r_collision, r_energy``,
  ``ot_assignment`` ((10,) key per finger, -1 idle), ``key_activation`` (88,), ``goal_keys`` (88,),
  ``sustain_activation``, ``goal_sustain``, ``key_downs`` ((n, 2) [time s, key] of the keys that went down
  during the step, at physics-substep resolution, for the onset metric). On the last step also ``episode_metrics`` (see
  :mod:`pianoverse.metrics`) and ``is_success = f1 >= options.success_f1``; ``is_success`` is False before.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pianoverse.env import layout
from pianoverse.env.options import EnvOptions
from pianoverse.metrics import RolloutRecorder

DEFAULT_TASK = "robopianist/TwinkleTwinkleRousseau"

# robopianist observable names -> our blocks, in layout order (fingertips rh then lh, then the joints).
_AGENT_KEYS = (
    "rh_shadow_hand/fingertip_positions",
    "lh_shadow_hand/fingertip_positions",
    "rh_shadow_hand/joints_pos",
    "lh_shadow_hand/joints_pos",
)
_ENV_KEYS = ("goal", "piano/state", "piano/sustain_state")


def _compiled_once_environment(task: Any, seed: int | None) -> Any:
    """The dm_control environment of ``task``, with its MJCF compiled once, in the constructor.

    ``mujoco_utils.composer_utils.Environment(recompile_physics=False)`` compiles the MJCF in ``__init__`` and
    again on the first reset, then never. Nothing in this task changes the MJCF at episode start (no
    ``initialize_episode_mjcf`` hook in robopianist, dm_control's entities or ``PianoverseTask``), so the second
    compile rebuilds the same model, a cost every env build would pay (docs/results/env.md).
    """
    from mujoco_utils import composer_utils

    env = composer_utils.Environment(
        task=task,
        random_state=seed,
        strip_singleton_obs_buffer_dim=True,
        recompile_physics=False,
        legacy_step=True,
    )
    env._physics_recompiled_once = True  # the flag mujoco_utils sets after its first-reset compile
    return env


class PianoEnv(gym.Env):
    """Two Shadow hands, one song segment; see the module docstring for spaces, episode and info."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": layout.CONTROL_HZ}

    def __init__(
        self,
        task: str = DEFAULT_TASK,
        options: EnvOptions | dict[str, Any] | None = None,
        render_mode: str | None = "rgb_array",
        seed: int | None = None,
        **option_overrides: Any,
    ) -> None:
        from pianoverse.env import songs
        from pianoverse.env.task import PianoverseTask

        base = options.to_dict() if isinstance(options, EnvOptions) else dict(options or {})
        self.options = EnvOptions.from_dict({**base, **option_overrides})
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.render_mode = render_mode

        song = songs.resolve(task)
        self.task = song.task
        self.task_description = song.description
        midi = song.midi.stretch(self.options.stretch).transpose(self.options.shift)
        self.piano_task = PianoverseTask(midi, self.options)
        self._dm_env = _compiled_once_environment(self.piano_task, seed)
        if self.piano_task.n_song_steps == 0:
            raise ValueError(f"task {task!r} has no notes left after trim / stretch")

        spec = self._dm_env.action_spec()
        self._act_low = np.asarray(spec.minimum, dtype=np.float64)
        self._act_scale = 0.5 * (np.asarray(spec.maximum, dtype=np.float64) - self._act_low)
        self.action_space = spaces.Box(-1.0, 1.0, shape=spec.shape, dtype=np.float32)

        obs_spec = self._dm_env.observation_spec()
        n_agent = sum(int(np.prod(obs_spec[k].shape)) for k in _AGENT_KEYS)
        n_env = sum(int(np.prod(obs_spec[k].shape)) for k in _ENV_KEYS)
        if self.options.is_rp1m_layout:
            check_layout({k: obs_spec[k].shape for k in _AGENT_KEYS + _ENV_KEYS}, spec.shape)
        self.observation_space = spaces.Dict(
            {
                layout.AGENT_POS.key: spaces.Box(-np.inf, np.inf, shape=(n_agent,), dtype=np.float32),
                layout.ENVIRONMENT_STATE.key: spaces.Box(0.0, 1.0, shape=(n_env,), dtype=np.float32),
            }
        )
        self._recorder = RolloutRecorder(dt=self.options.control_timestep)
        self._t = 0
        self._done = True
        self._closed = False

    # gymnasium API.

    @property
    def max_episode_steps(self) -> int:
        return min(self.piano_task.n_song_steps, self.options.max_episode_steps)

    @property
    def _max_episode_steps(self) -> int:  # what lerobot-eval's rollout() reads when there is no TimeLimit
        return self.max_episode_steps

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._dm_env.random_state.seed(seed)
        ts = self._dm_env.reset()
        self._recorder.reset(self.piano_task.score_onsets())
        self._t = 0
        self._done = False
        return self._flatten(ts.observation), {"task": self.task}

    def step(self, action: np.ndarray):
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        ts = self._dm_env.step(self.to_dm_action(action))
        self._t += 1
        info = self._step_info()
        self._recorder.add_info(info)
        terminated = bool(ts.last())
        truncated = not terminated and self._t >= self.options.max_episode_steps
        self._done = terminated or truncated
        if self._done:
            metrics = self._recorder.compute()
            info["episode_metrics"] = metrics
            info["is_success"] = bool(metrics["f1"] >= self.options.success_f1)
        return self._flatten(ts.observation), float(ts.reward), terminated, truncated, info

    def to_dm_action(self, action: np.ndarray) -> np.ndarray:
        """[-1, 1] policy action -> dm_control action (joint targets, sustain in [0, 1]), clipped first."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return self._act_low + (a + 1.0) * self._act_scale

    def render(self) -> np.ndarray:
        o = self.options
        return self._dm_env.physics.render(
            height=o.render_height, width=o.render_width, camera_id=o.render_camera
        )

    def close(self) -> None:
        if not self._closed:  # gymnasium allows close() twice; dm_control's physics does not
            self._closed = True
            self._dm_env.close()

    # Helpers.

    @property
    def physics(self):
        return self._dm_env.physics

    @property
    def dm_env(self):
        """The underlying dm_control composer environment (robopianist's own API)."""
        return self._dm_env

    def episode_metrics(self) -> dict[str, float]:
        """Metrics of the steps taken so far in this episode."""
        return self._recorder.compute()

    def _flatten(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            layout.AGENT_POS.key: np.concatenate([obs[k] for k in _AGENT_KEYS]).astype(np.float32),
            layout.ENVIRONMENT_STATE.key: np.concatenate([obs[k] for k in _ENV_KEYS]).astype(np.float32),
        }

    def _step_info(self) -> dict[str, Any]:
        task = self.piano_task
        info: dict[str, Any] = {f"r_{k}": v for k, v in task.reward_terms.items()}
        goal = task.goal_current
        info["ot_assignment"] = task.ot_assignment.as_array()
        info["key_activation"] = task.piano.activation.copy()
        info["sustain_activation"] = bool(task.piano.sustain_activation[0])
        info["goal_keys"] = goal[:-1].astype(bool)
        info["goal_sustain"] = bool(goal[-1])
        info["key_downs"] = task.last_step_key_downs
        info["is_success"] = False
        return info


def check_layout(shapes: dict[str, tuple[int, ...]], action_shape: tuple[int, ...]) -> None:
    """Fail loudly if robopianist's observables do not have the sizes :mod:`layout` promises."""
    agent, env_state = layout.AGENT_POS, layout.ENVIRONMENT_STATE
    expected = {
        "rh_shadow_hand/fingertip_positions": agent["fingertip_positions"].size // 2,
        "lh_shadow_hand/fingertip_positions": agent["fingertip_positions"].size // 2,
        "rh_shadow_hand/joints_pos": agent["rh_joints"].size,
        "lh_shadow_hand/joints_pos": agent["lh_joints"].size,
        "goal": env_state["goal"].size,
        "piano/state": env_state["piano_state"].size,
        "piano/sustain_state": env_state["sustain_state"].size,
    }
    got = {k: int(np.prod(v)) for k, v in shapes.items()}
    bad = {k: (got.get(k), n) for k, n in expected.items() if got.get(k) != n}
    if bad or tuple(action_shape) != (layout.ACTION_DIM,):
        raise RuntimeError(
            f"robopianist observables do not match pianoverse.env.layout: (got, expected) {bad}, "
            f"action {tuple(action_shape)} vs ({layout.ACTION_DIM},)"
        )
