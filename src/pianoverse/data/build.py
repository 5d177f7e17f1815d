"""``pianoverse dataset build CARD_DIR --out DIR``: specialists -> rollouts (+ RP1M++ relabelling) -> LeRobot v3.0.

Per song (in parallel via :func:`pianoverse.runners.run_tasks`): get the specialist (a local dir, a Hub repo,
or train it from a recipe), roll it out ``rollouts.per_song`` times, then -- for RP1M++ -- run the DAgger
relabelling of :mod:`pianoverse.data.relabel`. Every episode is written as its own shard file in the work
dir (temp file + ``os.replace``), so a build killed at any moment resumes with no lost and no duplicated
episode: a rerun of the same command skips every shard that exists. When all songs are done the shards are
merged in a fixed order (spec song order; expert rollouts, then relabel rounds) into a LeRobot dataset built
in a temp dir next to ``--out``, verified, and renamed into place -- the dataset appears atomically.

Work dir (default ``<out>.work`` beside ``--out``)::

    spec.json                               the spec the shards belong to (another spec -> refuse)
    specialists/<song>/                     specialists trained by the build (resumable themselves)
    songs/<song>/expert/ep-00000.npz        one episode: frame arrays + JSON metadata
    songs/<song>/relabel/r00/ep-00000.npz   DAgger round 0 (student states, expert labels)
    songs/<song>/students/r01.pt            the student after round 0's training
    songs/<song>/song.json                  written last: the song is done (or skipped, with the reason)

Determinism: every seed is derived from the spec seeds and the song id (never from the song's position or
the worker), torch runs single-threaded, so the same spec and inputs give the same files.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_bytes, atomic_write_json
from pianoverse.data import features as F
from pianoverse.data.spec import BuildSpec, Card, SpecError, load_card

FAIL_AFTER_ENV = "PIANOVERSE_BUILD_FAIL_AFTER"  # test hook: raise after this many new shards in a process
SHARD_META = "__meta__"
_new_shards = 0


class BuildError(RuntimeError):
    """A build that cannot proceed (bad card, foreign work dir, existing output); the message says why."""


class InjectedFailure(RuntimeError):
    """Raised by the FAIL_AFTER_ENV test hook to simulate a build killed mid-way."""


# --- seeds and names ----------------------------------------------------------------------------------------


def song_key(song: str) -> int:
    """A stable 32-bit number per song id (seeds must not depend on the song's position in the list)."""
    return int.from_bytes(hashlib.sha256(song.encode()).digest()[:4], "little")


def derive_seed(*parts: int) -> int:
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def song_dirname(song: str) -> str:
    """The per-song folder name -- the one ``pianoverse specialist train-many --out DIR`` uses."""
    from pianoverse.rl.specialist import song_dirname as specialist_dirname

    return specialist_dirname(song)


# --- shards -------------------------------------------------------------------------------------------------


def atomic_json(path: Path, obj: Any) -> None:
    atomic_write_json(path, obj, indent=2, sort_keys=True)


def save_shard(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """One episode as a compressed npz (frame arrays + JSON metadata), written atomically."""
    global _new_shards
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays, **{SHARD_META: np.array(json.dumps(meta, sort_keys=True))})
    atomic_write_bytes(path, buf.getvalue())
    _new_shards += 1
    limit = os.environ.get(FAIL_AFTER_ENV)
    if limit and _new_shards >= int(limit):
        raise InjectedFailure(f"{FAIL_AFTER_ENV}={limit}: stopping after {_new_shards} new episodes ({path})")


def load_shard(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != SHARD_META}
        meta = json.loads(str(z[SHARD_META]))
    return arrays, meta


# --- rollouts -----------------------------------------------------------------------------------------------

Policy = Callable[[dict[str, np.ndarray], np.random.Generator], np.ndarray]


def make_env(song: str, env_kwargs: dict[str, Any]):
    import gymnasium as gym

    from pianoverse.env import ENV_ID  # importing registers pianoverse/Piano-v0

    # EnvOptions go in ``options``: gym.make would take max_episode_steps itself (a TimeLimit wrapper that
    # ends episodes without the env's end-of-episode metrics).
    return gym.make(ENV_ID, task=song, options=dict(env_kwargs))


def run_episode(
    env: Any,
    act: Policy,
    seed: int,
    action_noise: float = 0.0,
    label: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Roll out ``act`` from ``env.reset(seed)``; returns the frame arrays (features.py layout) and metrics.

    ``act(obs, rng)`` chooses the executed action; Gaussian ``action_noise`` is added to it (clipped to
    [-1, 1]) and stored as ``executed_action``. The stored ``action`` is ``label(obs)`` (the expert's mean
    action: the build passes it for expert rollouts and DAgger alike), or the executed one without a labeller.
    """
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in F.dataset_features()}
    ret, done, info = 0.0, False, {}
    while not done:
        a = np.asarray(act(obs, rng), dtype=np.float32)
        if action_noise > 0:
            a = np.clip(a + rng.normal(0.0, action_noise, a.shape), -1.0, 1.0).astype(np.float32)
        stored = a if label is None else np.asarray(label(obs), dtype=np.float32)
        cols[F.STATE].append(np.asarray(obs["agent_pos"], np.float32))
        cols[F.ENV_STATE].append(np.asarray(obs["environment_state"], np.float32))
        cols[F.ACTION].append(stored)
        cols[F.EXECUTED_ACTION].append(a)
        obs, r, term, trunc, info = env.step(a)
        done = bool(term or trunc)
        ret += float(r)
        cols[F.REWARD].append(np.float32(r))
        cols[F.DONE].append(np.bool_(done))
        cols[F.REWARD_TERMS_KEY].append(np.array([info[f"r_{t}"] for t in F.REWARD_TERMS], np.float32))
        cols[F.OT_ASSIGNMENT].append(np.asarray(info["ot_assignment"]).astype(np.int16))
    spec = F.episode_arrays_spec()
    arrays = {k: np.asarray(v, dtype=spec[k][0]).reshape(len(v), *spec[k][1]) for k, v in cols.items()}
    metrics = {k: float(v) for k, v in info.get("episode_metrics", {}).items()}
    metrics["return"] = ret
    metrics["length"] = float(len(cols[F.ACTION]))
    return arrays, metrics


def episode_row(meta: dict[str, Any]) -> dict[str, Any]:
    """One row of meta/pianoverse_episodes.parquet from a shard's metadata (NaN for absent metrics)."""
    row: dict[str, Any] = {}
    for col, (kind, _) in F.EPISODE_COLUMNS.items():
        if col == "episode_index":
            continue
        v = meta.get(col, meta.get("metrics", {}).get(col))
        if kind == "int64":
            row[col] = int(v) if v is not None else -1
        elif kind == "float64":
            row[col] = float(v) if v is not None else float("nan")
        else:
            row[col] = str(v if v is not None else "")
    return row


# --- specialists --------------------------------------------------------------------------------------------


@dataclass
class Expert:
    act: Policy
    label: Callable[[dict[str, np.ndarray]], np.ndarray]
    specialist_id: str
    env_kwargs: dict[str, Any]


def get_expert(card: Card, song: str, work: Path) -> Expert:
    """Load (or train) the song's specialist; env options = the specialist's own, overridden by spec.env."""
    from pianoverse.rl.specialist import is_finished, latest_checkpoint, load_recipe, load_specialist, train

    spec = card.spec
    sp = spec.specialists
    name = song_dirname(song)
    if sp.dir is not None:
        path = card.resolve_path(sp.dir, "specialists.dir") / name
        if not path.is_dir():
            raise FileNotFoundError(f"no specialist for {song!r}: {path} does not exist")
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
            raise FileNotFoundError(f"no specialist for {song!r} in Hub repo {sp.hub} (folder {name}/)")
        sid = f"hub:{sp.hub}@{sp.revision or 'main'}/{name}"
    else:
        assert sp.train is not None
        recipe = card.resolve_path(sp.train.recipe, "specialists.train.recipe")
        cfg = load_recipe(recipe, song=song, steps=sp.train.steps, seed=sp.train.seed)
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


# --- one song -----------------------------------------------------------------------------------------------


def song_dir(work: Path, song: str) -> Path:
    return work / "songs" / song_dirname(song)


def expert_seed(spec: BuildSpec, song: str, k: int) -> int:
    return derive_seed(spec.rollouts.seed, song_key(song), k)


def build_song(task: dict[str, Any]) -> dict[str, Any]:
    """Picklable per-song job: expert rollouts (+ relabelling); returns the song summary (also song.json)."""
    import torch

    torch.set_num_threads(1)
    card = load_card(task["card_dir"])
    work, song = Path(task["work"]), task["song"]
    sdir = song_dir(work, song)
    done_file = sdir / "song.json"
    if done_file.is_file():
        return json.loads(done_file.read_text())
    spec = card.spec
    torch.manual_seed(derive_seed(spec.rollouts.seed, song_key(song)))
    expert = get_expert(card, song, work)
    env = make_env(song, expert.env_kwargs)
    try:
        metrics = []
        for k in range(spec.rollouts.per_song):
            path = sdir / "expert" / f"ep-{k:05d}.npz"
            if path.is_file():
                metrics.append(load_shard(path)[1]["metrics"])
                continue
            seed = expert_seed(spec, song, k)
            arrays, m = run_episode(env, expert.act, seed, spec.rollouts.action_noise, label=expert.label)
            meta = {
                "song_id": song,
                "specialist_id": expert.specialist_id,
                "label_source": "expert",
                "relabel_round": -1,
                "rollout_index": k,
                "rollout_seed": seed,
                "action_noise": spec.rollouts.action_noise,
                "metrics": m,
            }
            save_shard(path, arrays, meta)
            metrics.append(m)
        summary: dict[str, Any] = {
            "song": song,
            "specialist_id": expert.specialist_id,
            "env": expert.env_kwargs,
            "expert_episodes": len(metrics),
            "expert_return": float(np.mean([m["return"] for m in metrics])),
            "expert_f1": float(np.nanmean([m.get("f1", np.nan) for m in metrics])),
            "skipped": None,
            "relabel": None,
        }
        if summary["expert_f1"] < spec.specialists.min_f1:
            summary["skipped"] = (
                f"expert F1 {summary['expert_f1']:.3f} < specialists.min_f1 {spec.specialists.min_f1}"
            )
        elif spec.relabel.enabled:
            from pianoverse.data.relabel import relabel_song

            summary["relabel"] = relabel_song(spec, song, sdir, env, expert, summary["expert_return"])
    finally:
        env.close()
    atomic_json(done_file, summary)
    return summary


def song_shards(work: Path, song: str) -> list[Path]:
    """A done song's shards in merge order: expert rollouts, then relabel rounds."""
    sdir = song_dir(work, song)
    expert = sorted((sdir / "expert").glob("ep-*.npz"))
    relabel = sorted((sdir / "relabel").glob("r*/ep-*.npz"))
    return expert + relabel


# --- songs --------------------------------------------------------------------------------------------------


def song_licence(song: str) -> str:
    """The licence notice of a song's source (the card must carry every one), or 'unknown'."""
    try:
        if song.startswith("robopianist/"):
            from pianoverse.music.builtin import (
                DEBUG_LICENCE,
                ROUSSEAU,
                ROUSSEAU_LICENCE,
                robopianist_version,
            )

            name = song.split("/", 1)[1]
            return (ROUSSEAU_LICENCE if name in ROUSSEAU else DEBUG_LICENCE).format(
                version=robopianist_version()
            )
        if song.lower().endswith((".mid", ".midi", ".proto")):
            return "unknown (user MIDI file)"
        from pianoverse.music import load_segment

        return load_segment(song).licence or "unknown"
    except Exception as e:  # noqa: BLE001 - a missing music module must not stop the build; say so instead
        return f"unknown ({type(e).__name__}: {e})"


def resolve_songs(spec: BuildSpec, src: str = "build.yaml") -> list[str]:
    """The song ids of the spec: explicit ``ids`` or the music catalogue's selection, then ``limit``."""
    if spec.songs.ids:
        songs = list(spec.songs.ids)
    else:
        try:
            from pianoverse.music import catalog
        except ImportError as e:
            raise SpecError(f"{src}: songs.select needs pianoverse.music.catalog ({e})") from None
        try:
            selected = catalog().select(spec.songs.select)
        except (KeyError, ValueError) as e:
            raise SpecError(f"{src}: songs.select: {e}") from None
        songs = [s if isinstance(s, str) else getattr(s, "id", None) or s.segment_id for s in selected]
    if spec.songs.limit is not None:
        songs = songs[: spec.songs.limit]
    if not songs:
        raise SpecError(f"{src}: songs: the selection is empty")
    return songs


# --- the whole build ----------------------------------------------------------------------------------------


@dataclass
class BuildResult:
    out: Path
    report: dict[str, Any]
    already_built: bool = False


def _check_work(work: Path, card: Card) -> None:
    marker = work / "spec.json"
    fp = card.spec.fingerprint()
    if marker.is_file():
        old = json.loads(marker.read_text())
        if old.get("fingerprint") != fp:
            raise BuildError(
                f"{work}: this work dir belongs to another spec ({old.get('name')} {old.get('version')}, "
                f"fingerprint {old.get('fingerprint', '?')[:12]}); use another --work-dir or delete it"
            )
    else:
        atomic_json(
            marker,
            {
                "fingerprint": fp,
                "name": card.spec.name,
                "version": card.spec.version,
                "spec": card.spec.to_dict(),
            },
        )


def run_songs(
    tasks: list[dict[str, Any]],
    workers: int,
    backend: str,
    retries: int,
    address: str | None,
    on_done: Callable[[str, dict[str, Any] | None, str | None], None],
) -> dict[str, tuple[dict[str, Any] | None, str | None]]:
    """Run :func:`build_song` over tasks; in-process for one local worker (no spawn cost), else run_tasks."""
    results: dict[str, tuple[dict[str, Any] | None, str | None]] = {}
    if workers == 1 and backend == "local":
        for t in tasks:
            err: str | None = None
            value = None
            for _attempt in range(retries + 1):
                try:
                    value, err = build_song(t), None
                    break
                except InjectedFailure:
                    raise
                except Exception as e:  # noqa: BLE001 - a failing song is reported, never stops the others
                    value, err = None, f"{type(e).__name__}: {e}"
            results[t["song"]] = (value, err)
            on_done(t["song"], value, err)
        return results
    from pianoverse.runners import run_tasks

    def on_result(res: Any) -> None:
        song = res.item["song"]
        results[song] = (res.value, None) if res.ok else (None, (res.error or "").splitlines()[0])
        on_done(song, *results[song])

    run_tasks(
        build_song,
        tasks,
        workers=workers,
        backend=backend,
        retries=retries,
        address=address,
        on_result=on_result,
    )
    return results


def build(
    card_dir: str | Path,
    out: str | Path,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    work_dir: str | Path | None = None,
    progress: bool = True,
    clean_work: bool = False,
) -> BuildResult:
    """Build the dataset defined by ``card_dir`` into ``out`` (see the module docstring)."""
    from pianoverse.data import report as report_mod
    from pianoverse.data.verify import verify

    global _new_shards
    _new_shards = 0
    t0 = time.monotonic()
    card = load_card(card_dir)
    spec = card.spec
    out = Path(out).resolve()
    replace_out = False  # a published build whose failed songs this run retries
    if (out / F.BUILD_FILE).is_file():
        built = json.loads((out / F.BUILD_FILE).read_text())
        if built.get("fingerprint") == spec.fingerprint():
            if not failed_songs(built):
                rep = out / "build_report.json"
                return BuildResult(
                    out, json.loads(rep.read_text()) if rep.is_file() else {}, already_built=True
                )
            replace_out = True
    if out.exists() and not replace_out:
        raise BuildError(
            f"{out} already exists and is not this spec's build; remove it or choose another --out"
        )
    work = Path(work_dir).resolve() if work_dir else out.parent / f"{out.name}.work"
    work.mkdir(parents=True, exist_ok=True)
    _check_work(work, card)
    songs = resolve_songs(spec, str(card.dir / "build.yaml"))
    tasks = [{"card_dir": str(card.dir), "work": str(work), "song": s} for s in songs]

    with _progress(progress, len(songs), spec.name) as advance:
        results = run_songs(
            tasks, workers, backend, spec.retries, address, lambda song, value, err: advance(song, err)
        )

    built, skipped = [], []
    for song in songs:
        value, err = results.get(song, (None, "not run"))
        if err is not None:  # failed after its retries: no song.json, so a rerun of the build tries it again
            skipped.append({"song": song, "reason": err, "failed": True})
        elif value and value.get("skipped"):  # left out on purpose (specialists.min_f1): final
            skipped.append({"song": song, "reason": value["skipped"], "failed": False})
        else:
            built.append(value)
    if not built:
        raise BuildError(f"no song could be built: {skipped}")

    for stale in out.parent.glob(f".{out.name}.tmp-*"):  # a merge killed mid-way: redo it from the shards
        shutil.rmtree(stale, ignore_errors=True)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    try:
        write_dataset(card, tmp, work, built, skipped)
        problems = verify(tmp)
        if problems:
            raise BuildError(f"the merged dataset failed verification: {problems}")
        rep = report_mod.build_report(card, tmp, work, built, skipped, wall_s=time.monotonic() - t0)
        report_mod.write_report(tmp, rep)
        if replace_out:  # the old build stays in place until the new one is complete
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            os.rename(out, old)
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if clean_work:
        shutil.rmtree(work, ignore_errors=True)
    return BuildResult(out, rep)


def failed_songs(build_info: dict[str, Any]) -> list[str]:
    """Songs of a published build that failed (an error after the retries), as opposed to songs left out on
    purpose; a rerun of the build retries them. Builds from before the ``failed`` flag: every skip whose
    reason is not the min_f1 filter's was a failure."""
    return [
        s["song"]
        for s in build_info.get("skipped") or []
        if s.get("failed", not str(s.get("reason", "")).startswith("expert F1"))
    ]


@dataclass
class _Advance:
    bar: Any
    task: Any

    def __call__(self, song: str, err: str | None) -> None:
        if self.bar is not None:
            self.bar.advance(self.task)
            if err:
                self.bar.console.print(f"[yellow]skipped {song}: {err}")


class _progress:
    """A rich progress bar over songs (or nothing)."""

    def __init__(self, enabled: bool, total: int, name: str) -> None:
        self.enabled, self.total, self.name = enabled, total, name

    def __enter__(self) -> _Advance:
        if not self.enabled:
            return _Advance(None, None)
        from rich.progress import Progress

        self.bar = Progress()
        self.bar.__enter__()
        return _Advance(self.bar, self.bar.add_task(f"building {self.name} (songs)", total=self.total))

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.bar.__exit__(*exc)


# --- merging shards into the LeRobot dataset ----------------------------------------------------------------


def iter_episodes(
    work: Path, built: list[dict[str, Any]]
) -> Iterator[tuple[dict[str, np.ndarray], dict[str, Any]]]:
    for summary in built:
        for path in song_shards(work, summary["song"]):
            yield load_shard(path)


def open_writer(root: Path, spec: BuildSpec) -> Any:
    """The one place that decides how frames reach disk: pianoverse.data.writer's batched EpisodeWriter."""
    from pianoverse.data.writer import COMPACT_PARQUET, LEROBOT_PARQUET, EpisodeWriter

    parquet = COMPACT_PARQUET if spec.parquet == "compact" else LEROBOT_PARQUET
    return EpisodeWriter.create(
        root, spec.repo_id, spec.fps, F.dataset_features(), F.ROBOT_TYPE, parquet=parquet
    )


def write_dataset(
    card: Card, root: Path, work: Path, built: list[dict[str, Any]], skipped: list[dict[str, Any]]
) -> None:
    """Merge the shards into ``root``: LeRobot files, the episodes side table, build info, card, checksums."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pianoverse.data import verify as verify_mod

    rows = []
    with open_writer(root, card.spec) as writer:
        for arrays, meta in iter_episodes(work, built):
            index = writer.add_episode(arrays, task=meta["song_id"])
            rows.append({"episode_index": index, **episode_row(meta)})
    types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string()}
    schema = pa.schema([(c, types[t]) for c, (t, _) in F.EPISODE_COLUMNS.items()])
    table = pa.Table.from_pylist(rows, schema=schema)
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf, compression="zstd")
    atomic_write_bytes(root / F.EPISODES_TABLE, buf.getvalue().to_pybytes())
    atomic_json(root / F.BUILD_FILE, build_info(card, built, skipped))
    from pianoverse.data.report import render_card

    atomic_write_bytes(root / "README.md", render_card(card, root, rows).encode())
    verify_mod.write_checksums(root)


def synthetic_work(
    work: Path, songs: list[str], episodes: int, frames: int, relabel: int = 0, seed: int = 0
) -> list[dict]:
    """Shards shaped like real ones (writer.synthetic_episode + reward, done, OT), without the simulator.

    For tests of merge / verify / Hub and for the writer benchmark; returns the ``built`` song summaries.
    """
    from pianoverse.data.writer import synthetic_episode

    rng = np.random.default_rng(seed)
    built = []
    for song in songs:
        sdir = song_dir(work, song)
        for source, count in (("expert", episodes), ("relabel", relabel)):
            for k in range(count):
                ep = synthetic_episode(rng, frames)
                arrays = {
                    **ep,
                    F.EXECUTED_ACTION: np.clip(
                        ep[F.ACTION] + rng.normal(0, 0.05, ep[F.ACTION].shape), -1, 1
                    ).astype(np.float32),
                    F.REWARD: rng.random((frames, 1), dtype=np.float32),
                    F.DONE: (np.arange(frames) == frames - 1)[:, None],
                    F.REWARD_TERMS_KEY: rng.random((frames, len(F.REWARD_TERMS)), dtype=np.float32),
                    F.OT_ASSIGNMENT: rng.integers(-1, 88, (frames, F.N_FINGERS)).astype(np.int16),
                }
                m = {
                    "return": float(arrays[F.REWARD].sum()),
                    "length": float(frames),
                    "f1": float(rng.random()),
                }
                meta = {
                    "song_id": song,
                    "specialist_id": "synthetic",
                    "label_source": source,
                    "relabel_round": -1 if source == "expert" else 0,
                    "rollout_index": k,
                    "rollout_seed": k,
                    "action_noise": 0.0,
                    "metrics": m,
                }
                sub = sdir / "expert" if source == "expert" else sdir / "relabel" / "r00"
                save_shard(sub / f"ep-{k:05d}.npz", arrays, meta)
        built.append(
            {
                "song": song,
                "specialist_id": "synthetic",
                "env": {},
                "expert_episodes": episodes,
                "expert_f1": 0.5,
                "skipped": None,
                "relabel": None,
            }
        )
    return built


def synthetic_dataset(
    root: str | Path,
    card_dir: str | Path,
    songs: list[str],
    episodes: int = 2,
    frames: int = 50,
    relabel: int = 1,
    seed: int = 0,
) -> Path:
    """A complete dataset (merge of :func:`synthetic_work` shards with ``card_dir``'s card) at ``root``."""
    root = Path(root)
    with tempfile.TemporaryDirectory() as tmp:
        built = synthetic_work(Path(tmp), songs, episodes, frames, relabel, seed)
        write_dataset(load_card(card_dir), root, Path(tmp), built, [])
    return root


def build_info(card: Card, built: list[dict[str, Any]], skipped: list[dict[str, Any]]) -> dict[str, Any]:
    """meta/pianoverse_build.json: what was built from what (deterministic: no times, no paths)."""
    from pianoverse import __version__

    spec = card.spec
    return {
        **spec.identity(),
        "codebase_version": spec.codebase_version,
        "pianoverse_version": __version__,
        "spec": spec.to_dict(),
        "songs": [
            {
                **{k: s[k] for k in ("song", "specialist_id", "env", "expert_episodes", "expert_f1")},
                "licence": song_licence(s["song"]),
            }
            for s in built
        ],
        "skipped": skipped,
    }
