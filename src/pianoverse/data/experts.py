"""The build's experts: a song's specialist from a local dir, a Hub repo, trained by the build from a recipe, the
IK specialist (``specialists: {ik: ...}``, no training) or the plan expert (``specialists: {plan: ...}``, computed
for each song)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from pianoverse.data.episodes import Expert, song_dirname
from pianoverse.data.spec import BuildSpec, Card


def get_expert(card: Card, song_id: str, work: Path) -> Expert:
    """Load (or train) the song's specialist; env options = the specialist's own, overridden by spec.env."""
    from pianoverse.rl.specialist import (
        BEST_DIR,
        is_finished,
        latest_checkpoint,
        load_recipe,
        load_specialist,
        train,
    )

    spec = card.spec
    sp = spec.specialists
    if sp.ik is not None:
        return ik_expert(spec)
    name = song_dirname(song_id)
    if sp.plan is not None:
        return plan_expert(spec, song_id, work / "specialists" / "plan" / name)
    if sp.dir is not None:
        path = card.resolve_path(sp.dir, "specialists.dir") / name
        if not path.is_dir():
            raise FileNotFoundError(f"no specialist for {song_id!r}: {path} does not exist")
        sid = f"dir:{path.parent.name}/{name}"
    elif sp.hub is not None:
        from huggingface_hub import snapshot_download

        local = Path(
            snapshot_download(
                sp.hub,
                revision=sp.revision,
                allow_patterns=[f"{name}/*"],
                local_dir=work / "specialists" / "hub",
            )
        )
        path = local / name
        if not path.is_dir():
            raise FileNotFoundError(f"no specialist for {song_id!r} in Hub repo {sp.hub} (folder {name}/)")
        sid = f"hub:{sp.hub}@{sp.revision or 'main'}/{name}"
    else:
        assert sp.train is not None
        recipe = card.resolve_path(sp.train.recipe, "specialists.train.recipe")
        cfg = load_recipe(recipe, song=song_id, steps=sp.train.steps, seed=sp.train.seed)
        cfg.env = {**cfg.env, **spec.env}
        path = work / "specialists" / name
        if not is_finished(path):  # a run stopped by max_wall_time_s is resumed, never used half-trained
            train(cfg, path, resume=latest_checkpoint(path) is not None, progress=False)
        sid = f"train:{recipe.name}@{sp.train.steps}/seed{sp.train.seed}"
    if sp.checkpoint == "best":
        path, sid = path / BEST_DIR, f"{sid}/{BEST_DIR}"
        if not (path / "model.safetensors").is_file():
            raise FileNotFoundError(
                f"specialists.checkpoint is 'best' but {path} holds no model (a run with keep_best: false?)"
            )
    specialist = load_specialist(path)
    env_kwargs = {**specialist.config.env, **spec.env}
    deterministic = spec.rollouts.deterministic

    def act(obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        return specialist.act(obs, deterministic=deterministic, rng=rng)

    def label(obs: dict[str, np.ndarray]) -> np.ndarray:
        return specialist.act(obs, deterministic=True)

    return Expert(act=act, label=label, specialist_id=sid, env_kwargs=env_kwargs)


def ik_expert(spec: BuildSpec) -> Expert:
    """The IK specialist as the expert: deterministic, so rollouts differ only by ``rollouts.action_noise``.

    Acting and labelling use two controllers: each keeps its own plan of the episode it is following (and
    starts a new one when an observation does not continue the last), so DAgger labels of a student's states
    never disturb the expert's rollouts.
    """
    from pianoverse.control.ik import IKConfig, IKController

    cfg = IKConfig.from_dict(spec.specialists.ik)
    actor, labeller = IKController(spec.env, cfg), IKController(spec.env, cfg)
    digest = hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:12]
    return Expert(
        act=lambda obs, _rng: actor.act(obs),
        label=labeller.act,
        specialist_id=f"ik:{digest}",
        env_kwargs=dict(spec.env),
    )


def plan_expert(spec: BuildSpec, song_id: str, path: Path) -> Expert:
    """The plan expert of ``song_id`` (PlanConfig ``spec.specialists.plan``), computed under ``path`` at the nominal
    start of the build's env (resumed, or reused, by a later build, and shared through the plan cache with other
    builds of the song: nested cards and the RP1M twin plan it once): deterministic like the IK, and like it one
    controller acts and another labels (each follows its own episode)."""
    from pianoverse.control.plan.config import PLAN_VERSION, PlanConfig
    from pianoverse.control.plan.policy import nominal_options
    from pianoverse.control.plan.store import compute_shared
    from pianoverse.control.plan.tracker import plan_controller

    cfg = PlanConfig.from_dict(spec.specialists.plan)
    saved = compute_shared(song_id, path, cfg, nominal_options(spec.env))
    actor, labeller = (plan_controller(saved.plan, None, cfg) for _ in range(2))
    key = json.dumps({**cfg.to_dict(), "version": PLAN_VERSION}, sort_keys=True)
    return Expert(
        act=lambda obs, _rng: actor.act(obs),
        label=labeller.act,
        specialist_id=f"plan:{hashlib.sha256(key.encode()).hexdigest()[:12]}",
        env_kwargs=dict(spec.env),
    )
