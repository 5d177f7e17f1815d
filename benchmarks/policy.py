"""Policy speed on this CPU: inference latency per control step and training throughput, per preset.

Latency = one full action chunk (observation tokens + N Euler / DDIM steps), i.e. what a control step costs with
action horizon 1, against the 20 Hz real-time budget of 50 ms [RP1M / OmniPianist control at 0.05 s]. The U-Net
baselines at 10 steps are measured in the same run as the reference rows. Training throughput = samples/s of
forward + backward + AdamW step on random batches of the RP1M layout.

The first table (issue 14 §1) puts every FMT figure beside its limit, measured in the same run: a memory
bandwidth probe (a streaming read of a 512 MB tensor) gives the weight-streaming bound of one Euler step at
batch 1 (bytes of the weights one step reads / bandwidth), and the pre-cache path (the training graph run
once per Euler step) is the baseline. "select_action" is the full control step: LeRobot preprocessor ->
select_action -> postprocessor at batch 1, a fresh chunk every step (n_action_steps = 1). Wall times on a
loaded machine are inflated by waiting for a core, so the thread CPU time is printed beside them (1 thread).
Each weight dtype is measured with the inference graphs of ``--graphs``: ``eager`` (the cached path, one Python
call per op), ``trace`` (the chunk's whole ODE solve as one TorchScript graph) and, when asked for, ``compile``
(the same solve compiled by inductor with its C++ wrapper), so they are compared in the same run.

    .venv/bin/python benchmarks/policy.py            # the full grid (a few minutes on 2 cores)
    .venv/bin/python benchmarks/policy.py --quick    # fewer cells
    .venv/bin/python benchmarks/policy.py --limits-only --threads 1 --fmt-presets fmt-cpu-small
    .venv/bin/python benchmarks/policy.py --limits-only --threads 1 --fmt-presets fmt-cpu-small \
        --dtypes float32 --graphs eager trace compile        # issue 14's fmt-cpu-small goal
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import torch

from pianoverse.policies.fmt.inference import INFERENCE_DTYPES, PACKED_DTYPES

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
    # the warm-up is the timed call itself: a traced / compiled FMT solve is built on its first call
    return 1000 * timed(run, min_time_s, 20, _sync(device))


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


def bandwidth_gbps(mb: int = 512, reps: int = 5) -> tuple[float, float]:
    """Streaming read bandwidth of ``sum`` over a float32 tensor far larger than the last-level cache, in GB/s:
    (by wall time, by CPU time / threads). On a loaded machine the second excludes the waits for a core."""
    x = torch.ones(mb * 2**20 // 4)
    x.sum()
    wall, cpu = [], []
    for _ in range(reps):
        w0, c0 = time.perf_counter(), time.process_time()
        x.sum()
        wall.append(time.perf_counter() - w0)
        cpu.append((time.process_time() - c0) / torch.get_num_threads())
    n = x.numel() * 4 / 1e9
    return n / statistics.median(wall), n / statistics.median(cpu)


def timed_cpu(fn, min_time_s: float, max_iters: int) -> tuple[float, float]:
    """(median wall s, median CPU s of this process) per call, after one warm-up call."""
    fn()
    wall, cpu = [], []
    start = time.perf_counter()
    while len(wall) < max_iters and (not wall or time.perf_counter() - start < min_time_s):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def unit_stats() -> dict[str, dict[str, torch.Tensor]]:
    """Dataset stats that make the processors do their full work (normalise state, min/max the action)."""
    from pianoverse.env import layout

    n_s, n_a = layout.AGENT_POS.size, layout.ACTION_DIM
    return {
        layout.AGENT_POS.lerobot_key: {"mean": torch.zeros(n_s), "std": torch.ones(n_s)},
        "action": {"min": -torch.ones(n_a), "max": torch.ones(n_a)},
    }


def uncached_chunk(policy, obs: dict[str, torch.Tensor], steps: int) -> torch.Tensor:
    """The pre-cache sampler: the training graph (tokens, memory projections, time MLP) once per Euler step."""
    from pianoverse.policies.common import obs_window
    from pianoverse.policies.flow_solvers import integrate

    with torch.no_grad():
        state, env = obs_window(obs, policy.config.n_obs_steps)
        cond = policy.model.encode(state, env)
        b = state.shape[0]
        noise = torch.randn(b, policy.config.horizon, policy.config.output_features["action"].shape[0])
        return integrate(lambda x, t: policy.model(x, torch.full((b,), t), cond), noise, steps)


def preset_limits(
    name: str, threads: list[int], dtypes: list[str], steps: int, graphs: tuple[str, ...] = ("eager",)
) -> list[dict]:
    """Rows of :func:`limits_table` for one preset (printed as they are measured)."""
    from pianoverse.policies.fmt import make_fmt_pre_post_processors

    out = []
    policy = build(name).eval()
    policy.config.num_inference_steps = steps
    small = name.endswith("small")
    pre, post = make_fmt_pre_post_processors(policy.config, unit_stats())
    raw = {k: v[:, -1] for k, v in random_batch(policy, 1).items() if k.startswith("observation")}
    obs = {k: v for k, v in random_batch(policy, 1).items() if k.startswith("observation")}
    for n_threads in threads:
        torch.set_num_threads(n_threads)
        bw_wall, bw = bandwidth_gbps()
        min_t, iters = (1.0, 200) if small else (0.0, 3)

        def ms(fn, min_t=min_t, iters=iters, n_threads=n_threads) -> tuple[float, float]:
            wall, cpu = timed_cpu(fn, min_t, iters)
            return 1e3 * wall, 1e3 * cpu / n_threads

        base = ms(lambda: uncached_chunk(policy, obs, steps))
        for dtype, graph in [
            (d, g) for d in dtypes for g in graphs if not (d in PACKED_DTYPES and g == "trace")
        ]:
            policy.config.inference_dtype, policy.config.inference_graph = dtype, graph
            start = time.perf_counter()  # the first chunk traces / compiles the solve (once per process)
            policy.predict_action_chunk(obs, num_inference_steps=steps)
            first_s = time.perf_counter() - start
            one = ms(lambda: policy.predict_action_chunk(obs, num_inference_steps=1))
            full = ms(lambda: policy.predict_action_chunk(obs, num_inference_steps=steps))

            def control_step():
                policy.reset()
                return post(policy.select_action(pre(raw)))

            sel = ms(control_step)
            # the per-Euler-step cost is the difference of two chunk lengths: undefined for a 1-step table
            per_step = (full[1] - one[1]) / (steps - 1) if steps > 1 else float("nan")
            mb = policy.inference_net().weight_bytes() / 1e6
            bound = mb / bw  # ms: MB / (GB/s)
            row = {
                "preset": name, "dtype": dtype, "graph": graph, "threads": n_threads, "steps": steps,
                "bandwidth_gbps_wall": round(bw_wall, 2), "bandwidth_gbps_cpu": round(bw, 2),
                "mb_per_step": round(mb, 2), "bound_ms": round(bound, 3),
                "cpu_ms_per_euler_step": round(per_step, 3), "x_bound": round(per_step / bound, 2),
                "chunk_ms": [round(x, 2) for x in full], "precache_ms": [round(x, 2) for x in base],
                "select_action_ms": [round(x, 2) for x in sel], "first_chunk_s": round(first_s, 2),
                "load_avg": round(os.getloadavg()[0], 2),
            }  # fmt: skip
            out.append(row)
            print(
                f"| {name} | {dtype} | {graph} | {n_threads} | {bw_wall:.1f} ({bw:.1f}) | {mb:.1f} | {bound:.2f} | "
                f"{per_step:.2f} | {per_step / bound:.2f}x | {_pair(full)} | {_pair(base)} | {_pair(sel)} | "
                f"{sel[1] / BUDGET_MS:.2f}x | {first_s:.1f} |",
                flush=True,
            )
        policy.config.inference_dtype, policy.config.inference_graph = "float32", "eager"
    return out


def _pair(ms: tuple[float, float]) -> str:
    return f"{ms[0]:.1f} ({ms[1]:.1f})"


def limits_table(
    presets: list[str],
    threads: list[int],
    dtypes: list[str],
    steps: int,
    graphs: tuple[str, ...] = ("eager",),
) -> list[dict]:
    """FMT latency at batch 1 beside the budget, the pre-cache baseline and the weight-streaming bound; one row
    per weight dtype x inference graph (eager Python steps, the traced or the compiled solve: ``inference_graph``).
    "first chunk s" is the first call, which traces or compiles the solve."""
    out = []
    head = (
        "| preset | weights | graph | thr | GB/s wall (CPU) | MB/step | bound ms/step | ms/Euler step | x bound | "
        f"chunk {steps} steps ms | pre-cache ms | select_action {steps} steps ms | vs 50 ms | first chunk s |"
    )
    print(f"\n## FMT at batch 1 against its limits (load average {os.getloadavg()[0]:.1f})\n")
    print("Times: median wall (CPU time / threads). The bound and the per-step figure use CPU time.\n")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for name in presets:
        out += preset_limits(name, threads, dtypes, steps, graphs)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="steps 1 and 10 only, one thread setting")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    ap.add_argument("--device", default="cpu", help="cpu or cuda (see benchmarks/policy_gpu.sh)")
    ap.add_argument("--fmt-presets", nargs="+", default=["fmt-cpu-small", "fmt-base"])
    ap.add_argument(
        "--baselines", nargs="*", default=["fm_unet", "ddim"], help="measured at 10 steps, same run"
    )
    ap.add_argument("--train-presets", nargs="*", default=list(TRAIN_PRESETS))
    ap.add_argument(
        "--train-batch", type=int, help="training batch (default: 64 small presets, 16 paper-size)"
    )
    ap.add_argument("--train-threads", type=int, default=1, help="CPU threads for the training rows")
    ap.add_argument("--skip-latency", action="store_true")
    ap.add_argument("--limits-only", action="store_true", help="only the FMT-against-its-limits table")
    ap.add_argument("--dtypes", nargs="+", default=list(INFERENCE_DTYPES), help="FMT inference_dtype")
    ap.add_argument("--limit-steps", type=int, default=10, help="Euler steps of the limits table")
    ap.add_argument(
        "--graphs",
        nargs="+",
        default=["eager", "trace"],
        choices=["eager", "trace", "compile"],
        help="FMT inference_graph rows of the limits table (compile: minutes the first time on a machine)",
    )
    ap.add_argument(
        "--latency-graphs",
        nargs="+",
        default=["eager"],
        choices=["eager", "trace", "compile"],
        help="FMT inference_graph rows of the latency table (the U-Net baselines have one graph, '-')",
    )
    args = ap.parse_args()
    dev = args.device
    steps_grid = [1, 10] if args.quick else [1, 2, 5, 10]
    threads = args.threads[:1] if args.quick or dev != "cpu" else args.threads
    results = {"device": dev, "latency": [], "train": []}
    where = (
        torch.cuda.get_device_name() if dev.startswith("cuda") else f"CPU, {torch.get_num_threads()} threads"
    )
    print(f"torch {torch.__version__} on {where}; budget {BUDGET_MS:.0f} ms per control step")
    if dev == "cpu":
        results["limits"] = limits_table(
            args.fmt_presets, threads, args.dtypes, args.limit_steps, args.graphs
        )
        if args.limits_only:
            if args.json:
                args.json.write_text(json.dumps(results, indent=2))
            return

    grid = [(p, s, g) for p in args.fmt_presets for g in args.latency_graphs for s in steps_grid]
    grid = [] if args.skip_latency else grid + [(p, 10, "-") for p in args.baselines]
    policies = {name: build(name, dev) for name in dict.fromkeys(n for n, _, _ in grid)}
    latency_table(policies, grid, threads, dev, results["latency"])
    train_table(args, policies, dev, where, results["train"])
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


def latency_table(
    policies: dict, grid: list[tuple[str, int, str]], threads: list[int], dev: str, out: list[dict]
) -> None:
    """Per (preset, steps, graph) x batch 1 / 64: ms per control step at each thread count, against the budget."""
    rows = []
    for name, steps, graph in grid:
        if graph != "-":
            policies[name].config.inference_graph = graph
        for b in (1, 64):
            cells = []
            for n_threads in threads:
                torch.set_num_threads(n_threads)
                min_time = 0.3 if name.endswith("small") else 0.0
                ms = latency_ms(policies[name], b, steps, min_time, dev)
                cells.append(ms)
                out.append(
                    {"preset": name, "graph": graph, "batch": b, "steps": steps, "threads": n_threads,
                     "ms": round(ms, 2)}
                )  # fmt: skip
            ok = "yes" if min(cells) <= BUDGET_MS else "no"
            rows.append(
                (name, graph, b, steps, *(f"{c:9.1f}" for c in cells), f"{min(cells) / BUDGET_MS:6.2f}x", ok)
            )
            print("  ", rows[-1], flush=True)

    head = ["preset", "graph", "batch", "steps", *(f"ms ({t} thr)" for t in threads), "vs 50 ms", "real time"]
    if rows:
        on = torch.cuda.get_device_name() if dev.startswith("cuda") else "CPU"
        print(f"\n## Inference latency per control step (one chunk), {on}\n")
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in rows:
            print("| " + " | ".join(str(x).strip() for x in r) + " |")


def train_table(args: argparse.Namespace, policies: dict, dev: str, where: str, out: list[dict]) -> None:
    """Training samples/s (forward + backward + AdamW) of each ``--train-presets`` preset; ``where``: the
    device line printed when not on CPU."""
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
        out.append({"preset": name, "batch": b, "samples_per_s": round(sps, 1), "params": n_params})
        print(f"| {name} | {n_params / 1e6:.1f} M | {b} | {sps:.1f} |", flush=True)


if __name__ == "__main__":
    main()
