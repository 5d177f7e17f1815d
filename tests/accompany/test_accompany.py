"""The accompanist (issue 15 §2-3): the schedule, the live goal in the env, the live-port path and the CLI."""

from __future__ import annotations

import json

import mido
import numpy as np
import pytest
from typer.testing import CliRunner

from pianoverse.accompany.players import LiveGoal, OraclePlayer
from pianoverse.accompany.run import make_player, run_accompany
from pianoverse.accompany.schedule import AccompanimentSchedule
from pianoverse.accompany.session import DT, EventSource, PortSource, accompany
from pianoverse.cli import app
from pianoverse.follow import load_score, make_follower
from pianoverse.follow.io import write_performance
from pianoverse.follow.score import Score
from pianoverse.follow.synthetic import uniform
from pianoverse.follow.tempo import TempoModel
from pianoverse.music import DEMO_SEGMENTS
from pianoverse.music.notes import LEFT, RIGHT, Note, to_mido
from pianoverse.testing.live import ClockedPort, FakeClock

TWINKLE = DEMO_SEGMENTS[1]


@pytest.fixture(scope="module")
def twinkle() -> Score:
    return load_score(TWINKLE)


def test_schedule_places_fixes_and_drops_notes():
    part = Score("acc", [Note(48, 1.0, 1.5), Note(48, 1.5, 2.0), Note(52, 0.0, 0.1)], [LEFT] * 3)
    tempo = TempoModel("reactive")
    sched = AccompanimentSchedule(part, tempo, DT)
    assert not sched.rows(0, 5).any()  # nothing before the first anchor
    tempo.add(1.0, 0.5)  # the score's 0.5 s is played at 1.0 s: the part's notes come at 1.5 and 2.0 s
    sched.advance(20)
    assert (
        sched.notes[1].start is None and sched.notes[0].dropped
    )  # (notes sorted by onset) 52 belonged at 0.5-0.6 s: too late
    rows = sched.rows(21, 30)
    key = 48 - 21
    assert np.flatnonzero(rows[:, key]).tolist() == [
        r - 21 for r in range(30, 50) if r != 39
    ]  # re-strike gap
    sched.advance(30)
    assert (sched.notes[1].start, sched.notes[1].end) == (30, 40)
    tempo.add(1.8, 1.0)  # slower now (1.6 s a score second): the started note stays, the next one moves
    rows = sched.rows(31, 40)
    assert rows[:9, key].all() and not rows[9:21, key].any()
    assert np.flatnonzero(rows[:, key]).tolist()[9:] == list(range(52 - 31, 68 - 31))


@pytest.mark.parametrize("hand", ["rh", "lh"])
def test_oracle_accompanies_an_exact_performance_in_time(twinkle, hand):
    solo = twinkle.part(hand)
    perf = uniform(solo, 0.8, lead_in_s=0.5)
    run = run_accompany(
        twinkle, hand, EventSource(perf.events), "runs/test_oracle", policy="oracle", perf_time=perf.perf_time
    )
    m = run.metrics
    assert m["n_matched"] >= m["n_accompaniment_notes"] - 1  # the first note can only follow the solo's first
    assert m["asynchrony_median_ms"] <= 30.0  # 50 ms steps: at most half a step off once the tempo is known
    assert m["key_press_f1"] > 0.7


def test_env_plays_the_live_goal(tmp_path, twinkle):
    """The policy sees and is scored against exactly the rows the schedule revealed, one step ahead."""
    solo, part = twinkle.part("rh"), twinkle.part("lh")
    perf = uniform(solo, 1.0, lead_in_s=0.3)
    n = 60
    player = make_player("zero", part, n, tmp_path)
    seen = []
    step = player.step

    def spy(k):
        act = step(k)
        seen.append(player.env.unwrapped.piano_task.goal_current[:-1].astype(bool))
        return act

    player.step = spy
    res = accompany(make_follower("hmm", solo), part, EventSource(perf.events), player, n)
    assert np.array_equal(np.array(seen), res.goal)
    assert res.goal.any() and res.activation.shape == (n, 88)


def test_accompany_outputs_with_an_env_policy(tmp_path):
    """The whole command on a short two-hand .mid score: the robot's presses become accompaniment.mid."""
    rh = [Note(72 + (i % 5), 0.25 * i, 0.25 * i + 0.2) for i in range(8)]
    lh = [Note(48 + 4 * (i % 2), 0.5 * i, 0.5 * i + 0.4) for i in range(4)]
    score_mid = tmp_path / "duet.mid"
    to_mido(rh + lh, hands=[RIGHT] * 8 + [LEFT] * 4).save(score_mid)
    solo = Score("rh", rh, [RIGHT] * 8)
    write_performance(uniform(solo, 0.9, lead_in_s=0.2).events, tmp_path / "solo.mid")
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app,
        ["accompany", "--score", str(score_mid), "--solo", "rh", "--performance", str(tmp_path / "solo.mid")]
        + ["--policy", "random", "--out", str(out), "--audio"],
    )
    assert res.exit_code == 0, res.output
    m = json.loads((out / "metrics.json").read_text())
    for k in ("asynchrony_median_ms", "asynchrony_mean_ms", "asynchrony_p90_ms", "within_50ms_pct"):
        assert k in m
    assert m["n_accompaniment_notes"] == 4  # the score's left-hand track
    assert 0.0 <= m["key_press_f1"] <= 1.0 and m["policy"] == "random"
    played = [msg for msg in mido.MidiFile(out / "accompaniment.mid") if msg.type == "note_on"]
    assert len(played) == m["n_robot_onsets"]  # the robot's actual presses, not the schedule
    assert (out / "duet.wav").stat().st_size > 1000
    assert json.loads((out / "alignment.json").read_text())


def test_accompany_cli_bad_input(tmp_path):
    bad = tmp_path / "solo.mid"
    bad.write_bytes(b"not midi")
    args = [
        "accompany",
        "--score",
        TWINKLE,
        "--solo",
        "rh",
        "--performance",
        str(bad),
        "--out",
        str(tmp_path),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2 and str(bad) in res.output
    res = CliRunner().invoke(app, args[:4] + ["xx"] + args[5:])
    assert res.exit_code == 2 and "--solo" in res.output


def test_live_mode_is_the_file_path_in_real_time(twinkle):
    """A live port, paced by the (fake) wall clock, gives the same schedule as the file."""
    solo, part = twinkle.part("rh"), twinkle.part("lh")
    perf = uniform(solo, 1.0, lead_in_s=0.2)
    n = int(perf.events[-1].perf_s / DT) + 30
    file_res = accompany(make_follower("hmm", solo), part, EventSource(perf.events), OraclePlayer(DT), n)
    clock = FakeClock()
    port = ClockedPort(perf.events, clock)
    source = PortSource(port, clock=clock, threaded=False)  # the test drives the clock, so no reader thread
    source.start()
    live_res = accompany(
        make_follower("hmm", solo),
        part,
        source,
        OraclePlayer(DT),
        n,
        realtime=True,
        clock=clock,
        sleep=clock.sleep,
    )
    assert [e.pitch for e in live_res.solo_events] == [e.pitch for e in perf.events]
    m = min(len(live_res.goal), len(file_res.goal))  # the live run may stop a step later
    assert np.abs(live_res.goal[:m].astype(int) - file_res.goal[:m].astype(int)).sum() <= 4 * len(part.notes)
    assert len(live_res.robot_onsets[0]) == len(file_res.robot_onsets[0])


def test_live_goal_views():
    goal = LiveGoal(5)
    goal.write(3, np.ones((4, 88), dtype=bool))
    assert len(goal.notes) == 5 and goal.notes[2] == [] and len(goal.notes[4]) == 88
    assert goal.notes[3][0].key == 0
