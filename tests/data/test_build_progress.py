"""A build writing to a log file (no terminal) reports each finished song on its own line."""

from pianoverse.data.build import _progress


def test_progress_prints_a_line_per_song_without_a_terminal(capsys) -> None:
    with _progress(True, 2, "card") as advance:
        advance("song-a", None)
        advance("song-b", "expert F1 0.100 < specialists.min_f1 0.2")
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "building card: 2 songs"
    assert lines[1].startswith("[1/2] song-a (")
    assert lines[2].startswith("[2/2] song-b skipped: expert F1 0.100")


def test_progress_disabled_prints_nothing(capsys) -> None:
    with _progress(False, 2, "card") as advance:
        advance("song-a", None)
    assert capsys.readouterr().out == ""
