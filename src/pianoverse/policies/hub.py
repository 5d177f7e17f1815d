"""Push a trained policy folder to the Hub with a model card, and download one back (safetensors only).

A policy folder is what ``lerobot-train`` writes under ``checkpoints/<step>/pretrained_model``: ``config.json``,
``model.safetensors``, the processor files and ``train_config.json``. The card is filled offline from
``policies/MODEL_CARD_TEMPLATE.md``; ``ModelCard.validate()`` is never called (it POSTs to huggingface.co).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Sequence
from fnmatch import fnmatch
from pathlib import Path
from string import Template

from pianoverse.errors import WorkFailed
from pianoverse.hub_errors import fetch_errors, unreachable_errors
from pianoverse.policies.checkpoint import PICKLE_SUFFIXES, WEIGHTS_FILE, PolicyLoadError, reject_pickles

POLICY_FILES = (
    "config.json",
    WEIGHTS_FILE,
    "train_config.json",
    "policy_preprocessor*.json",
    "policy_preprocessor*.safetensors",
    "policy_postprocessor*.json",
    "policy_postprocessor*.safetensors",
    "README.md",
)
PLUGINS = {
    "fmt": "lerobot_policy_fmt",
    "fm_unet": "lerobot_policy_fm_unet",
    "ddim_unet": "lerobot_policy_fm_unet",
}
ARCHITECTURES = {
    "fmt": "non-causal transformer decoder over noised action tokens, cross-attending to observation tokens (flow matching, Euler)",
    "fm_unet": "Chi et al. conditional 1-D U-Net with FiLM (flow matching, Euler)",
    "ddim_unet": "Chi et al. conditional 1-D U-Net with FiLM (DDPM training, DDIM sampling)",
}


def _is_policy_file(name: str) -> bool:
    return any(fnmatch(name, pat) for pat in POLICY_FILES)


def load_policy(folder_or_repo: str | Path, revision: str | None = None):
    """Load any pianoverse policy (type read from its config.json), strictly, from a folder or Hub repo."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class

    from pianoverse.policies import register_all

    register_all()
    try:
        cfg = PreTrainedConfig.from_pretrained(folder_or_repo, revision=revision)
    except (FileNotFoundError, OSError) as e:
        raise PolicyLoadError(f"{folder_or_repo}: cannot read config.json ({e})") from e
    return get_policy_class(cfg.type).from_pretrained(folder_or_repo, config=cfg, revision=revision)


def render_model_card(
    folder: Path,
    repo_id: str,
    template: Path | None = None,
    license: str = "apache-2.0",
    evals: Sequence[Path] = (),
) -> str:
    """The README.md for ``folder``: the template (default: the packaged ``policies/MODEL_CARD_TEMPLATE.md``)
    filled from config.json and train_config.json (offline), with the eval table of ``evals`` (eval_info.json
    files or folders holding them, :func:`pianoverse.policies.card_evals.eval_rows`)."""
    from pianoverse.policies.card_evals import eval_rows, eval_section, model_index_yaml
    from pianoverse.resources import model_card_template

    template = Path(template) if template is not None else model_card_template()
    if not template.is_file():
        raise FileNotFoundError(f"{template}: model card template not found (a broken install?)")
    cfg = json.loads((folder / "config.json").read_text())
    train_cfg_path = folder / "train_config.json"
    train_cfg = json.loads(train_cfg_path.read_text()) if train_cfg_path.is_file() else {}
    dataset = (train_cfg.get("dataset") or {}).get("repo_id") or "unknown"
    ptype = cfg.get("type", "unknown")
    from safetensors import safe_open

    with safe_open(str(folder / WEIGHTS_FILE), framework="pt") as f:
        n_params = sum(_numel(f.get_slice(k).get_shape()) for k in f.keys())  # noqa: SIM118
    tags = ["robotics", "lerobot", "pianoverse", "piano", ptype]
    rows = eval_rows(evals)
    values = {
        "license": license,
        "tags_yaml": "\n".join(f"- {t}" for t in tags),
        "datasets_yaml": f"datasets:\n- {dataset}" if dataset != "unknown" else "datasets: []",
        "repo_id": repo_id,
        "policy_type": ptype,
        "plugin": PLUGINS.get(ptype, "lerobot_policy_" + ptype),
        "n_params": f"{n_params / 1e6:.1f} M",
        "n_obs_steps": cfg.get("n_obs_steps", "?"),
        "horizon": cfg.get("horizon", "?"),
        "n_action_steps": cfg.get("n_action_steps", "?"),
        "num_inference_steps": cfg.get("num_inference_steps", "?"),
        "architecture": ARCHITECTURES.get(ptype, ptype),
        "dataset": dataset,
        "steps": train_cfg.get("steps", "?"),
        "batch_size": train_cfg.get("batch_size", "?"),
        "model_index_yaml": model_index_yaml(rows, repo_id),
        "eval_section": eval_section(rows, repo_id),
    }
    card = Template(template.read_text()).substitute(values)
    _check_front_matter(card, template)
    return card


def _check_front_matter(card: str, template: Path) -> None:
    """The YAML header must parse (the Hub and its mirrors read it); checked offline, no validate() POST."""
    import yaml

    head = card.split("---", 2)
    try:
        meta = yaml.safe_load(head[1]) if card.startswith("---") and len(head) == 3 else None
    except yaml.YAMLError as e:
        raise ValueError(f"{template}: the filled model card has invalid YAML front matter ({e})") from e
    if not isinstance(meta, dict):
        raise ValueError(f"{template}: the model card must start with a '---' YAML front matter block")


def _numel(shape) -> int:
    n = 1
    for d in shape:
        n *= d
    return n


def push_policy(
    folder: Path,
    repo_id: str,
    revision: str | None = None,
    tag: str | None = None,
    private: bool = False,
    token: str | None = None,
    commit_message: str | None = None,
    evals: Sequence[Path] = (),
) -> str:
    """Check ``folder`` loads strictly, then upload its policy files + a model card (with the eval table of
    ``evals``, see :func:`render_model_card`); returns the commit id."""
    from huggingface_hub import HfApi

    folder = Path(folder)
    if not folder.is_dir():
        raise PolicyLoadError(f"{folder}: not a policy folder")
    reject_pickles(folder)
    policy = load_policy(folder)  # strict: fails on a config/weights mismatch before anything is uploaded
    del policy
    api = HfApi(token=token)
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp)
        for p in folder.iterdir():
            if p.is_file() and _is_policy_file(p.name) and p.name != "README.md":
                shutil.copy2(p, stage / p.name)
        (stage / "README.md").write_text(render_model_card(folder, repo_id, evals=evals))
        api.create_repo(repo_id, private=private, exist_ok=True)
        if revision and revision != "main":
            api.create_branch(repo_id, branch=revision, exist_ok=True)
        info = api.upload_folder(
            folder_path=stage,
            repo_id=repo_id,
            revision=revision,
            commit_message=commit_message or f"Upload pianoverse policy from {folder.name}",
        )
    if tag:
        api.create_tag(repo_id, tag=tag, revision=revision or "main", exist_ok=True)
    return info.oid


class PolicyDownloadError(WorkFailed):
    """A policy that cannot be downloaded: no such repo or revision, or no Hub and nothing cached."""


def download_policy(
    repo_id: str, revision: str | None = None, out: Path | None = None, token: str | None = None
) -> Path:
    """Fetch a policy's config, safetensors weights, processors and card; refuse repos with only pickles.

    Without a reachable Hub the local cache is used (a policy downloaded before); a missing repo, a missing
    revision or an unreachable Hub with nothing cached is a :class:`PolicyDownloadError` saying which.
    """
    from huggingface_hub import HfApi, snapshot_download

    where = f"policy {repo_id}@{revision or 'main'}"
    with fetch_errors(where, "model", revision or "main", PolicyDownloadError):
        try:
            files: list[str] | None = HfApi(token=token).list_repo_files(repo_id, revision=revision)
        except unreachable_errors():
            files = None  # no Hub: the download below looks in the local cache
        if files is not None:
            _check_repo_files(files, where)
        local = Path(
            snapshot_download(
                repo_id,
                revision=revision,
                local_dir=str(out) if out else None,
                allow_patterns=list(POLICY_FILES),
                token=token,
            )
        )
    if files is None:  # from the cache: check what is there instead
        _check_repo_files([p.name for p in local.iterdir()], where)
    return local


def _check_repo_files(files: list[str], where: str) -> None:
    if WEIGHTS_FILE not in files:
        pickles = [f for f in files if Path(f).suffix in PICKLE_SUFFIXES]
        what = f"only pickle weights {pickles}" if pickles else "no weights"
        raise PolicyLoadError(f"{where}: has {what}, no {WEIGHTS_FILE}; pianoverse loads safetensors only")
    if "config.json" not in files:
        raise PolicyLoadError(f"{where}: no config.json")
