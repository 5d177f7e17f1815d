"""Where the IK specialist loses key F1: every goal step of a song, sorted by what the controller did about it.

    .venv/bin/python experiments/ik_misses/ik_misses.py            # specialists-14 (train-12 + 2 robopianist songs)
    .venv/bin/python experiments/ik_misses/ik_misses.py --songs seg-2958ea084375,ood-100 --workers 2
    .venv/bin/python experiments/ik_misses/ik_misses.py --ik-options '{"lift_wrong": true}'   # IKConfig fields as JSON

One deterministic episode per song (the env and seed of ``pianoverse eval --policy ik``). Each (step, key) the goal
holds down is one of:

* **hit**: the key is down;
* **no finger**: no finger plans the note at that step (the plan skipped it as out of the hand's reach, or no
  finger of a fitting hand was free at its onset);
* **not sent down**: a finger plans it, but is not sent down: it is still more than the key's tolerance across
  from it (the median distance across is printed), in front of the key, or held up a step to re-strike the key.
  Also printed: how often the IK's own solution of that step is over the key (then the hand lags its command;
  else the QP did not put it there), how often the finger's hand holds down a key the goal holds up (a false press
  nearest, across the keys, to one of its fingertips: a finger pressed into a key holds the hand by friction), and
  a second table of the joint that carries the largest share of the
  fingertip's gap across the keys (``J_y (q_ik - q)`` at the measured pose) and how often its command is at the end
  of its range;
* **pressed short**: the finger was sent down and the key is not fully down (robopianist counts a key within
  0.5 deg of its travel); the median fraction of the key's travel reached is printed.

The false presses (keys down that the goal holds up) are counted per goal step. The table says which part of the
controller to work on: the plan (no finger), the reach (not sent down) or the press (pressed short). The
figures are in ``docs/results/ik_misses.md``.
"""

from __future__ import annotations

import argparse
import os
import statistics
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

DEFAULT_SONGS = "specialists-14"  # train-12 + the two robopianist songs (music.selector.SONG_SETS)
KINDS = ("hit", "no finger", "not sent down", "pressed short")


def lagging_joint(hand, q: np.ndarray, q_ik: np.ndarray, tip: int, data) -> tuple[int, float]:
    """The qpos address of the joint whose motion to the IK solution moves fingertip ``tip`` most across the keys
    (world y, linearised at the measured pose ``q``), and its share of the summed contributions."""
    import mujoco

    model = hand.model
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jac, None, int(hand.tip_sites[tip]))
    contrib = np.abs(jac[1] * (q_ik - q))  # the hands' joints are hinges and slides: nv == nq
    j = int(np.argmax(contrib))
    return j, float(contrib[j] / max(contrib.sum(), 1e-12))


def classify(job: tuple[str, dict]) -> dict:
    """One IK episode on ``song`` with IK ``options``: the count of each kind, the false presses, and the medians
    named above."""
    song, options = job
    import mujoco

    from pianoverse.control.ik import HAND_BLOCKS, IKController
    from pianoverse.control.schedule import FINGERS_PER_HAND
    from pianoverse.env import layout
    from pianoverse.eval.rollout import make_env

    env = make_env(song, {}, None)
    base = env.unwrapped
    ctrl = IKController.from_env(base, options)
    key_joints = base.physics.bind(base.piano_task.piano.joints)
    travel = np.asarray(key_joints.range)[:, 1]
    counts = dict.fromkeys(KINDS, 0)
    across, reached, false_presses, solved_over, held_down = [], [], 0, [], []
    joints: dict[str, list[tuple[float, bool]]] = {}  # lagging joint -> (its share, command at a range end)
    hands = [h.hand for h in ctrl.hands]
    datas = [mujoco.MjData(h.model) for h in hands]
    tolerance = ctrl.press_tolerance
    obs, _ = env.reset(seed=0)
    ctrl.reset(0)
    done = False
    while not done:
        agent = np.asarray(obs[layout.AGENT_POS.key])
        tips = agent[layout.AGENT_POS["fingertip_positions"].slice].reshape(layout.N_FINGERTIPS, 3)
        action = ctrl.act(obs)
        solved = ctrl.solved_fingertips()
        plan = {key: (f, down) for f, (key, down) in enumerate(ctrl.finger_plan()) if key is not None}
        obs, _r, term, trunc, info = env.step(action)
        goal, on = info["goal_keys"].astype(bool), info["key_activation"].astype(bool)
        false_presses += int((on & ~goal).sum())
        # the hand of the fingertip nearest (across the keys) to each key held down that the goal holds up
        wrong = np.flatnonzero(on & ~goal)
        near = np.abs(tips[:, 1][None, :] - ctrl.press_points[wrong, 1][:, None]).argmin(axis=1)
        anchored = {int(f) // FINGERS_PER_HAND for f in near}
        angles = np.asarray(key_joints.qpos)
        for k in np.flatnonzero(goal):
            if on[k]:
                counts["hit"] += 1
            elif k not in plan:
                counts["no finger"] += 1
            elif not plan[k][1]:
                counts["not sent down"] += 1
                f = plan[k][0]
                across.append(abs(tips[f, 1] - ctrl.press_points[k, 1]))
                solved_over.append(abs(solved[f, 1] - ctrl.press_points[k, 1]) < tolerance[k])
                h = f // FINGERS_PER_HAND
                held_down.append(h in anchored)
                hand = hands[h]
                q = hand.joints_from_obs(agent[layout.AGENT_POS[HAND_BLOCKS[h]].slice])
                j, share = lagging_joint(hand, q, ctrl.solution()[h], f % FINGERS_PER_HAND, datas[h])
                rows = np.flatnonzero(hand.actuation[:, j])
                cmd = action[h * hand.model.nu : (h + 1) * hand.model.nu][rows]
                joint = int(np.flatnonzero(hand.model.jnt_qposadr == j)[0])
                name = mujoco.mj_id2name(hand.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
                if name[:3] not in ("rh_", "lh_"):  # the forearm slides
                    name = f"{HAND_BLOCKS[h][:2]}_{name}"
                joints.setdefault(name, []).append((share, bool(rows.size and np.any(np.abs(cmd) >= 0.999))))
            else:
                counts["pressed short"] += 1
                reached.append(float(angles[k] / travel[k]))
        done = bool(term or trunc)
    env.close()
    return {"song": song, "counts": counts, "false": false_presses, "across": across, "reached": reached,
            "solved_over": solved_over, "held_down": held_down, "joints": joints}  # fmt: skip


def _median(xs: list[float], scale: float = 1.0) -> str:
    return f"{statistics.median(xs) * scale:.1f}" if xs else "-"


def _fraction(flags: list[bool]) -> str:
    return f"{np.mean(flags):.2f}" if flags else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--songs", default=DEFAULT_SONGS, help="a song SELECTOR (pianoverse.music.select)")
    ap.add_argument("--ik-options", default="{}", help="IKConfig fields as JSON")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from pianoverse.control.ik import options_from_json
    from pianoverse.music.selector import SelectionError, select

    try:
        songs = select(args.songs)
        options = options_from_json(args.ik_options)
    except (SelectionError, ValueError) as e:
        raise SystemExit(f"ik_misses: {e}") from None
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(classify, [(song, options) for song in songs]))
    head = [
        "song",
        "goal steps",
        *KINDS,
        "false / goal",
        "not sent: median mm across",
        "not sent: IK solution over the key",
        "not sent: its hand holds a wrong key down",
        "short: median travel %",
    ]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    total = dict.fromkeys(KINDS, 0)
    for r in rows:
        n = max(sum(r["counts"].values()), 1)
        for k in KINDS:
            total[k] += r["counts"][k]
        cells = [r["song"], str(n), *(f"{r['counts'][k] / n:.2f}" for k in KINDS), f"{r['false'] / n:.2f}"]
        over, held = _fraction(r["solved_over"]), _fraction(r["held_down"])
        print(
            "| "
            + " | ".join([*cells, _median(r["across"], 1000), over, held, _median(r["reached"], 100)])
            + " |"
        )
    n = max(sum(total.values()), 1)
    fractions = [f"{total[k] / n:.2f}" for k in KINDS]
    false = sum(r["false"] for r in rows) / n
    across = [x for r in rows for x in r["across"]]
    reached = [x for r in rows for x in r["reached"]]
    over = _fraction([x for r in rows for x in r["solved_over"]])
    held = _fraction([x for r in rows for x in r["held_down"]])
    print(f"| all ({len(rows)} songs) | {n} | " + " | ".join(fractions) + f" | {false:.2f} | "
          f"{_median(across, 1000)} | {over} | {held} | {_median(reached, 100)} |")  # fmt: skip
    joints: dict[str, list[tuple[float, bool]]] = {}
    for r in rows:
        for name, xs in r["joints"].items():
            joints.setdefault(name, []).extend(xs)
    total_not_sent = max(sum(len(xs) for xs in joints.values()), 1)
    print("\nNot sent down: the joint carrying the largest share of the fingertip's gap across the keys")
    print("| joint | of the not-sent-down steps | its median share of the gap | its command at a range end |")
    print("|---|---|---|---|")
    for name, xs in sorted(joints.items(), key=lambda kv: -len(kv[1]))[:8]:
        share = statistics.median(x for x, _ in xs)
        print(f"| {name} | {len(xs) / total_not_sent:.2f} | {share:.2f} | {_fraction([s for _, s in xs])} |")


if __name__ == "__main__":
    main()
