"""``EvalConfig``: one flat dataclass that a recipe YAML, CLI flags and ``compare`` all fill in."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from pianoverse.config import from_dict, read_mapping

BACKENDS = ("local", "ray")
DEFAULT_MEDIA_SONGS = 2


@dataclass
class EvalConfig:
    """What to evaluate, on which songs, and how (see ``recipes/eval.yaml`` for the documented fields)."""

    policy: str = ""
    songs: str = ""
    out: str = ""
    episodes: int = 1
    workers: int = 1
    batch_envs: int = (
        1  # > 1: batched mode, this many episodes in lockstep per process (pianoverse.eval.lockstep)
    )
    max_steps: int | None = None
    video: bool = False
    audio: bool = False
    media_songs: int = DEFAULT_MEDIA_SONGS
    seed: int = 0
    device: str = "cpu"
    backend: str = "local"
    env: dict[str, Any] = field(default_factory=dict)  # pianoverse.env.options.EnvOptions fields
    ik: dict[str, Any] = field(default_factory=dict)  # IKConfig fields of `policy: ik` ({} = the defaults)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "eval config") -> EvalConfig:
        """Typed fields; a mistake raises :class:`pianoverse.config.ConfigError` naming ``source`` and the field."""
        return from_dict(cls, data, source)

    @classmethod
    def from_yaml(cls, path: Path) -> EvalConfig:
        path = Path(path)
        return cls.from_dict(read_mapping(path, "eval recipe", missing=FileNotFoundError), str(path))

    def override(self, values: dict[str, Any]) -> EvalConfig:
        return replace(self, **values)

    def check(self) -> None:
        """Fail early with the field name, before any process is started."""
        for name in ("policy", "songs", "out"):
            if not getattr(self, name):
                raise ValueError(f"eval needs --{name.replace('_', '-')} (or `{name}:` in the recipe)")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.batch_envs < 1:
            raise ValueError(f"batch_envs must be >= 1, got {self.batch_envs}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.env:
            from pianoverse.env.options import EnvOptions

            EnvOptions.from_dict(self.env)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def run(self, report: bool = True) -> dict[str, Any]:
        from pianoverse.eval.evaluate import evaluate, resolve_songs

        self.check()
        n_media = self.media_songs
        return evaluate(
            policy=self.policy,
            songs=resolve_songs(self.songs),
            out_dir=Path(self.out),
            episodes=self.episodes,
            workers=self.workers,
            max_steps=self.max_steps,
            video=n_media if self.video else 0,
            audio=n_media if self.audio else 0,
            seed=self.seed,
            device=self.device,
            env_options=self.env,
            backend=self.backend,
            report=report,
            songs_label=self.songs,
            batch_envs=self.batch_envs,
            ik_options=self.ik,
        )
