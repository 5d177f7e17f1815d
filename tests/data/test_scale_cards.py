"""The scaling study's cards (rp1m-plus-plus-100 / -300, rp1m-300) and the spec rule that keeps rollouts apart."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from pianoverse.data.build import resolve_songs
from pianoverse.data.spec import SpecError, load_card, load_spec

CARDS = Path(__file__).resolve().parents[2] / "dataset_cards"


def _spec(name: str):
    return load_card(CARDS / name).spec


def test_slices_are_nested_in_split_and_two_hand() -> None:
    from pianoverse.music import catalog

    cat = catalog()
    by_id = {s.id: s for s in cat.segments}
    s100, s300 = resolve_songs(_spec("rp1m-plus-plus-100")), resolve_songs(_spec("rp1m-plus-plus-300"))
    assert len(s100) == 100 and len(s300) == 300 and s300[:100] == s100
    assert [s.id for s in cat.select("train-12")] == s100[:12]
    assert not set(s300) & {s.id for s in cat.select("ood-100")}
    assert all(by_id[s].split == "in" for s in s300)
    one_hand = [s for s in s300 if by_id[s].hands_used != 2]
    assert len(one_hand) == 3 and set(one_hand) <= set(
        s100[:12]
    )  # robopianist's one-hand exercises of train-12
    assert all(by_id[s].source == "robopianist" for s in one_hand)


def test_the_cards_differ_only_where_they_should() -> None:
    pp300, pp100, rp300 = _spec("rp1m-plus-plus-300"), _spec("rp1m-plus-plus-100"), _spec("rp1m-300")
    same = ("env", "specialists", "rollouts", "fps", "parquet")
    assert all(getattr(pp300, k) == getattr(pp100, k) == getattr(rp300, k) for k in same)
    assert pp300.relabel == pp100.relabel and pp300.relabel.enabled and not rp300.relabel.enabled
    assert (
        pp300.specialists.plan == {}
        and pp300.specialists.ik is None
        and pp300.env["randomize_hand_positions"] is True
    )
    assert pp300.rollouts.action_noise > 0 and pp300.rollouts.per_song >= 2 and pp300.relabel.rounds >= 2


def _write(tmp_path: Path, **patch) -> Path:
    spec = {
        "name": "t",
        "version": "1.0.0",
        "repo_id": "org/t",
        "songs": {"ids": ["robopianist/CMajorScaleTwoHands"]},
        "specialists": {"ik": {}},
        "rollouts": {"per_song": 3, "action_noise": 0.0},
        **patch,
    }
    path = tmp_path / "build.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_rollouts_that_would_be_copies_are_refused(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="rollouts: 3 rollouts per song of a deterministic expert"):
        load_spec(_write(tmp_path))
    assert load_spec(_write(tmp_path, env={"randomize_hand_positions": True})).rollouts.per_song == 3
    relabel = {"enabled": True, "episodes_per_round": 2, "action_noise": 0.0}
    with pytest.raises(SpecError, match="relabel: 2 episodes per round"):
        load_spec(_write(tmp_path, rollouts={"per_song": 1}, relabel=relabel))
    ok = load_spec(_write(tmp_path, rollouts={"per_song": 1}, relabel={**relabel, "action_noise": 0.05}))
    assert ok.relabel.action_noise == 0.05


def test_relabel_noise_follows_the_rollouts_unless_given() -> None:
    from pianoverse.data.relabel import relabel_noise

    spec = _spec("rp1m-plus-plus-300")
    assert spec.relabel.action_noise is None and relabel_noise(spec) == spec.rollouts.action_noise
    given = dataclasses.replace(spec, relabel=dataclasses.replace(spec.relabel, action_noise=0.2))
    assert relabel_noise(given) == 0.2 and given.fingerprint() != spec.fingerprint()
