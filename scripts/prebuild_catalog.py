"""Refresh the catalogue builds the package ships (``src/pianoverse/music/prebuilt/``).

Run after a change to the segment / split settings, CATALOG_VERSION or the pinned music21 / robopianist
versions (``tests/music/test_music_catalog.py`` fails until it is run)::

    .venv/bin/python scripts/prebuild_catalog.py

It builds (or reads from the cache) the default catalogue of each built-in source, copies the parquet files into
the package under their cache names, removes stale ones and records the source versions in ``versions.json``.
"""

from __future__ import annotations

import importlib
import json
import shutil

# the module, not the `pianoverse.music.catalog()` function the package exports under the same name
cat = importlib.import_module("pianoverse.music.catalog")


def main() -> None:
    cat.PREBUILT_DIR.mkdir(exist_ok=True)
    keep, versions = set(), {}
    for source in ("robopianist", "music21"):
        cat.load_source(source, progress=True)
        path = cat.cache_path(source)
        shutil.copyfile(path, cat.PREBUILT_DIR / path.name)
        keep.add(path.name)
        versions[source] = cat._source_version(source)
        print(f"{source}: {path.name}")
    for old in cat.PREBUILT_DIR.glob("*.parquet"):
        if old.name not in keep:
            old.unlink()
            print(f"removed stale {old.name}")
    (cat.PREBUILT_DIR / "versions.json").write_text(json.dumps(versions, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
