"""Dataset cards and build specs: the shipped cards load; every mistake names the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from pianoverse.data.spec import SpecError, load_card, load_spec

REPO = Path(__file__).resolve().parents[2]
CARDS = REPO / "dataset_cards"
GOOD = {
    "name": "t",
    "version": "1.0.0",
    "repo_id": "org/t",
    "songs": {"ids": ["robopianist/CMajorScaleOneHand"]},
    "specialists": {"dir": "specialists"},
    "rollouts": {"per_song": 2},
}


@pytest.mark.parametrize(
    "name",
    [
        "rp1m",
        "rp1m-plus-plus",
        "rp1m-plus-plus-tiny",
        "rp1m-plus-plus-100",
        "rp1m-plus-plus-300",
        "rp1m-300",
        "rp1m-100",
    ],
)
def test_shipped_cards_load(name: str) -> None:
    card = load_card(CARDS / name)
    assert card.spec.name == name
    assert card.spec.codebase_version == "v3.0"
    assert card.spec.version_tag == f"{name}-v{card.spec.version}"
    assert "robotics" in card.front_matter["task_categories"]
    assert card.front_matter["configs"][0]["data_files"] == "data/*/*.parquet"
    assert "LeRobot" in card.front_matter["tags"]
    assert "@inproceedings{zhao2024rp1m" in card.readme and "2511.02504" in card.readme


def test_paper_scale_values() -> None:
    rp1m = load_card(CARDS / "rp1m").spec
    assert rp1m.rollouts.per_song == 500 and not rp1m.relabel.enabled
    assert rp1m.specialists.train is not None and rp1m.specialists.train.steps == 8_000_000
    plus = load_card(CARDS / "rp1m-plus-plus").spec
    assert plus.relabel.enabled and plus.relabel.student.hidden_dims == [512, 512, 512]
    tiny = load_card(CARDS / "rp1m-plus-plus-tiny").spec
    assert tiny.relabel.enabled and len(tiny.songs.ids) == 3 and tiny.rollouts.per_song < 10
    assert tiny.specialists.plan == {} and tiny.specialists.train is None  # the plan expert, no training


def test_fingerprint_is_stable_and_sensitive(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(yaml.safe_dump(GOOD))
    b.write_text(yaml.safe_dump({**GOOD, "rollouts": {"per_song": 3}}))
    assert load_spec(a).fingerprint() == load_spec(a).fingerprint()
    assert load_spec(a).fingerprint() != load_spec(b).fingerprint()
    # specialists.checkpoint's default leaves the fingerprint of a card written before it existed unchanged
    c, d = tmp_path / "c.yaml", tmp_path / "d.yaml"
    c.write_text(yaml.safe_dump({**GOOD, "specialists": {"dir": "specialists", "checkpoint": "final"}}))
    d.write_text(yaml.safe_dump({**GOOD, "specialists": {"dir": "specialists", "checkpoint": "best"}}))
    assert load_spec(c).fingerprint() == load_spec(a).fingerprint() != load_spec(d).fingerprint()


def test_fingerprint_of_an_ik_expert_is_its_resolved_config(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """An IK card is keyed on the controller it runs: the defaults it leaves out and the controller's version."""
    import pianoverse.control.ik as ik

    def fp(options: dict) -> str:
        path = tmp_path / "ik.yaml"
        path.write_text(
            yaml.safe_dump(
                {**GOOD, "specialists": {"ik": options}, "rollouts": {"per_song": 2, "action_noise": 0.05}}
            )
        )
        return load_spec(path).fingerprint()

    default = fp({})
    assert (
        default
        == fp({"press_lead": ik.IKConfig().press_lead})
        != fp({"press_lead": ik.IKConfig().press_lead + 1})
    )
    monkeypatch.setattr(ik, "IK_VERSION", ik.IK_VERSION + "-changed")
    assert fp({}) != default


def _bad(tmp_path: Path, patch: dict) -> str:
    data = {**GOOD, **patch}
    path = tmp_path / "build.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert str(path) in str(err.value)
    return str(err.value)


@pytest.mark.parametrize(
    ("patch", "field", "words"),
    [
        ({"rollouts": {"per_song": 0}}, "rollouts.per_song", ">= 1"),
        ({"rollouts": {"per_song": "many"}}, "rollouts.per_song", "integer"),
        ({"rollouts": {"per_sng": 3}}, "rollouts", "unknown field"),
        ({"version": "1.0"}, "version", "semver"),
        ({"codebase_version": "v2.1"}, "codebase_version", "v3.0"),
        ({"repo_id": "no-slash"}, "repo_id", "ORG/NAME"),
        ({"songs": {"ids": ["a"], "select": "demo"}}, "songs", "exactly one"),
        ({"songs": {"ids": ["a", "a"]}}, "songs.ids", "duplicates"),
        ({"specialists": {}}, "specialists", "exactly one"),
        ({"specialists": {"dir": "x", "hub": "o/n"}}, "specialists", "exactly one"),
        ({"specialists": {"dir": "x", "checkpoint": "last"}}, "specialists.checkpoint", "'final' or 'best'"),
        ({"specialists": {"ik": {}, "checkpoint": "best"}}, "specialists.checkpoint", "trained specialist"),
        ({"specialists": {"train": {"recipe": "r.yaml", "steps": 0}}}, "specialists.train.steps", ">= 1"),
        ({"relabel": {"enabled": True, "student": {"type": "transformer"}}}, "relabel.student.type", "mlp"),
        ({"relabel": {"enabled": True, "rounds": 0}}, "relabel.rounds", ">= 1"),
        ({"relabel": {"enabled": "yes"}}, "relabel.enabled", "true/false"),
        ({"env": {"no_such_option": 1}}, "env", "no_such_option"),
        ({"parquet": "csv"}, "parquet", "compact"),
        ({"colour": "red"}, "(top level)", "unknown field"),
    ],
)
def test_spec_errors_name_the_field(tmp_path: Path, patch: dict, field: str, words: str) -> None:
    msg = _bad(tmp_path, patch)
    assert f": {field}:" in msg, msg
    assert words in msg, msg


def test_not_yaml_and_missing(tmp_path: Path) -> None:
    path = tmp_path / "build.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_spec(path)
    with pytest.raises(SpecError, match="not found"):
        load_spec(tmp_path / "nope.yaml")


@pytest.mark.parametrize(
    ("readme", "words"),
    [
        ("# no front matter\n", "must start with YAML front matter"),
        ("---\nlicense: mit\n", "not closed"),
        ("---\nlicense: mit\ntags: [x]\ntask_categories: [robotics]\n---\n", "lacks ['configs']"),
        (
            "---\nlicense: mit\ntags: [x]\nconfigs: []\ntask_categories: [text-generation]\n---\n",
            "must include 'robotics'",
        ),
    ],
)
def test_card_readme_errors(tmp_path: Path, readme: str, words: str) -> None:
    (tmp_path / "build.yaml").write_text(yaml.safe_dump(GOOD))
    (tmp_path / "README.md").write_text(readme)
    with pytest.raises(SpecError) as err:
        load_card(tmp_path)
    assert "README.md" in str(err.value) and words in str(err.value)


def test_missing_recipe_is_named(tmp_path: Path) -> None:
    card = load_card(CARDS / "rp1m-plus-plus-tiny")
    with pytest.raises(SpecError, match="specialists.train.recipe: 'recipes/nope.yaml' not found"):
        card.resolve_path("recipes/nope.yaml", "specialists.train.recipe")


@pytest.mark.parametrize("expert", [{"ik": {}}, {"plan": {}}])
def test_rollouts_of_a_deterministic_expert_must_be_able_to_differ(tmp_path: Path, expert: dict) -> None:
    """The IK and the plan expert play one episode per start: several rollouts need noise or a random start."""
    path = tmp_path / "build.yaml"
    path.write_text(yaml.safe_dump({**GOOD, "specialists": expert, "rollouts": {"per_song": 2}}))
    with pytest.raises(SpecError, match="would be copies of one episode"):
        load_spec(path)
    path.write_text(
        yaml.safe_dump({**GOOD, "specialists": expert, "rollouts": {"per_song": 2, "action_noise": 0.05}})
    )
    assert load_spec(path).rollouts.per_song == 2
