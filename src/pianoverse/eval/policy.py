"""Load whatever ``--policy`` names and wrap it in one tiny interface the rollout loop uses.

Accepted: ``zero`` / ``random`` (baselines), ``ik`` (the IK specialist, :mod:`pianoverse.control`), ``plan`` (the
plan expert, planned for each song, :mod:`pianoverse.control.plan`) or a saved plan dir, a LeRobot policy checkpoint (dir or Hub repo id whose
``config.json`` has a LeRobot ``"type"`` such as ``fmt`` or ``fm_unet``), or an RL specialist dir
(``pianoverse.rl.load_specialist``). Every adaptor takes the env's raw Dict observation and returns a
float32 action of shape ``(ACTION_DIM,)`` in ``[-1, 1]``.

Batched evaluation (:mod:`pianoverse.eval.lockstep`) steps N envs at once and needs a :class:`BatchPolicy`:
``reset_batch(seeds, tasks)`` then ``act_batch(obs)`` with every observation array stacked on a leading
axis of N. The built-in adaptors implement it (one network call per control step for LeRobot policies);
any other per-env adaptor (e.g. an IK controller with its own state) is batched by :func:`as_batch_policy`,
which loops over deep copies of it. Randomness is drawn per episode from its own seed, so episode ``i``
plays the same in a batch as alone.

A :class:`PolicySpec` is a small picklable description; each worker process loads its own copy.
"""

from __future__ import annotations

import copy
import inspect
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pianoverse.env.layout import ACTION_DIM
from pianoverse.errors import InputError

BASELINES = ("zero", "random", "ik", "plan")  # named policies that need no checkpoint


class PolicyAdapter(Protocol):
    """What the rollout loop needs from a policy."""

    name: str

    def reset(self, seed: int) -> None: ...

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray: ...


class BatchPolicy(Protocol):
    """What the lockstep loop needs: N episodes at once, one call per control step."""

    name: str

    def reset_batch(self, seeds: Sequence[int], tasks: Sequence[str]) -> None: ...

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray: ...  # (N, ...) arrays -> (N, ACTION_DIM)


class LoopedBatch:
    """A per-env adaptor made a :class:`BatchPolicy` by one copy per env, stepped in a loop.

    Copies (``copy.deepcopy``) keep per-episode state such as an IK controller's warm start apart; an adaptor
    that can do better (one network call for the batch) implements ``act_batch`` itself.
    """

    def __init__(self, policy: PolicyAdapter, n: int) -> None:
        self.name = policy.name
        self.copies = [policy] + [copy.deepcopy(policy) for _ in range(n - 1)]

    def reset_batch(self, seeds: Sequence[int], tasks: Sequence[str]) -> None:
        if len(seeds) > len(self.copies):
            raise ValueError(f"{self.name}: {len(seeds)} episodes for {len(self.copies)} copies")
        for policy, seed, task in zip(self.copies, seeds, tasks, strict=True):
            if hasattr(policy, "task"):
                policy.task = task
            policy.reset(seed)
        self._n = len(seeds)

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        rows = [{k: v[i] for k, v in obs.items()} for i in range(self._n)]
        return np.stack([p.act(o) for p, o in zip(self.copies, rows, strict=False)]).astype(np.float32)


def as_batch_policy(policy: PolicyAdapter | BatchPolicy, n: int) -> BatchPolicy:
    """``policy`` itself when it has ``act_batch``, else a :class:`LoopedBatch` of ``n`` copies."""
    if hasattr(policy, "act_batch") and hasattr(policy, "reset_batch"):
        return policy  # type: ignore[return-value]
    return LoopedBatch(policy, n)  # type: ignore[arg-type]


def _batch_size(obs: dict[str, np.ndarray]) -> int:
    return int(np.asarray(next(iter(obs.values()))).shape[0])


class ZeroPolicy:
    """Action 0 everywhere: the hands hold their neutral pose. F1 baseline for 'does nothing'."""

    name = "zero"

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.zeros(ACTION_DIM, dtype=np.float32)

    def reset_batch(self, seeds: Sequence[int], tasks: Sequence[str]) -> None:
        pass

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.zeros((_batch_size(obs), ACTION_DIM), dtype=np.float32)


class RandomPolicy:
    """Uniform actions in [-1, 1]; seeded by the episode seed so a rerun reproduces the same numbers."""

    name = "random"

    def __init__(self) -> None:
        self._rngs = [np.random.default_rng(0)]

    def reset(self, seed: int) -> None:
        self.reset_batch([seed], [""])

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self._rngs[0].uniform(-1.0, 1.0, ACTION_DIM).astype(np.float32)

    def reset_batch(self, seeds: Sequence[int], tasks: Sequence[str]) -> None:
        self._rngs = [np.random.default_rng(s) for s in seeds]  # one stream per episode

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([r.uniform(-1.0, 1.0, ACTION_DIM) for r in self._rngs]).astype(np.float32)


class LeRobotPolicyAdapter:
    """Runs a LeRobot ``PreTrainedPolicy`` with its pre/post processors, for one env or a batch of N.

    Mirrors one step of ``lerobot_eval.rollout``: ``preprocess_observation`` -> ``task`` -> preprocessor
    -> ``select_action`` -> postprocessor, so numbers match ``lerobot-eval`` on the same env. When the
    policy's ``select_action`` takes ``noise`` (pianoverse's fmt / fm_unet / ddim_unet), the sampler's initial
    noise comes from one ``torch.Generator`` per episode, so an episode draws the same noise alone or in a
    batch (for one episode it is the same stream ``torch.manual_seed(seed)`` gave).
    """

    def __init__(self, policy: Any, preprocessor: Any, postprocessor: Any, name: str, task: str = "") -> None:
        self.policy = policy
        self.preprocessor = preprocessor
        self.postprocessor = postprocessor
        self.name = name
        self.task = task
        self._tasks = [task]
        self._generators: list[Any] = []
        self._takes_noise = "noise" in inspect.signature(policy.select_action).parameters
        policy.eval()

    def reset(self, seed: int) -> None:
        """New episode: clear the policy's queues and seed its noise with the episode seed (reproducible)."""
        self.reset_batch([seed], [self.task])

    def reset_batch(self, seeds: Sequence[int], tasks: Sequence[str]) -> None:
        """New episodes, one per batch row: clear the queues, one noise generator per episode seed."""
        import torch

        torch.manual_seed(int(seeds[0]))  # whatever else the policy draws from the global generator
        self._generators = [torch.Generator().manual_seed(int(s)) for s in seeds]
        self._tasks = list(tasks)
        self.policy.reset()
        for proc in (self.preprocessor, self.postprocessor):
            if hasattr(proc, "reset"):
                proc.reset()

    def _noise(self) -> Any:
        """Initial sampler noise (N, horizon, A) when the next call samples a chunk, else None."""
        if not self._takes_noise:
            return None
        queues = getattr(self.policy, "queues", None)
        if queues is not None and len(queues.actions) > 0:
            return None  # the queue still holds actions: no chunk is sampled this step
        import torch

        shape = (int(self.policy.config.horizon), ACTION_DIM)
        noise = torch.stack([torch.randn(shape, generator=g) for g in self._generators])
        return noise.to(self.policy.config.device)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self._tasks = [self.task]
        batch = {k: np.asarray(v)[None] for k, v in obs.items()}
        return self.act_batch(batch)[0]

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        import torch
        from lerobot.envs.utils import preprocess_observation

        batch = preprocess_observation({k: np.asarray(v) for k, v in obs.items()})
        batch["task"] = list(self._tasks)
        batch = self.preprocessor(batch)
        noise = self._noise()
        with torch.inference_mode():
            if noise is None:
                action = self.policy.select_action(batch)
            else:
                action = self.policy.select_action(batch, noise=noise)
        action = self.postprocessor(action)
        out = action.detach().cpu().numpy().reshape(_batch_size(obs), -1).astype(np.float32)
        return np.clip(out, -1.0, 1.0)


class SpecialistAdapter:
    """An RL specialist (``pianoverse.rl.load_specialist``) acting deterministically (its mean action)."""

    def __init__(self, specialist: Any, name: str) -> None:
        self.specialist = specialist
        self.name = name

    def reset(self, seed: int) -> None:
        if hasattr(self.specialist, "reset"):
            self.specialist.reset(seed)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        action = self.specialist.act(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(-1)

    def reset_batch(self, seeds: Sequence[int], tasks: Sequence[str]) -> None:
        self.reset(int(seeds[0]))  # deterministic and stateless: nothing per episode

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        action = self.specialist.act(obs, deterministic=True)  # flatten_obs concatenates on the last axis
        return np.asarray(action, dtype=np.float32).reshape(_batch_size(obs), -1)


class ResidualSpecialistAdapter:
    """A residual specialist (``pianoverse.rl.residual``): prior + residual, one episode at a time."""

    def __init__(self, specialist: Any, name: str) -> None:
        self.specialist = specialist
        self.name = name

    def reset(self, seed: int) -> None:
        self.specialist.reset(seed)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.asarray(self.specialist.act(obs, deterministic=True), dtype=np.float32).reshape(-1)


class PolicyNotFound(InputError, FileNotFoundError):
    """``--policy`` names no directory, Hub repo or policy config that can be found."""


@dataclass(frozen=True)
class PolicySpec:
    """Picklable reference to a policy: a baseline name, a local dir or a Hub repo id."""

    ref: str
    device: str = "cpu"
    # IKConfig fields of ``ik`` as (name, value) pairs: a tuple, so the spec stays hashable
    ik: tuple[tuple[str, Any], ...] = ()

    @property
    def label(self) -> str:
        return self.ref if self.ref in BASELINES else Path(self.ref).name or self.ref


def resolve_dir(ref: str) -> Path:
    """Local dir as is; otherwise a Hub repo id, fetched as ``pianoverse policy download`` fetches it (the same
    files, so a policy downloaded before is found in the local cache with HF_HUB_OFFLINE set)."""
    path = Path(ref).expanduser()
    if path.exists():
        if not path.is_dir():
            raise InputError(f"--policy {ref}: is a file; expected a checkpoint directory (with config.json)")
        return path
    if ref.count("/") != 1 or ref.startswith((".", "/", "~")):
        raise PolicyNotFound(f"--policy {ref}: no such directory, and not a Hub repo id (owner/name)")
    from pianoverse.policies.hub import PolicyDownloadError, download_policy

    try:
        return download_policy(ref)
    except PolicyDownloadError as e:  # no such repo or revision, no Hub and nothing cached
        raise PolicyNotFound(f"--policy {ref}: not a local dir, and {e}") from None


def read_config(path: Path) -> dict[str, Any]:
    cfg_path = path / "config.json"
    if not cfg_path.is_file():
        raise PolicyNotFound(f"{cfg_path}: missing; a policy dir needs config.json (LeRobot or specialist)")
    try:
        cfg = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{cfg_path}: not valid JSON ({e})") from None
    if not isinstance(cfg, dict):
        raise InputError(f"{cfg_path}: expected a JSON object")
    return cfg


def _lerobot_policy_types() -> set[str]:
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    from pianoverse.policies import register_all

    register_third_party_plugins()  # installed plugins (lerobot_policy_fmt, ...) register their types
    register_all()  # and pianoverse's own types, also when the plugin dists are not installed
    return set(PreTrainedConfig.get_known_choices())


def detect_kind(path: Path) -> str:
    """``"lerobot"``, ``"specialist"`` or ``"plan"`` (:mod:`pianoverse.control.plan`), from ``config.json``."""
    cfg = read_config(path)
    if cfg.get("kind") == "plan":
        return "plan"
    ptype = cfg.get("type")
    if isinstance(ptype, str) and ptype in _lerobot_policy_types():
        return "lerobot"
    if "droq" in cfg or cfg.get("kind") == "specialist":  # pianoverse.rl.SpecialistConfig has a "droq" block
        return "specialist"
    if isinstance(ptype, str):
        raise InputError(
            f"{path / 'config.json'}: policy type {ptype!r} is not registered with LeRobot "
            f"(is its plugin, e.g. lerobot_policy_{ptype}, installed?)"
        )
    raise InputError(
        f"{path / 'config.json'}: neither a LeRobot policy config ('type') nor a specialist config"
    )


def load_lerobot(path: Path, device: str = "cpu", task: str = "") -> LeRobotPolicyAdapter:
    """``PreTrainedPolicy.from_pretrained`` + ``make_pre_post_processors`` (LeRobot 0.6 policy loading)."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    _lerobot_policy_types()
    cfg = PreTrainedConfig.from_pretrained(str(path))
    cfg.device = device
    policy = get_policy_class(cfg.type).from_pretrained(str(path), config=cfg)
    policy.to(device)
    overrides = {"device_processor": {"device": device}}
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(path), preprocessor_overrides=overrides)
    return LeRobotPolicyAdapter(policy, pre, post, name=f"{cfg.type}:{path.name}", task=task)


def specialist_env_options(ref: str) -> dict[str, Any]:
    """The env options a specialist was trained with (its config.json ``env``), so eval replays the same task."""
    if ref in BASELINES:
        return {}
    path = resolve_dir(ref)
    if detect_kind(path) not in ("specialist", "plan"):
        return {}
    env = read_config(path).get("env") or {}
    return dict(env) if isinstance(env, dict) else {}


def load_policy(spec: PolicySpec) -> PolicyAdapter:
    """Build the adaptor ``spec`` names; errors name the dir and what is wrong with it."""
    if spec.ref == "zero":
        return ZeroPolicy()
    if spec.ref == "random":
        return RandomPolicy()
    if spec.ref == "ik":
        from pianoverse.control.policy import IKPolicy

        return IKPolicy(dict(spec.ik))
    if spec.ref == "plan":  # plans each song it is bound to (pianoverse.control.plan)
        from pianoverse.control.plan.policy import PlanPolicy

        return PlanPolicy()
    path = resolve_dir(spec.ref)
    kind = detect_kind(path)
    if kind == "lerobot":
        return load_lerobot(path, spec.device)
    if kind == "plan":
        from pianoverse.control.plan.policy import PlanPolicy

        return PlanPolicy(path)
    from pianoverse.rl.specialist import BEST_DIR, load_specialist

    specialist = load_specialist(path)
    # A run's best/ is named after its run; a residual has a stateful prior per episode (one copy per env).
    name = f"{path.parent.name}/{BEST_DIR}" if path.name == BEST_DIR else path.name
    if hasattr(specialist, "prior"):
        return ResidualSpecialistAdapter(specialist, name=f"residual-specialist:{name}")
    return SpecialistAdapter(specialist, name=f"specialist:{name}")
