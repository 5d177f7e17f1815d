"""A dataset version as data: ``dataset_cards/<name>/{README.md, build.yaml}`` parsed into dataclasses.

``build.yaml`` says which songs, which specialists (local dirs, a Hub repo, or trained by the build from a
recipe), how many rollouts with which seeds and action noise, and the RP1M++ relabelling settings. The same
spec with the same inputs builds the same dataset: every random choice is derived from the seeds here.
Any mistake raises :class:`SpecError` naming the file and the field (``build.yaml: rollouts.per_song: ...``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pianoverse.config import ConfigError, from_dict, read_mapping
from pianoverse.data.features import CODEBASE_VERSION, FPS

SPEC_FILE, CARD_FILE = "build.yaml", "README.md"
SEMVER = re.compile(r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)(?:-[0-9A-Za-z.-]+)?$")
REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*/[A-Za-z0-9][A-Za-z0-9._-]*$")
RP1M_ROLLOUTS_PER_SONG = 500  # [RP1M-paper §4.3]
RP1M_EPISODE_STEPS = 550  # 27.5 s chunks [RP1M-paper §4.3]
# BC student of the RP1M baselines: 3x512 MLP, LayerNorm, ELU, Adam 1e-4, batch 1024 [RP1M-paper App. C]
BC_HIDDEN, BC_LR, BC_BATCH = (512, 512, 512), 1e-4, 1024
REQUIRED_CARD_KEYS = ("license", "task_categories", "configs", "tags")


class SpecError(ConfigError):
    """A dataset card or build spec that cannot be used; the message names the file and the field."""


@dataclass
class SongsSpec:
    """Either explicit ``ids`` or a catalogue ``select``or (``pianoverse.music.catalog().select``)."""

    ids: list[str] = field(default_factory=list)
    select: str | None = None  # e.g. "split:train", "demo"; resolved by the music catalogue
    limit: int | None = None  # keep the first N of the selection (in catalogue order)


@dataclass
class TrainSpec:
    """Train one specialist per song during the build (``pianoverse.rl.specialist.train``)."""

    recipe: str = ""
    steps: int = 0
    seed: int = 0


@dataclass
class SpecialistsSpec:
    """Exactly one source: ``dir`` (``<dir>/<song_dirname>/``), ``hub`` (repo with one folder per song),
    ``train``, ``ik``: the IK specialist (:mod:`pianoverse.control`), a mapping of IKConfig overrides
    (``{}`` for the defaults), or ``plan``: the plan expert (:mod:`pianoverse.control.plan`), PlanConfig overrides."""

    dir: str | None = None
    hub: str | None = None
    revision: str | None = None
    train: TrainSpec | None = None
    ik: dict[str, Any] | None = None
    plan: dict[str, Any] | None = None
    min_f1: float = 0.0  # skip a song whose expert rollouts average below this key F1
    # "final": a trained specialist's last weights; "best": its best/ (the best evaluation; pianoverse.rl.specialist)
    checkpoint: str = "final"


@dataclass
class RolloutsSpec:
    per_song: int = RP1M_ROLLOUTS_PER_SONG
    seed: int = 0
    action_noise: float = 0.0  # std of Gaussian noise on the executed action (RP1M used seeds only)
    deterministic: bool = False  # True: the specialist's mean action; False: a seeded sample of its policy


@dataclass
class StudentSpec:
    """The RP1M++ student: a behaviour-cloning MLP trained with MSE on expert labels."""

    type: str = "mlp"
    hidden_dims: list[int] = field(default_factory=lambda: list(BC_HIDDEN))
    layer_norm: bool = True
    activation: str = "elu"
    lr: float = BC_LR
    batch_size: int = BC_BATCH
    train_steps: int = 2000  # gradient steps per DAgger round


@dataclass
class RelabelSpec:
    """DAgger-style relabelling (OmniPianist RP1M++): student rolls out, expert labels, student retrains."""

    enabled: bool = False
    student: StudentSpec = field(default_factory=StudentSpec)
    rounds: int = 5  # K, the most rounds per song
    episodes_per_round: int = 10
    stop_return_fraction: float | None = 0.9  # stop when student return >= this x expert; None: all rounds
    train_on_expert: bool = True  # the student's first training set includes the expert rollouts
    seed: int = 0
    # std of the Gaussian noise on the student's executed actions; None: rollouts.action_noise
    action_noise: float | None = None


@dataclass
class BuildSpec:
    name: str = ""
    version: str = ""  # semver of this dataset version, tagged on the Hub as <name>-v<version>
    codebase_version: str = CODEBASE_VERSION
    repo_id: str = ""
    description: str = ""
    fps: int = FPS
    env: dict[str, Any] = field(default_factory=dict)  # EnvOptions overrides for gymnasium.make
    songs: SongsSpec = field(default_factory=SongsSpec)
    specialists: SpecialistsSpec = field(default_factory=SpecialistsSpec)
    rollouts: RolloutsSpec = field(default_factory=RolloutsSpec)
    relabel: RelabelSpec = field(default_factory=RelabelSpec)
    retries: int = 0
    parquet: str = "compact"  # "compact" (zstd + byte-stream-split) or "lerobot" (LeRobot's defaults)

    @property
    def version_tag(self) -> str:
        return f"{self.name}-v{self.version}"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if d["specialists"]["checkpoint"] == "final":  # the default: older cards keep their fingerprint
            del d["specialists"]["checkpoint"]
        if d["specialists"]["plan"] is None:  # likewise without a plan expert
            del d["specialists"]["plan"]
        return d

    def fingerprint(self) -> str:
        """sha256 of the canonical spec: what a build's work dir and output are keyed on.

        An IK expert counts with every option resolved and the controller's behaviour version, so a change of
        an IKConfig default or of the controller re-keys the build instead of resuming it with another expert.
        """
        d = self.to_dict()
        if d["specialists"].get("ik") is not None:
            from pianoverse.control.ik import IK_VERSION, IKConfig

            d["specialists"]["ik"] = {
                **IKConfig.from_dict(d["specialists"]["ik"]).to_dict(),
                "version": IK_VERSION,
            }
        if d["specialists"].get("plan") is not None:
            from pianoverse.control.plan.config import PLAN_VERSION, PlanConfig

            d["specialists"]["plan"] = {
                **PlanConfig.from_dict(d["specialists"]["plan"]).to_dict(),
                "version": PLAN_VERSION,
            }
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    def identity(self) -> dict[str, str]:
        """What names a built dataset version (heads build_info and the build report alike)."""
        return {
            "name": self.name,
            "version": self.version,
            "version_tag": self.version_tag,
            "repo_id": self.repo_id,
            "fingerprint": self.fingerprint(),
        }


@dataclass
class Card:
    """A dataset card folder: the parsed spec, the README (front matter + body) and where it lives."""

    dir: Path
    spec: BuildSpec
    readme: str
    front_matter: dict[str, Any]

    def resolve_path(self, value: str, field_name: str) -> Path:
        """A path from the spec: absolute, or relative to the card dir, one of its parents, or the cwd."""
        p = Path(value).expanduser()
        if p.is_absolute():
            candidates = [p]
        else:
            candidates = [base / p for base in (self.dir, *self.dir.resolve().parents, Path.cwd())]
        for c in candidates:
            if c.exists():
                return c.resolve()
        raise SpecError(
            f"{self.dir / SPEC_FILE}: {field_name}: {value!r} not found (looked in {self.dir} and above)"
        )


# --- validation ---------------------------------------------------------------------------------------------


def _check(cond: bool, src: str, fld: str, msg: str) -> None:
    if not cond:
        raise SpecError(f"{src}: {fld}: {msg}")


def validate(spec: BuildSpec, src: str) -> BuildSpec:
    """Semantic checks the types alone cannot express; the first mistake found is the one reported."""
    _validate_identity(spec, src)
    _validate_songs(spec, src)
    _validate_specialists(spec, src)
    _validate_rollouts(spec, src)
    _validate_relabel(spec, src)
    _validate_env(spec, src)
    return spec


def _validate_identity(spec: BuildSpec, src: str) -> None:
    """name, version, codebase, repo, fps, parquet encoding, retries."""
    _check(
        bool(re.fullmatch(r"[a-z0-9][a-z0-9-]*", spec.name)),
        src,
        "name",
        f"must be lowercase-kebab, got {spec.name!r}",
    )
    _check(
        bool(SEMVER.match(spec.version)),
        src,
        "version",
        f"must be semver MAJOR.MINOR.PATCH, got {spec.version!r}",
    )
    _check(
        spec.codebase_version == CODEBASE_VERSION,
        src,
        "codebase_version",
        f"only LeRobot {CODEBASE_VERSION} is supported, got {spec.codebase_version!r}",
    )
    _check(bool(REPO_ID.match(spec.repo_id)), src, "repo_id", f"must be ORG/NAME, got {spec.repo_id!r}")
    _check(spec.fps == FPS, src, "fps", f"the piano env runs at {FPS} Hz, got {spec.fps}")
    _check(
        spec.parquet in ("compact", "lerobot"),
        src,
        "parquet",
        f"'compact' or 'lerobot', got {spec.parquet!r}",
    )
    _check(spec.retries >= 0, src, "retries", "must be >= 0")


def _validate_songs(spec: BuildSpec, src: str) -> None:
    """Exactly one of ids / select; no duplicate ids; a positive limit."""
    s = spec.songs
    _check(
        bool(s.ids) != bool(s.select),
        src,
        "songs",
        "give exactly one of 'ids' (a list) or 'select' (a selector)",
    )
    _check(len(set(s.ids)) == len(s.ids), src, "songs.ids", "contains duplicates")
    _check(s.limit is None or s.limit >= 1, src, "songs.limit", "must be >= 1")


def _validate_specialists(spec: BuildSpec, src: str) -> None:
    """Exactly one specialist source, each well formed; min_f1 and checkpoint."""
    sp = spec.specialists
    sources = [n for n in ("dir", "hub", "train", "ik", "plan") if getattr(sp, n) is not None]
    _check(
        len(sources) == 1,
        src,
        "specialists",
        f"give exactly one of dir / hub / train / ik / plan, got {sources or 'none'}",
    )
    if sp.plan is not None:
        from pianoverse.control.plan.config import PlanConfig

        try:
            PlanConfig.from_dict(sp.plan)
        except (ValueError, TypeError) as e:
            raise SpecError(f"{src}: specialists.plan: {e}") from None
    if sp.ik is not None:
        from pianoverse.control.ik import IKConfig

        try:
            IKConfig.from_dict(sp.ik)
        except (ValueError, TypeError) as e:
            raise SpecError(f"{src}: specialists.ik: {e}") from None
    if sp.hub is not None:
        _check(bool(REPO_ID.match(sp.hub)), src, "specialists.hub", f"must be ORG/NAME, got {sp.hub!r}")
    if sp.train is not None:
        _check(bool(sp.train.recipe), src, "specialists.train.recipe", "is required")
        _check(sp.train.steps >= 1, src, "specialists.train.steps", f"must be >= 1, got {sp.train.steps}")
    _check(0.0 <= sp.min_f1 <= 1.0, src, "specialists.min_f1", "must be in [0, 1]")
    _check(sp.checkpoint in ("final", "best"), src, "specialists.checkpoint",
           f"must be 'final' or 'best', got {sp.checkpoint!r}")  # fmt: skip
    _check(sp.checkpoint == "final" or (sp.ik is None and sp.plan is None), src, "specialists.checkpoint",
           "'best' needs a trained specialist (dir / hub / train), not ik or plan")  # fmt: skip


def _validate_rollouts(spec: BuildSpec, src: str) -> None:
    """Positive rollouts per song, non-negative action noise, and rollouts that can differ from each other."""
    r = spec.rollouts
    _check(r.per_song >= 1, src, "rollouts.per_song", f"must be >= 1, got {r.per_song}")
    _check(r.action_noise >= 0.0, src, "rollouts.action_noise", "must be >= 0")
    deterministic = spec.specialists.ik is not None or spec.specialists.plan is not None or r.deterministic
    _check(
        r.per_song == 1 or not deterministic or r.action_noise > 0 or _random_start(spec),
        src,
        "rollouts",
        f"{r.per_song} rollouts per song of a deterministic expert with no action_noise and no randomised "
        "start (env.randomize_hand_positions) would be copies of one episode",
    )


def _random_start(spec: BuildSpec) -> bool:
    """Whether ``env.reset(seed)`` starts each episode differently (robopianist's seeded hand offsets)."""
    return bool(spec.env.get("randomize_hand_positions", False))


def _validate_relabel(spec: BuildSpec, src: str) -> None:
    """The DAgger rounds and the student, when relabelling is enabled."""
    rl = spec.relabel
    if rl.enabled:
        _check(rl.rounds >= 1, src, "relabel.rounds", "must be >= 1")
        _check(rl.episodes_per_round >= 1, src, "relabel.episodes_per_round", "must be >= 1")
        _check(
            rl.stop_return_fraction is None or 0.0 < rl.stop_return_fraction <= 1.5,
            src,
            "relabel.stop_return_fraction",
            "must be in (0, 1.5], or null to always run every round",
        )
        st = rl.student
        _check(st.type == "mlp", src, "relabel.student.type", f"only 'mlp' is implemented, got {st.type!r}")
        _check(
            bool(st.hidden_dims) and all(h >= 1 for h in st.hidden_dims),
            src,
            "relabel.student.hidden_dims",
            "must be a non-empty list of positive sizes",
        )
        _check(
            st.activation in ("elu", "relu", "gelu", "tanh"),
            src,
            "relabel.student.activation",
            f"one of elu/relu/gelu/tanh, got {st.activation!r}",
        )
        _check(
            st.lr > 0 and st.batch_size >= 1 and st.train_steps >= 1,
            src,
            "relabel.student",
            "lr > 0, batch_size >= 1 and train_steps >= 1 are required",
        )

        _check(rl.action_noise is None or rl.action_noise >= 0.0, src, "relabel.action_noise", "must be >= 0")
        noise = spec.rollouts.action_noise if rl.action_noise is None else rl.action_noise
        _check(
            rl.episodes_per_round == 1 or noise > 0 or _random_start(spec),
            src,
            "relabel",
            f"{rl.episodes_per_round} episodes per round of the (deterministic) student with no action noise "
            "(relabel.action_noise, or rollouts.action_noise) and no randomised start "
            "(env.randomize_hand_positions) would be copies of one episode",
        )


def _validate_env(spec: BuildSpec, src: str) -> None:
    """The env overrides are valid EnvOptions."""
    try:
        from pianoverse.env.options import EnvOptions

        EnvOptions.from_dict(spec.env)
    except (ValueError, TypeError) as e:
        raise SpecError(f"{src}: env: {e}") from None


def spec_from_dict(data: Any, src: str) -> BuildSpec:
    return validate(from_dict(BuildSpec, data, src, error=SpecError), src)


def load_spec(path: str | Path) -> BuildSpec:
    path = Path(path)
    return spec_from_dict(read_mapping(path, "build spec", SpecError), str(path))


def split_front_matter(text: str, src: str) -> tuple[dict[str, Any], str]:
    """The YAML front matter (between the leading ``---`` lines) and the body of a card README."""
    if not text.startswith("---\n"):
        raise SpecError(f"{src}: a dataset card must start with YAML front matter ('---' on the first line)")
    end = text.find("\n---", 4)
    if end < 0:
        raise SpecError(f"{src}: front matter is not closed by a '---' line")
    try:
        meta = yaml.safe_load(text[4:end]) or {}
    except yaml.YAMLError as e:
        raise SpecError(f"{src}: front matter is not valid YAML: {e}") from None
    if not isinstance(meta, dict):
        raise SpecError(f"{src}: front matter must be a mapping")
    return meta, text[end + len("\n---") :].lstrip("\n")


def load_card(card_dir: str | Path) -> Card:
    """Parse and validate ``card_dir/README.md`` and ``card_dir/build.yaml``."""
    card_dir = Path(card_dir)
    if not card_dir.is_dir():
        raise SpecError(f"{card_dir}: not a dataset card directory")
    readme_path = card_dir / CARD_FILE
    if not readme_path.is_file():
        raise SpecError(f"{readme_path}: dataset card README.md not found")
    readme = readme_path.read_text()
    meta, _ = split_front_matter(readme, str(readme_path))
    missing = [k for k in REQUIRED_CARD_KEYS if k not in meta]
    if missing:
        raise SpecError(f"{readme_path}: front matter lacks {missing}")
    if "robotics" not in (meta.get("task_categories") or []):
        raise SpecError(f"{readme_path}: task_categories must include 'robotics'")
    spec = load_spec(card_dir / SPEC_FILE)
    return Card(dir=card_dir.resolve(), spec=spec, readme=readme, front_matter=meta)
