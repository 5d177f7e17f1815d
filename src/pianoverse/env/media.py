"""Video and audio of a rollout: MP4 frames (PyAV), what the hands played as MIDI and WAV (FluidSynth), and the
MP4 with that audio muxed in (ffmpeg).

The audio comes from the piano's own MIDI module: robopianist turns key activations into note-on / note-off
messages at every physics substep (``piano.midi_module``), and its FluidSynth ``Synthesizer`` renders them with
the ``TimGM6mb.sf2`` soundfont robopianist ships. Every file is written through :func:`pianoverse.atomic.atomic_file`
(its temp name keeps the target's suffix, so ffmpeg picks the container from it).
"""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import wave
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pianoverse.atomic import atomic_file, atomic_write_json

SAMPLE_RATE = 44100
_TICKS_PER_BEAT = 480
_TEMPO_US = 500_000  # 120 bpm: one beat = 0.5 s, so one second = 960 ticks


def write_json(obj: object, path: str | os.PathLike) -> Path:
    """Atomic JSON write (NaN becomes null, so strict readers can load it)."""
    return atomic_write_json(path, _nan_to_none(obj), indent=2, sort_keys=True)


def _nan_to_none(obj: object) -> object:
    if isinstance(obj, float) and obj != obj:
        return None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_nan_to_none(v) for v in obj]
    return obj


def write_video(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: int) -> Path:
    """Encode uint8 (H, W, 3) frames as H.264 MP4 (even sizes, yuv420p, so any player opens it)."""
    import av

    if not frames:
        raise ValueError(f"no frames to write to {path}")
    path = Path(path)
    h, w = frames[0].shape[:2]
    h2, w2 = h - h % 2, w - w % 2
    with atomic_file(path) as tmp, av.open(str(tmp), mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.width, stream.height, stream.pix_fmt = w2, h2, "yuv420p"
        for frame in frames:
            image = np.ascontiguousarray(frame[:h2, :w2, :3], dtype=np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def played_messages(env) -> list:
    """Copies of the MIDI messages (NoteOn/NoteOff/SustainOn/SustainOff, absolute times) the episode produced."""
    return [copy.copy(m) for m in env.piano_task.piano.midi_module.get_all_midi_messages()]


def write_midi(messages: Sequence, path: str | os.PathLike) -> Path:
    """What the hands played, as a standard MIDI file (one piano track, 120 bpm, 960 ticks a second)."""
    import mido
    from robopianist.music import midi_message as mm

    path = Path(path)
    track = mido.MidiTrack([mido.MetaMessage("set_tempo", tempo=_TEMPO_US, time=0)])
    last_tick = 0
    for m in sorted(messages, key=lambda m: m.time):
        tick = round(m.time * 1e6 / _TEMPO_US * _TICKS_PER_BEAT)
        delta, last_tick = tick - last_tick, tick
        if isinstance(m, mm.NoteOn):
            track.append(mido.Message("note_on", note=m.note, velocity=m.velocity, time=delta))
        elif isinstance(m, mm.NoteOff):
            track.append(mido.Message("note_off", note=m.note, velocity=0, time=delta))
        else:
            value = 127 if isinstance(m, mm.SustainOn) else 0
            track.append(mido.Message("control_change", control=64, value=value, time=delta))
    mid = mido.MidiFile(ticks_per_beat=_TICKS_PER_BEAT)
    mid.tracks.append(track)
    with atomic_file(path) as tmp:
        mid.save(str(tmp))
    return path


def synthesize(messages: Sequence, duration_s: float, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """int16 mono waveform of ``messages`` at least ``duration_s`` long (silence when no note was played)."""
    from robopianist.music import midi_message as mm
    from robopianist.music.synthesizer import Synthesizer

    n_min = int(np.ceil(duration_s * sample_rate))
    events = sorted((copy.copy(m) for m in messages), key=lambda m: m.time)
    # robopianist skips sustain-only event lists too: FluidSynth renders them as white noise.
    if not any(isinstance(m, (mm.NoteOn, mm.NoteOff)) for m in events):
        return np.zeros(n_min, dtype=np.int16)
    synth = Synthesizer(sample_rate=sample_rate)
    try:
        wave_i16 = synth.get_samples(events)  # normalised to full scale, 1 s of tail
    finally:
        synth.stop()
    if len(wave_i16) < n_min:
        wave_i16 = np.pad(wave_i16, (0, n_min - len(wave_i16)))
    return wave_i16


def write_wav(waveform: np.ndarray, path: str | os.PathLike, sample_rate: int = SAMPLE_RATE) -> Path:
    path = Path(path)
    with atomic_file(path) as tmp, wave.open(str(tmp), "wb") as wf:
        wf.setnchannels(1)
        wf.setsampwidth(2)
        wf.setframerate(sample_rate)
        wf.writeframes(np.asarray(waveform, dtype=np.int16).tobytes())
    return path


def mux(video: str | os.PathLike, audio: str | os.PathLike, path: str | os.PathLike) -> Path:
    """MP4 with the video stream copied and the WAV encoded as AAC; needs the ``ffmpeg`` binary."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        raise RuntimeError(
            "ffmpeg is not on PATH; install it (apt-get install ffmpeg) to mux audio into the video"
        )
    path = Path(path)
    with atomic_file(path) as tmp:
        cmd = [exe, "-nostdin", "-y", "-loglevel", "error", "-i", str(video), "-i", str(audio)]
        cmd += ["-map", "0:v", "-map", "1:a", "-c:v", "copy", "-c:a", "aac", "-shortest", str(tmp)]
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"ffmpeg could not mux {audio} into {video}: {result.stderr.strip()}")
    return path
