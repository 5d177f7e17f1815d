"""Import partitura without its import-time network access.

partitura 1.9 downloads a MuseScore soundfont over FTP when it is imported and ``pyfluidsynth`` is installed
(``partitura/utils/fluidsynth.py``, module level). pianoverse has pyfluidsynth (robopianist's audio) and must
not touch the network at run time, so partitura is imported with ``fluidsynth`` hidden: its audio helpers are
then disabled, which we never use (audio goes through robopianist's synthesizer, :mod:`pianoverse.env.media`).
"""

from __future__ import annotations

import sys
from types import ModuleType


def partitura() -> ModuleType:
    """The ``partitura`` module (imported once, offline)."""
    if "partitura" in sys.modules:
        return sys.modules["partitura"]
    saved = sys.modules.get("fluidsynth")
    sys.modules["fluidsynth"] = None  # type: ignore[assignment]  # makes `from fluidsynth import ...` fail
    try:
        import partitura as pt
    finally:
        if saved is None:
            del sys.modules["fluidsynth"]
        else:
            sys.modules["fluidsynth"] = saved
    return pt


def parangonar() -> ModuleType:
    """``parangonar`` (it imports partitura, so partitura goes first)."""
    partitura()
    import parangonar

    return parangonar
