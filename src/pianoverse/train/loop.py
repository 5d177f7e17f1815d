"""The training loop for data sources that are not LeRobot's own: LeRobot's building blocks, our dataset.

``lerobot-train`` builds its dataset with ``make_train_eval_datasets(cfg)`` and has no hook for another one, so
``pianoverse train`` with ``data_source: windowed`` (or any registered source) runs this loop instead of
patching LeRobot's module. It is ``lerobot_train.train`` reduced to what offline training of our policies
needs, built from the same LeRobot functions: ``make_policy``, ``make_pre_post_processors``,
``make_optimizer_and_scheduler``, ``update_policy`` (forward, backward, clipping, optimiser and scheduler
step), ``EpisodeAwareSampler`` + ``compute_sampler_state`` (data order and sample-exact resume),
``MetricsTracker``, ``save_checkpoint`` / ``load_training_state`` (the same checkpoint layout, so
``lerobot-eval``, ``--resume`` and ``from_pretrained`` work on its output) and ``accelerate``.

What it leaves out, with a clear error if asked for: evaluation in an env during training (``--env.*``;
use ``pianoverse eval`` on the checkpoints), held-out loss (``dataset.eval_split``), PEFT, reward models,
sample weighting, FSDP and Hub checkpoint pushes mid-run.

Several processes: under ``accelerate launch --num_processes N`` every rank builds the same sampler
permutation (a function of seed and epoch) and ``accelerator.prepare`` deals its batches out
(``BatchSamplerShard``), so each rank gathers only its own frames from the memory-mapped windows, and DDP
averages the gradients: ``batch_size`` is per process, the global batch is ``N * batch_size``, as in
``lerobot-train``.

``PIANOVERSE_TRAIN_TRACE=DIR`` writes ``DIR/rank<r>.jsonl``: per step the frame indices the rank trained on
and its loss, and at the end a checksum of the weights (to audit sharding and gradient sync).
"""

# no `from __future__ import annotations`: LeRobot's parser.wrap reads train()'s annotation as a class
import json
import logging
import os
import sys
import threading
import time
from itertools import cycle
from pathlib import Path
from typing import Any

import torch
from lerobot.configs import parser
from lerobot.configs.train import TrainPipelineConfig

from pianoverse.errors import InputError
from pianoverse.train.progress import OnProgress, Reporter
from pianoverse.train.sources import DataSource

TRACE_ENV = "PIANOVERSE_TRAIN_TRACE"


class UnsupportedConfigError(InputError):
    """The config asks for a lerobot-train feature this loop does not implement (the message names it)."""


def _unsupported(cfg: TrainPipelineConfig) -> None:
    """Refuse the lerobot-train features this loop does not implement, naming the flag."""
    checks = {
        "--env.* (eval in an env during training; run `pianoverse eval` on the checkpoints)": cfg.env
        is not None,
        "--dataset.eval_split": bool(cfg.dataset.eval_split),
        "--dataset.streaming": bool(cfg.dataset.streaming),
        "--peft.*": cfg.peft is not None,
        "--sample_weighting.*": cfg.sample_weighting is not None,
        "--save_checkpoint_to_hub": bool(getattr(cfg, "save_checkpoint_to_hub", False)),
        "reward model training": bool(cfg.is_reward_model_training),
    }
    asked = [name for name, on in checks.items() if on]
    if asked:
        raise UnsupportedConfigError(
            f"this data source trains with pianoverse.train.loop, which does not support {asked}"
        )


def _accelerator(cfg: TrainPipelineConfig) -> Any:
    """The Accelerator lerobot-train makes: precision from ``policy.dtype``, CPU when ``policy.device=cpu``."""
    from accelerate import Accelerator
    from accelerate.utils import DistributedDataParallelKwargs

    mixed = {"bfloat16": "bf16", "float16": "fp16", "float32": "no"}.get(getattr(cfg.policy, "dtype", None))
    return Accelerator(
        step_scheduler_with_optimizer=False,
        mixed_precision=mixed,
        kwargs_handlers=[DistributedDataParallelKwargs(find_unused_parameters=True)],
        cpu=cfg.policy.device == "cpu",
    )


TEARDOWN_TIMEOUT_S = 60.0


def _end_training(accelerator: Any, timeout_s: float = TEARDOWN_TIMEOUT_S) -> None:
    """Every rank leaves together, and a hung process-group teardown cannot hold the launcher forever.

    ``destroy_process_group`` on gloo now and then never returns on one rank once its peer has left (see
    pytorch/pytorch#75097). The barrier makes the ranks enter the teardown together; should one still hang, the
    run's outputs (checkpoint, progress ``done``) are already on disk, so after ``timeout_s`` the process logs
    why and exits with status 0 rather than waiting for the launcher's timeout.
    """
    accelerator.wait_for_everyone()
    if accelerator.num_processes == 1:
        accelerator.end_training()
        return

    def _abandon() -> None:
        logging.warning(
            f"process-group teardown did not end within {timeout_s:g} s; exiting (the run is saved)"
        )
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)

    watchdog = threading.Timer(timeout_s, _abandon)
    watchdog.daemon = True
    watchdog.start()
    try:
        accelerator.end_training()
    finally:
        watchdog.cancel()


class _Trace:
    """``PIANOVERSE_TRAIN_TRACE``: one JSON line per step (frames, loss) per rank; nothing when unset."""

    def __init__(self, rank: int) -> None:
        root = os.environ.get(TRACE_ENV)
        self.file = None
        if root:
            Path(root).mkdir(parents=True, exist_ok=True)
            self.file = (Path(root) / f"rank{rank}.jsonl").open("a")

    def step(self, step: int, batch: dict[str, Any], loss: float) -> None:
        if self.file is not None:
            frames = [int(i) for i in batch["index"].reshape(-1).tolist()] if "index" in batch else []
            self.file.write(json.dumps({"step": step, "frames": frames, "loss": loss}) + "\n")

    def close(self, policy: torch.nn.Module) -> None:
        if self.file is not None:
            total = float(sum(p.detach().double().sum() for p in policy.parameters()))
            self.file.write(json.dumps({"weights_sum": total}) + "\n")
            self.file.close()


def _processors(cfg: TrainPipelineConfig, dataset: Any, accelerator: Any) -> tuple[Any, Any]:
    """The policy's pre/post processors, as lerobot-train makes them (dataset stats unless resuming weights)."""
    from lerobot.policies import make_pre_post_processors

    pretrained = cfg.policy.pretrained_path
    processor_kwargs: dict[str, Any] = {}
    if not (pretrained and cfg.resume):
        processor_kwargs["dataset_stats"] = dataset.meta.stats
    if pretrained is not None:
        processor_kwargs["preprocessor_overrides"] = {"device_processor": {"device": accelerator.device.type}}
    return make_pre_post_processors(policy_cfg=cfg.policy, pretrained_path=pretrained, **processor_kwargs)


def _dataloader(cfg: TrainPipelineConfig, dataset: Any, step: int, accelerator: Any) -> Any:
    """LeRobot's episode-aware sampler over ``dataset``, fast-forwarded to ``step`` on resume."""
    from lerobot.datasets import EpisodeAwareSampler, compute_sampler_state

    sampler = EpisodeAwareSampler(
        dataset.meta.episodes["dataset_from_index"],
        dataset.meta.episodes["dataset_to_index"],
        episode_indices_to_use=dataset.episodes,
        drop_n_last_frames=getattr(cfg.policy, "drop_n_last_frames", 0),
        shuffle=True,
        seed=cfg.seed if cfg.seed is not None else 0,
        absolute_to_relative_idx=dataset.absolute_to_relative_idx,
    )
    if cfg.resume and step > 0:  # same data order as an uninterrupted run (same world size and batch)
        sampler.load_state_dict(
            compute_sampler_state(step, len(sampler), cfg.batch_size, accelerator.num_processes)
        )
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=cfg.batch_size,
        sampler=sampler,
        num_workers=cfg.num_workers,
        collate_fn=getattr(dataset, "collate_fn", None),
        pin_memory=accelerator.device.type == "cuda",
        drop_last=False,
    )


def _tracker(cfg: TrainPipelineConfig, dataset: Any, step: int, accelerator: Any) -> Any:
    from lerobot.utils.logging_utils import AverageMeter, MetricsTracker

    meters = {
        "loss": AverageMeter("loss", ":.3f", reduction="mean"),
        "grad_norm": AverageMeter("grdn", ":.3f"),
        "lr": AverageMeter("lr", ":0.1e"),
        "update_s": AverageMeter("updt_s", ":.3f", reduction="max"),
        "dataloading_s": AverageMeter("data_s", ":.3f", reduction="max"),
    }
    return MetricsTracker(
        cfg.batch_size, dataset.num_frames, dataset.num_episodes, meters, initial_step=step,
        accelerator=accelerator,
    )  # fmt: skip


class _Run:
    """The pieces of one run that the steps, checkpoints and the final push share."""

    def __init__(self, cfg: TrainPipelineConfig, data_source: DataSource) -> None:
        from lerobot.common.train_utils import load_training_state
        from lerobot.optim.factory import make_optimizer_and_scheduler
        from lerobot.policies import make_policy
        from lerobot.utils.random_utils import set_seed
        from lerobot.utils.utils import init_logging

        self.cfg = cfg
        self.accelerator = accelerator = _accelerator(cfg)
        init_logging(accelerator=accelerator)
        self.main = accelerator.is_main_process
        if cfg.seed is not None:
            set_seed(cfg.seed, accelerator=accelerator)
        if self.main:  # the main rank builds the frame cache first; the others then open it
            self.dataset, _ = data_source(cfg)
        accelerator.wait_for_everyone()
        if not self.main:
            self.dataset, _ = data_source(cfg)
        self.policy = make_policy(cfg=cfg.policy, ds_meta=self.dataset.meta, rename_map=cfg.rename_map)
        self.preprocessor, self.postprocessor = _processors(cfg, self.dataset, accelerator)
        self.optimizer, self.lr_scheduler = make_optimizer_and_scheduler(cfg, self.policy)
        self.step = 0
        if cfg.resume:
            self.step, self.optimizer, self.lr_scheduler = load_training_state(
                cfg.checkpoint_path, self.optimizer, self.lr_scheduler
            )
        dataloader = _dataloader(cfg, self.dataset, self.step, accelerator)
        self.policy, self.optimizer, self.dataloader, self.lr_scheduler = accelerator.prepare(
            self.policy, self.optimizer, dataloader, self.lr_scheduler
        )

    def save_checkpoint(self) -> None:
        from lerobot.common.train_utils import (
            get_step_checkpoint_dir,
            save_checkpoint,
            update_last_checkpoint,
        )

        cfg, accelerator = self.cfg, self.accelerator
        if self.main:
            checkpoint_dir = get_step_checkpoint_dir(cfg.output_dir, cfg.steps, self.step)
            save_checkpoint(
                checkpoint_dir=checkpoint_dir, step=self.step, cfg=cfg, policy=accelerator.unwrap_model(self.policy),
                optimizer=self.optimizer, scheduler=self.lr_scheduler, preprocessor=self.preprocessor,
                postprocessor=self.postprocessor, num_processes=accelerator.num_processes,
                batch_size=cfg.batch_size,
            )  # fmt: skip
            update_last_checkpoint(checkpoint_dir)
        accelerator.wait_for_everyone()

    def push_to_hub(self) -> None:
        if self.main and getattr(self.cfg.policy, "push_to_hub", False):
            unwrapped = self.accelerator.unwrap_model(self.policy)
            unwrapped.push_model_to_hub(self.cfg, dataset_meta=self.dataset.meta)
            self.preprocessor.push_to_hub(self.cfg.policy.repo_id)
            self.postprocessor.push_to_hub(self.cfg.policy.repo_id)


@parser.wrap()
def train(
    cfg: TrainPipelineConfig, data_source: DataSource | None = None, on_progress: OnProgress | None = None
) -> None:
    """Offline training of ``cfg.policy`` on ``data_source(cfg)``'s train set (see the module docstring).

    Progress goes to ``<output_dir>/train_progress.json`` and, in this process, to ``on_progress``.
    """
    from lerobot.common.train_utils import should_save_checkpoint
    from lerobot.scripts.lerobot_train import update_policy

    if data_source is None:
        raise UnsupportedConfigError(
            "pianoverse.train.loop.train needs a data_source (a function cfg -> (train_set, None))"
        )
    cfg.validate()
    _unsupported(cfg)
    run = _Run(cfg, data_source)
    accelerator, policy, main = run.accelerator, run.policy, run.main
    tracker = _tracker(cfg, run.dataset, run.step, accelerator)
    trace = _Trace(accelerator.process_index)
    report = Reporter(cfg.output_dir, cfg.steps, main, on_progress)
    if main:
        logging.info(
            f"pianoverse.train.loop: {cfg.steps} steps, batch {cfg.batch_size} x {accelerator.num_processes} "
            f"process(es), {run.dataset.num_frames} frames, output {cfg.output_dir}"
        )
    report(run.step)
    loss = None
    batches = cycle(run.dataloader)
    policy.train()
    for _ in range(run.step, cfg.steps):
        t0 = time.perf_counter()
        raw = next(batches)
        batch = run.preprocessor(raw)
        tracker.dataloading_s = time.perf_counter() - t0
        tracker, _ = update_policy(
            tracker, policy, batch, run.optimizer, cfg.optimizer.grad_clip_norm, accelerator=accelerator,
            lr_scheduler=run.lr_scheduler,
        )  # fmt: skip
        run.step += 1
        trace.step(run.step, raw, float(tracker.loss.val))
        tracker.step()
        if cfg.log_freq > 0 and run.step % cfg.log_freq == 0:
            tracker.reduce_across_ranks()
            if main:
                logging.info(tracker)
            loss = float(tracker.loss.avg)
            report(run.step, loss)
            tracker.reset_averages()
        if cfg.save_checkpoint and should_save_checkpoint(run.step, cfg.save_freq, cfg.steps):
            run.save_checkpoint()
    trace.close(accelerator.unwrap_model(policy))
    run.push_to_hub()
    report(run.step, loss, done=True)
    _end_training(accelerator)


def main(argv: list[str] | None = None) -> None:
    """``python -m pianoverse.train.loop --data_source=windowed <lerobot-train flags>``: what ``pianoverse
    train`` runs for a recipe whose data source is not ``lerobot`` (``--dry-run`` prints this command)."""

    from lerobot.utils.import_utils import register_third_party_plugins

    from pianoverse.policies import register_all
    from pianoverse.train.sources import DATA_SOURCES, LEROBOT

    args = list(sys.argv[1:] if argv is None else argv)
    names = [a.split("=", 1)[1] for a in args if a.startswith("--data_source=")]
    name = names[-1] if names else "windowed"
    if name == LEROBOT or name not in DATA_SOURCES:
        known = sorted(k for k in DATA_SOURCES if k != LEROBOT)
        raise SystemExit(f"error: --data_source={name!r}: one of {known} (for 'lerobot' run lerobot-train)")
    register_third_party_plugins()
    register_all()
    sys.argv = [__name__, *(a for a in args if not a.startswith("--data_source="))]
    train(data_source=DATA_SOURCES[name])


if __name__ == "__main__":
    main()
