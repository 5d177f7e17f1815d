"""A Hugging Face Hub-compatible server on 127.0.0.1, for tests that must never reach the internet.

olah 0.5.4 serves local git repositories as Hub repos (reads: refs, tree, paths-info, resolve, revision
metadata) but implements no writes. This module adds the write side on olah's FastAPI app -- create/delete
repo, preupload, NDJSON commit (written with git plumbing), tag, branch, commits listing, validate-yaml,
and the git-LFS "basic" batch + PUT -- and a few read routes olah gets wrong offline (repo info without a
revision, missing files as 404 ``EntryNotFound``). See shared notes music-hub-audio.md §2.

Layout under ``root``: ``mirrors/{models,datasets,spaces}/<org>/<name>`` (each a non-bare git repo; LFS
objects in ``.git/lfs/objects``, where olah reads them) and ``cache/`` (olah's own cache dir).

Use ``local_hub(root)`` (a context manager yielding the endpoint URL) and point clients at it with
``client_env(endpoint)`` (subprocesses) or ``pianoverse.hub.use_endpoint(endpoint)`` (in-process).
Run directly: ``python -m pianoverse.hub.testserver --root DIR --port N``.
"""

import argparse
import base64
import contextlib
import hashlib
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

DEFAULT_USER = "pianoverse-test"
DUMMY_TOKEN = "hf_pianoverse_local_test_token"
LFS_THRESHOLD_BYTES = 10 * 1024 * 1024  # the Hub stores files >= 10 MiB (or binary) in LFS
STARTUP_TIMEOUT_S = 90.0
_REVISION_ROUTES = ("revision", "tree", "paths-info", "commits", "preupload")
_OFFLINE_VARS = ("HF_HUB_OFFLINE", "HF_DATASETS_OFFLINE", "TRANSFORMERS_OFFLINE")
_REPO_TYPES = {"model": "models", "dataset": "datasets", "space": "spaces"}
_GITATTRIBUTES = "".join(
    f"{pattern} filter=lfs diff=lfs merge=lfs -text\n"
    for pattern in ("*.parquet", "*.safetensors", "*.bin", "*.pt", "*.npz", "*.npy", "*.mp4", "*.arrow")
)
_POINTER = re.compile(
    r"version https://git-lfs\.github\.com/spec/v1\noid sha256:([0-9a-f]{64})\nsize (\d+)\n"
)
_GIT_ENV = {
    "GIT_AUTHOR_NAME": DEFAULT_USER,
    "GIT_AUTHOR_EMAIL": f"{DEFAULT_USER}@localhost",
    "GIT_COMMITTER_NAME": DEFAULT_USER,
    "GIT_COMMITTER_EMAIL": f"{DEFAULT_USER}@localhost",
    "GIT_CONFIG_NOSYSTEM": "1",
    "GIT_TERMINAL_PROMPT": "0",
}


def lfs_pointer(oid: str, size: int) -> bytes:
    """The git-LFS pointer blob olah recognises (120-150 bytes)."""
    return f"version https://git-lfs.github.com/spec/v1\noid sha256:{oid}\nsize {size}\n".encode()


class GitStore:
    """Hub repos as git repositories under ``mirrors/``; every write holds one lock."""

    def __init__(self, mirrors: Path) -> None:
        self.mirrors = mirrors
        self.lock = threading.Lock()

    def path(self, repo_type: str, org: str, name: str) -> Path:
        return self.mirrors / repo_type / org / name

    def git(
        self, repo: Path, *args: str, stdin: bytes | None = None, env: dict[str, str] | None = None
    ) -> str:
        full_env = {**os.environ, **_GIT_ENV, **(env or {})}
        proc = subprocess.run(
            ["git", *args], cwd=repo, input=stdin, capture_output=True, env=full_env, check=False
        )
        if proc.returncode != 0:
            raise RuntimeError(
                f"git {' '.join(args)} failed in {repo}: {proc.stderr.decode(errors='replace')}"
            )
        return proc.stdout.decode().strip()

    def create(self, repo_type: str, org: str, name: str) -> bool:
        """Create the repo with an initial ``.gitattributes`` commit, like the Hub; False if it exists."""
        repo = self.path(repo_type, org, name)
        if (repo / ".git").exists():
            return False
        repo.mkdir(parents=True, exist_ok=True)
        self.git(repo, "init", "-q", "-b", "main")
        self.commit(repo, "main", {".gitattributes": _GITATTRIBUTES.encode()}, [], "initial commit")
        return True

    def resolve(self, repo: Path, rev: str) -> str | None:
        try:
            return self.git(repo, "rev-parse", "--verify", "-q", f"{rev}^{{commit}}")
        except RuntimeError:
            return None

    def remote_oid(self, repo: Path, sha: str, path: str) -> tuple[str, bool] | None:
        """(oid, is_lfs) of ``path`` at commit ``sha``, as the Hub's preupload reports it; None if absent."""
        listed = self.git(repo, "ls-tree", sha, "--", path)
        if not listed:
            return None
        blob = listed.split()[2]
        if 120 < int(self.git(repo, "cat-file", "-s", blob)) < 150:
            text = self.git(repo, "cat-file", "-p", blob)
            match = _POINTER.match(text + "\n")
            if match:
                return match.group(1), True
        return blob, False

    def lfs_object(self, repo: Path, oid: str) -> Path:
        return repo / ".git" / "lfs" / "objects" / oid[:2] / oid[2:4] / oid

    def commit(
        self,
        repo: Path,
        branch: str,
        files: dict[str, bytes],
        deletions: list[tuple[str, bool]],
        message: str,
        parent_expected: str | None = None,
    ) -> str:
        """Write blobs, build a tree from the branch head in a private index, commit and move the branch."""
        parent = self.resolve(repo, f"refs/heads/{branch}")
        if parent_expected and parent and parent_expected != parent:
            raise ValueError(f"parentCommit {parent_expected} is not the head of {branch} ({parent})")
        with tempfile.TemporaryDirectory() as tmp:
            env = {"GIT_INDEX_FILE": str(Path(tmp) / "index")}
            if parent:
                self.git(repo, "read-tree", parent, env=env)
            for path, folder in deletions:
                listed = self.git(repo, "ls-files", "-z", "--", path, env=env)
                targets = [
                    p for p in listed.split("\0") if p and (p == path or (folder and p.startswith(path)))
                ]
                for target in targets:
                    self.git(repo, "update-index", "--force-remove", "--", target, env=env)
            for path, content in files.items():
                blob = self.git(repo, "hash-object", "-w", "--stdin", stdin=content)
                self.git(repo, "update-index", "--add", "--cacheinfo", f"100644,{blob},{path}", env=env)
            tree = self.git(repo, "write-tree", env=env)
        args = ["commit-tree", tree, "-m", message or "commit"]
        if parent:
            args += ["-p", parent]
        sha = self.git(repo, *args)
        self.git(repo, "update-ref", f"refs/heads/{branch}", sha)
        return sha


def _install_routes(app: Any, store: GitStore) -> None:
    """Add the write routes (and the fixed read routes) in front of olah's own routes."""
    from fastapi import Request
    from fastapi.responses import JSONResponse, Response
    from olah.mirror.repos import LocalMirrorRepo
    from olah.server_api_routes import meta_proxy_common
    from olah.server_file_routes import file_get_common, file_head_common

    n_before = len(app.router.routes)

    def err(status: int, message: str, code: str | None = None) -> JSONResponse:
        headers = {"X-Error-Message": message}
        if code:
            headers["X-Error-Code"] = code
        return JSONResponse({"error": message}, status_code=status, headers=headers)

    def repo_or_error(repo_type: str, org: str, name: str) -> Path | JSONResponse:
        repo = store.path(repo_type, org, name)
        if not (repo / ".git").exists():
            return err(404, f"Repository {org}/{name} not found", "RepoNotFound")
        return repo

    def base_url(request: Request) -> str:
        return str(request.base_url).rstrip("/")

    @app.get("/api/whoami-v2")
    def whoami() -> dict[str, Any]:
        return {
            "type": "user",
            "name": DEFAULT_USER,
            "fullname": DEFAULT_USER,
            "orgs": [],
            "auth": {"type": "access_token", "accessToken": {"displayName": "local", "role": "write"}},
        }

    @app.post("/api/validate-yaml")
    def validate_yaml() -> dict[str, Any]:
        return {"errors": [], "warnings": []}

    @app.post("/api/repos/create")
    async def create_repo(request: Request) -> Response:
        body = await request.json()
        repo_type = _REPO_TYPES.get(body.get("type") or "model")
        if repo_type is None:
            return err(400, f"Invalid repo type {body.get('type')!r}")
        org, name = body.get("organization") or DEFAULT_USER, body["name"]
        with store.lock:
            created = store.create(repo_type, org, name)
        prefix = "" if repo_type == "models" else f"{repo_type}/"
        url = f"{base_url(request)}/{prefix}{org}/{name}"
        payload = {"url": url, "name": f"{org}/{name}", "id": f"{org}/{name}"}
        if not created:  # the Hub answers 409 and still gives the url (create_repo(exist_ok=True) reads it)
            payload["error"] = "You already created this repo"
            return JSONResponse(payload, status_code=409, headers={"X-Error-Message": payload["error"]})
        return JSONResponse(payload)

    @app.delete("/api/repos/delete")
    async def delete_repo(request: Request) -> Response:
        body = await request.json()
        repo_type = _REPO_TYPES.get(body.get("type") or "model", "models")
        repo = repo_or_error(repo_type, body.get("organization") or DEFAULT_USER, body["name"])
        if isinstance(repo, Response):
            return repo
        with store.lock:
            shutil.rmtree(repo)
        return Response(status_code=200)

    @app.post("/api/{repo_type}/{org}/{name}/preupload/{rev}")
    async def preupload(repo_type: str, org: str, name: str, rev: str, request: Request) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        files = []
        head = store.resolve(repo, rev)
        for f in (await request.json())["files"]:
            sample = base64.b64decode(f.get("sample", ""))
            lfs = f["size"] >= LFS_THRESHOLD_BYTES or b"\0" in sample
            entry = {"path": f["path"], "uploadMode": "lfs" if lfs else "regular", "shouldIgnore": False}
            remote = store.remote_oid(repo, head, f["path"]) if head else None
            if remote is not None:  # lets the client drop unchanged files (and skip empty commits)
                entry["uploadMode"] = "lfs" if remote[1] else entry["uploadMode"]
                entry["oid"] = remote[0]
            files.append(entry)
        return JSONResponse({"files": files, "commitOid": store.resolve(repo, rev)})

    async def lfs_batch(repo_type: str, org: str, name: str, request: Request) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        body = await request.json()
        objects = []
        for obj in body.get("objects", []):
            entry: dict[str, Any] = {"oid": obj["oid"], "size": obj["size"]}
            if body.get("operation") == "upload" and not store.lfs_object(repo, obj["oid"]).exists():
                href = f"{base_url(request)}/_lfs/{repo_type}/{org}/{name}/{obj['oid']}"
                entry["actions"] = {"upload": {"href": href}}
            objects.append(entry)
        return JSONResponse(
            {"transfer": "basic", "objects": objects, "hash_algo": "sha256"},
            media_type="application/vnd.git-lfs+json",
        )

    @app.post("/{repo_type}/{org}/{name}.git/info/lfs/objects/batch")
    async def lfs_batch_typed(repo_type: str, org: str, name: str, request: Request) -> Response:
        return await lfs_batch(repo_type, org, name, request)

    @app.post("/{org}/{name}.git/info/lfs/objects/batch")
    async def lfs_batch_model(org: str, name: str, request: Request) -> Response:
        return await lfs_batch("models", org, name, request)

    @app.put("/_lfs/{repo_type}/{org}/{name}/{oid}")
    async def lfs_put(repo_type: str, org: str, name: str, oid: str, request: Request) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        target = store.lfs_object(repo, oid)
        target.parent.mkdir(parents=True, exist_ok=True)
        digest = hashlib.sha256()
        tmp = target.with_name(f"{oid}.{os.getpid()}.{threading.get_ident()}.part")
        with tmp.open("wb") as fh:
            async for chunk in request.stream():
                digest.update(chunk)
                fh.write(chunk)
        if digest.hexdigest() != oid:
            tmp.unlink()
            return err(400, f"LFS object sha256 {digest.hexdigest()} does not match oid {oid}")
        os.replace(tmp, target)
        return Response(status_code=200)

    @app.post("/api/{repo_type}/{org}/{name}/commit/{rev}")
    async def commit(repo_type: str, org: str, name: str, rev: str, request: Request) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        header: dict[str, Any] = {}
        files: dict[str, bytes] = {}
        deletions: list[tuple[str, bool]] = []
        for line in (await request.body()).decode().splitlines():
            if not line.strip():
                continue
            item = json.loads(line)
            key, value = item["key"], item["value"]
            if key == "header":
                header = value
            elif key == "file":
                files[value["path"]] = base64.b64decode(value["content"])
            elif key == "lfsFile":
                obj = store.lfs_object(repo, value["oid"])
                if not obj.exists():
                    return err(422, f"LFS object {value['oid']} for {value['path']} was never uploaded")
                files[value["path"]] = lfs_pointer(value["oid"], int(value.get("size") or obj.stat().st_size))
            elif key in ("deletedFile", "deletedFolder"):
                deletions.append(
                    (
                        value["path"].rstrip("/") + ("/" if key == "deletedFolder" else ""),
                        key == "deletedFolder",
                    )
                )
            else:
                return err(400, f"Unsupported commit operation {key!r}")
        message = header.get("summary", "")
        if header.get("description"):
            message += "\n\n" + header["description"]
        with store.lock:
            if store.resolve(repo, f"refs/heads/{rev}") is None and store.resolve(repo, rev) is not None:
                return err(400, f"Cannot commit to {rev!r}: not a branch")
            try:
                sha = store.commit(repo, rev, files, deletions, message, header.get("parentCommit"))
            except ValueError as exc:
                return err(412, str(exc))
        prefix = "" if repo_type == "models" else f"{repo_type}/"
        return JSONResponse(
            {
                "success": True,
                "commitOid": sha,
                "commitUrl": f"{base_url(request)}/{prefix}{org}/{name}/commit/{sha}",
                "hookOutput": "",
            }
        )

    @app.post("/api/{repo_type}/{org}/{name}/tag/{rev}")
    async def create_tag(repo_type: str, org: str, name: str, rev: str, request: Request) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        body = await request.json()
        with store.lock:
            sha = store.resolve(repo, rev)
            if sha is None:
                return err(404, f"Revision {rev} not found", "RevisionNotFound")
            if store.resolve(repo, f"refs/tags/{body['tag']}") is not None:
                return err(409, f"Tag {body['tag']} already exists")
            if body.get("message"):
                store.git(repo, "tag", "-a", body["tag"], sha, "-m", body["message"])
            else:
                store.git(repo, "tag", body["tag"], sha)
        return JSONResponse({})

    @app.delete("/api/{repo_type}/{org}/{name}/tag/{tag}")
    def delete_tag(repo_type: str, org: str, name: str, tag: str) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        with store.lock:
            if store.resolve(repo, f"refs/tags/{tag}") is None:
                return err(404, f"Tag {tag} not found", "RevisionNotFound")
            store.git(repo, "tag", "-d", tag)
        return JSONResponse({})

    @app.post("/api/{repo_type}/{org}/{name}/branch/{branch}")
    async def create_branch(repo_type: str, org: str, name: str, branch: str, request: Request) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        body = (await request.json()) if await request.body() else {}
        with store.lock:
            if store.resolve(repo, f"refs/heads/{branch}") is not None:
                return err(409, f"Branch {branch} already exists")
            sha = store.resolve(repo, body.get("startingPoint") or "main")
            if sha is None:
                return err(404, f"Revision {body.get('startingPoint')} not found", "RevisionNotFound")
            store.git(repo, "update-ref", f"refs/heads/{branch}", sha)
        return JSONResponse({})

    @app.delete("/api/{repo_type}/{org}/{name}/branch/{branch}")
    def delete_branch(repo_type: str, org: str, name: str, branch: str) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        with store.lock:
            if store.resolve(repo, f"refs/heads/{branch}") is None:
                return err(404, f"Branch {branch} not found", "RevisionNotFound")
            store.git(repo, "update-ref", "-d", f"refs/heads/{branch}")
        return JSONResponse({})

    @app.get("/api/{repo_type}/{org}/{name}/commits/{rev}")
    def list_commits(repo_type: str, org: str, name: str, rev: str) -> Response:
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        if store.resolve(repo, rev) is None:
            return err(404, f"Revision {rev} not found", "RevisionNotFound")
        out = store.git(repo, "log", "--format=%H%x02%an%x02%at%x02%s%x02%b%x03", rev)
        items = []
        for record in out.split("\x03"):
            if not record.strip():
                continue
            sha, author, date, title, body = record.strip("\n").split("\x02")
            items.append(
                {
                    "id": sha,
                    "authors": [{"user": author}],
                    "date": time.strftime("%Y-%m-%dT%H:%M:%S.000Z", time.gmtime(int(date))),
                    "title": title,
                    "message": body.strip(),
                }
            )
        return JSONResponse(items)

    @app.api_route("/api/{repo_type}/{org}/{name}", methods=["GET", "HEAD"])
    async def repo_info(repo_type: str, org: str, name: str, request: Request) -> Response:
        # olah resolves the newest commit from its upstream cache, which is empty offline; use main.
        repo = repo_or_error(repo_type, org, name)
        if isinstance(repo, Response):
            return repo
        return await meta_proxy_common(
            request.app, repo_type, org, name, "main", request.method.lower(), None
        )

    def file_route(repo_type: str):
        async def resolve(org: str, name: str, rev: str, file_path: str, request: Request) -> Response:
            repo = repo_or_error(repo_type, org, name)
            if isinstance(repo, Response):
                return repo
            sha = store.resolve(repo, rev)
            if sha is None:
                return err(404, f"Revision {rev} not found", "RevisionNotFound")
            if LocalMirrorRepo(str(repo), repo_type, org, name).get_file_head(sha, file_path) is None:
                return err(404, f"{file_path} not found at {rev}", "EntryNotFound")
            handler = file_head_common if request.method == "HEAD" else file_get_common
            response = await handler(request.app, repo_type, org, name, sha, file_path, request)
            response.headers["x-repo-commit"] = sha
            return response

        return resolve

    for repo_type in ("datasets", "spaces"):
        app.add_api_route(
            f"/{repo_type}/{{org}}/{{name}}/resolve/{{rev}}/{{file_path:path}}",
            file_route(repo_type),
            methods=["GET", "HEAD"],
        )
    app.add_api_route(
        "/{org}/{name}/resolve/{rev}/{file_path:path}", file_route("models"), methods=["GET", "HEAD"]
    )

    @app.middleware("http")
    async def missing_repo(request: Request, call_next):
        # olah falls back to its (empty, offline) upstream cache for unknown repos and answers with odd errors;
        # the Hub answers 404 RepoNotFound, which huggingface_hub turns into RepositoryNotFoundError.
        parts = request.url.path.strip("/").split("/")
        if len(parts) >= 4 and parts[0] == "api" and parts[1] in _REPO_TYPES.values():
            repo = store.path(parts[1], parts[2], parts[3])
            if not (repo / ".git").exists():
                return err(404, f"Repository {parts[2]}/{parts[3]} not found", "RepoNotFound")
            if len(parts) >= 6 and parts[4] in _REVISION_ROUTES:
                rev = urllib.parse.unquote(parts[5])
                if store.resolve(repo, rev) is None:
                    return err(404, f"Revision {rev} not found", "RevisionNotFound")
        return await call_next(request)

    # Our routes must win over olah's generic ones: move them to the front, keeping their order.
    routes = app.router.routes
    ours = routes[n_before:]
    del routes[n_before:]
    routes[0:0] = ours


def build_app(root: Path, host: str, port: int) -> Any:
    """Configure olah's (module-global) app for offline local mirrors under ``root`` and add our routes."""
    from olah import server
    from olah.configs import OlahConfig

    root = Path(root).resolve()
    (root / "mirrors").mkdir(parents=True, exist_ok=True)
    (root / "cache").mkdir(parents=True, exist_ok=True)
    config = OlahConfig()
    config.host, config.port = host, port
    config.offline = True
    config.mirrors_path = [str(root / "mirrors")]
    config.repos_path = str(root / "cache")
    config.mirror_netloc = config.mirror_lfs_netloc = f"{host}:{port}"
    server.app.state.app_settings = server.AppSettings(config=config)
    _install_routes(server.app, GitStore(root / "mirrors"))
    return server.app


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def client_env(endpoint: str, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a client subprocess: our endpoint, no Xet, a dummy token, online mode."""
    env = dict(os.environ if base is None else base)
    for var in _OFFLINE_VARS:
        env.pop(var, None)
    env.update(
        {
            "HF_ENDPOINT": endpoint,
            "HF_HUB_DISABLE_XET": "1",
            "HF_TOKEN": DUMMY_TOKEN,
            "HF_HUB_DISABLE_TELEMETRY": "1",
            "HF_HUB_ETAG_TIMEOUT": "30",
            "HF_HUB_DOWNLOAD_TIMEOUT": "60",
        }
    )
    return env


def _wait_ready(endpoint: str, proc: subprocess.Popen[bytes], log: Path) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(
                f"local hub exited with code {proc.returncode}; log {log}:\n{log.read_text()[-3000:]}"
            )
        try:
            with urllib.request.urlopen(f"{endpoint}/api/whoami-v2", timeout=2) as resp:
                if resp.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            time.sleep(0.2)
    raise TimeoutError(f"local hub did not answer within {STARTUP_TIMEOUT_S:.0f}s; log {log}")


@contextlib.contextmanager
def local_hub(root: Path) -> Iterator[str]:
    """Start the server in a subprocess on a free 127.0.0.1 port; yield its endpoint URL; stop it after."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    host, port = "127.0.0.1", free_port()
    endpoint = f"http://{host}:{port}"
    log = root / "server.log"
    with log.open("wb") as log_fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "pianoverse.hub.testserver", "--root", str(root), "--port", str(port)],
            stdout=log_fh,
            stderr=subprocess.STDOUT,
            cwd=root,
        )
        try:
            _wait_ready(endpoint, proc, log)
            yield endpoint
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Hub-compatible test server (olah + write routes).")
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0)
    args = parser.parse_args(argv)
    import uvicorn

    port = args.port or free_port(args.host)
    app = build_app(args.root, args.host, port)
    print(f"local hub: http://{args.host}:{port} serving {args.root}", flush=True)
    uvicorn.run(app, host=args.host, port=port, log_level="warning")


if __name__ == "__main__":
    main()
