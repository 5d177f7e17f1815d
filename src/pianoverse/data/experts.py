"""The build's experts: a song's specialist from a local dir, a Hub repo, or trained by the build from a recipe."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pianoverse.data.episodes import Expert, song_dirname
from pianoverse.data.spec import Card


def get_expert(card: Card, song_id: str, work: Path) -> Expert:
    """Load (or train) the song's specialist; env options = the specialist's own, overridden by spec.env."""
    from pianoverse.rl.specialist import is_finished, latest_checkpoint, load_recipe, load_specialist, train

    spec = card.spec
    sp = spec.specialists
    name = song_dirname(song_id)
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
    specialist = load_specialist(path)
    env_kwargs = {**specialist.config.env, **spec.env}
    deterministic = spec.rollouts.deterministic

    def act(obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        return specialist.act(obs, deterministic=deterministic, rng=rng)

    def label(obs: dict[str, np.ndarray]) -> np.ndarray:
        return specialist.act(obs, deterministic=True)

    return Expert(act=act, label=label, specialist_id=sid, env_kwargs=env_kwargs)
