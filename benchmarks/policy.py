"""Policy speed on this CPU: inference latency per control step and training throughput, per preset.

Latency = one full action chunk (observation tokens + N Euler / DDIM steps), i.e. what a control step costs with
action horizon 1, against the 20 Hz real-time budget of 50 ms [RP1M / OmniPianist control at 0.05 s]. The U-Net
baselines at 10 steps are measured in the same run as the reference rows. Training throughput = samples/s of
forward + backward + AdamW step on random batches of the RP1M layout.

    .venv/bin/python benchmarks/policy.py            # the full grid (a few minutes on 2 cores)
    .venv/bin/python benchmarks/policy.py --quick    # fewer cells
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
PRESETS = REPO / "policies" / "presets"
BUDGET_MS = 50.0  # 20 Hz control (control timestep 0.05 s) [RP1M-paper App. B; docs/references.md §5]


TRAIN_PRESETS = ("fmt-cpu-small", "fm_unet-cpu-small", "ddim-cpu-small", "fmt-base", "fm_unet", "ddim")


def build(preset: str, device: str = "cpu"):
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.factory import get_policy_class

    from pianoverse.env import layout
    from pianoverse.policies import register_all

    register_all()
    fields = {
        k: v for k, v in json.loads((PRESETS / f"{preset}.json").read_text()).items() if not k.startswith("_")
    }
    ptype = fields.pop("type")
    if "down_dims" in fields:
        fields["down_dims"] = tuple(fields["down_dims"])
    cfg = PreTrainedConfig.get_choice_class(ptype)(
        device=device,
        input_features={
            layout.AGENT_POS.lerobot_key: PolicyFeature(FeatureType.STATE, (layout.AGENT_POS.size,)),
            layout.ENVIRONMENT_STATE.lerobot_key: PolicyFeature(
                FeatureType.ENV, (layout.ENVIRONMENT_STATE.size,)
            ),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (layout.ACTION_DIM,))},
        **fields,
    )
    return get_policy_class(ptype)(cfg).to(device)


def random_batch(policy, b: int, device: str = "cpu") -> dict[str, torch.Tensor]:
    from pianoverse.env import layout

    t, h = policy.config.n_obs_steps, policy.config.horizon
    return {
        layout.AGENT_POS.lerobot_key: torch.randn(b, t, layout.AGENT_POS.size, device=device),
        layout.ENVIRONMENT_STATE.lerobot_key: (
            torch.rand(b, t, layout.ENVIRONMENT_STATE.size, device=device) < 0.05
        ).float(),
        "action": torch.rand(b, h, layout.ACTION_DIM, device=device) * 2 - 1,
        "action_is_pad": torch.zeros(b, h, dtype=torch.bool, device=device),
    }


def timed(fn, min_time_s: float, max_iters: int, sync=lambda: None, warmup=None) -> float:
    """Median seconds per call after one warm-up call; at least one timed call, stops after min_time_s."""
    (warmup or fn)()
    sync()
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < max_iters and (not times or time.perf_counter() - start < min_time_s):
        t0 = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _sync(device: str):
    return torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)


def latency_ms(policy, batch: int, steps: int, min_time_s: float, device: str = "cpu") -> float:
    obs = {k: v for k, v in random_batch(policy, batch, device).items() if k.startswith("observation")}
    policy.eval()
    run = lambda: policy.predict_action_chunk(obs, num_inference_steps=steps)  # noqa: E731
    warm = lambda: policy.predict_action_chunk(obs, num_inference_steps=1)  # noqa: E731  (cheap warm-up)
    return 1000 * timed(run, min_time_s, 20, _sync(device), warm)


def train_samples_per_s(policy, batch: int, min_time_s: float, device: str = "cpu") -> float:
    """The policy's own autocast applies (bf16 on CUDA for presets with dtype bfloat16)."""
    data = random_batch(policy, batch, device)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4, weight_decay=1e-3)
    policy.train()

    def step():
        loss, _ = policy.forward(data)
        opt.zero_grad()
        loss.backward()
        opt.step()

    return batch / timed(step, min_time_s, 10, _sync(device))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="steps 1 and 10 only, one thread setting")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    ap.add_argument("--device", default="cpu", help="cpu or cuda (see benchmarks/policy_gpu.sh)")
    ap.add_argument("--fmt-presets", nargs="+", default=["fmt-cpu-small", "fmt-base"])
    ap.add_argument(
        "--baselines", nargs="+", default=["fm_unet", "ddim"], help="measured at 10 steps, same run"
    )
    ap.add_argument("--train-presets", nargs="+", default=list(TRAIN_PRESETS))
    ap.add_argument(
        "--train-batch", type=int, help="training batch (default: 64 small presets, 16 paper-size)"
    )
    ap.add_argument("--train-threads", type=int, default=1, help="CPU threads for the training rows")
    ap.add_argument("--skip-latency", action="store_true")
    args = ap.parse_args()
    dev = args.device
    steps_grid = [1, 10] if args.quick else [1, 2, 5, 10]
    threads = args.threads[:1] if args.quick or dev != "cpu" else args.threads
    rows, results = [], {"device": dev, "latency": [], "train": []}
    where = (
        torch.cuda.get_device_name() if dev.startswith("cuda") else f"CPU, {torch.get_num_threads()} threads"
    )
    print(f"torch {torch.__version__} on {where}; budget {BUDGET_MS:.0f} ms per control step")

    grid = [(p, s) for p in args.fmt_presets for s in steps_grid] + [(p, 10) for p in args.baselines]
    grid = [] if args.skip_latency else grid
    policies = {name: build(name, dev) for name in dict.fromkeys(n for n, _ in grid)}
    for name, steps in grid:
        for b in (1, 64):
            cells = []
            for n_threads in threads:
                torch.set_num_threads(n_threads)
                min_time = 0.3 if name.endswith("small") else 0.0
                ms = latency_ms(policies[name], b, steps, min_time, dev)
                cells.append(ms)
                results["latency"].append(
                    {"preset": name, "batch": b, "steps": steps, "threads": n_threads, "ms": round(ms, 2)}
                )
            ok = "yes" if min(cells) <= BUDGET_MS else "no"
            rows.append(
                (name, b, steps, *(f"{c:9.1f}" for c in cells), f"{min(cells) / BUDGET_MS:6.2f}x", ok)
            )
            print("  ", rows[-1], flush=True)

    head = ["preset", "batch", "steps", *(f"ms ({t} thr)" for t in threads), "vs 50 ms", "real time"]
    if rows:
        print(f"\n## Inference latency per control step (one chunk), {where}\n")
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in rows:
            print("| " + " | ".join(str(x).strip() for x in r) + " |")

    if dev == "cpu":
        torch.set_num_threads(args.train_threads)
        where = f"CPU, {args.train_threads} thread(s)"
    print(f"\n## Training throughput, {where}, forward + backward + AdamW\n")
    print("| preset | params | batch | samples/s |")
    print("|---|---|---|---|")
    for name in args.train_presets:
        policy = policies.get(name) or build(name, dev)
        b = args.train_batch or (64 if name.endswith("small") else 16)
        sps = train_samples_per_s(policy, b, 1.0 if name.endswith("small") or dev != "cpu" else 0.0, dev)
        n_params = sum(p.numel() for p in policy.parameters())
        results["train"].append(
            {"preset": name, "batch": b, "samples_per_s": round(sps, 1), "params": n_params}
        )
        print(f"| {name} | {n_params / 1e6:.1f} M | {b} | {sps:.1f} |", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
