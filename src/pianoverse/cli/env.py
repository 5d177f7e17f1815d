"""``pianoverse env``: roll out the piano env, print its observation layout, describe a song's task."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pianoverse.cli.common import USAGE, fail, reported

env_app = typer.Typer(
    help="The piano env: rollouts with video / audio, the observation layout.", no_args_is_help=True
)


def register(app: typer.Typer) -> None:
    app.add_typer(env_app, name="env")


def _make_env(song: str, steps: int | None, render: bool):
    """The bare :class:`~pianoverse.env.gym_env.PianoEnv` (its attributes describe the task)."""
    from pianoverse.env import make

    options = {"max_episode_steps": steps} if steps else {}
    with reported(ValueError, code=USAGE):  # an unknown song (SelectionError and the env's own ValueError)
        return make(song, options=options, render_mode="rgb_array" if render else None).unwrapped


@env_app.command()
def rollout(
    song: Annotated[str, typer.Option("--song", help="Segment id, robopianist/<Name> or a .mid path.")],
    out: Annotated[Path, typer.Option("--out", help="Output directory (metrics.json, video, audio).")],
    policy: Annotated[str, typer.Option("--policy", help="random | zero | ik | plan")] = "random",
    video: Annotated[
        bool, typer.Option("--video", help="Write rollout.mp4 (MuJoCo offscreen; slow on CPU).")
    ] = False,
    audio: Annotated[
        bool,
        typer.Option("--audio", help="Write played.mid + played.wav (+ rollout_audio.mp4 with --video)."),
    ] = False,
    steps: Annotated[
        int | None, typer.Option("--steps", min=1, help="Cap the episode at N control steps.")
    ] = None,
    seed: Annotated[int, typer.Option("--seed")] = 0,
) -> None:
    """Run one episode, print the metrics, write metrics.json and optional media."""
    from rich.console import Console
    from rich.progress import Progress

    from pianoverse.env import media
    from pianoverse.env.rollout import run_episode

    if policy not in ("random", "zero", "ik", "plan"):
        fail(f"--policy must be 'random', 'zero', 'ik' or 'plan', got {policy!r}", USAGE)
    env = _make_env(song, steps, video)
    act = _actor(policy, env, seed)
    with Progress(transient=True) as bar:
        job = bar.add_task(f"{song} ({policy})", total=env.max_episode_steps)
        result = run_episode(
            env, act, seed=seed, render=video, progress=lambda i, n: bar.update(job, completed=i)
        )

    out.mkdir(parents=True, exist_ok=True)
    report = {
        "song": song,
        "task_description": env.task_description,
        "policy": policy,
        "seed": seed,
        "steps": result.steps,
        "terminated": result.terminated,
        "total_reward": result.total_reward,
        "reward_terms_sum": result.reward_terms,
        "metrics": result.metrics,
        "options": env.options.to_dict(),
    }
    media.write_json(report, out / "metrics.json")
    written = [out / "metrics.json"]
    fps = env.metadata["render_fps"]
    if video:
        written.append(media.write_video(result.frames, out / "rollout.mp4", fps))
    if audio:
        messages = media.played_messages(env)
        written.append(media.write_midi(messages, out / "played.mid"))
        wav = media.synthesize(messages, duration_s=result.steps * env.options.control_timestep)
        written.append(media.write_wav(wav, out / "played.wav"))
        if video:
            written.append(media.mux(out / "rollout.mp4", out / "played.wav", out / "rollout_audio.mp4"))
    env.close()

    console = Console()
    console.print(
        _metrics_table(result.metrics, f"{song}: {result.steps} steps, reward {result.total_reward:.2f}")
    )
    for path in written:
        console.print(f"wrote {path}")


def _actor(policy: str, env, seed: int):
    """The step function of ``--policy``: the IK, the plan expert (planned first), or random / zero."""
    from pianoverse.env.rollout import simple_policy

    if policy == "ik":
        from pianoverse.control import IKController

        ctrl = IKController.from_env(env)
        ctrl.reset(seed)
        return ctrl.act
    if policy == "plan":  # plans the song first (pianoverse.control.plan), then plays it
        from pianoverse.control.plan.policy import PlanPolicy

        with reported():
            expert = PlanPolicy()
            expert.bind_env(env)
        expert.reset(seed)
        return expert.act
    return simple_policy(policy, env.action_space.shape[0], seed)


def _metrics_table(metrics: dict[str, float], title: str):
    from rich.table import Table

    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for k, v in metrics.items():
        table.add_row(k, f"{v:.4f}" if isinstance(v, float) and not v.is_integer() else f"{v:g}")
    return table


@env_app.command()
def layout() -> None:
    """Print the 1144-d observation layout (LeRobot feature, slice name, start, size, meaning)."""
    from rich.console import Console
    from rich.table import Table

    from pianoverse.env import layout as lay

    table = Table(title=f"observation layout ({lay.OBSERVATION_DIM}-d), action {lay.ACTION_DIM}-d")
    for col in ("feature", "name", "start", "size", "meaning"):
        table.add_column(col, justify="right" if col in ("start", "size") else "left")
    for row in lay.table():
        table.add_row(*(str(row[c]) for c in ("feature", "name", "start", "size", "meaning")))
    Console(width=160).print(table)


@env_app.command()
def info(
    song: Annotated[str, typer.Option("--song", help="Segment id, robopianist/<Name> or a .mid path.")],
) -> None:
    """Describe the task a song makes: episode length, notes, spaces, options."""
    from rich.console import Console

    env = _make_env(song, None, False)
    task = env.piano_task
    n_notes = sum(len(step) for step in task.notes)
    console = Console()
    console.print(f"[bold]{song}[/bold]: {env.task_description}")
    console.print(
        f"song steps {task.n_song_steps} at {1 / env.options.control_timestep:g} Hz, episode "
        f"{env.max_episode_steps} steps, {n_notes} note-steps"
    )
    console.print(
        f"observation { ({k: v.shape for k, v in env.observation_space.items()}) }, "
        f"action {env.action_space.shape}"
    )
    console.print(f"options {env.options.to_dict()}")
    env.close()
