"""The root ``pointcal`` command: usage errors are one message and a non-zero exit."""

import pytest

from planner.cli import main


def test_unknown_option_is_a_usage_error_not_a_traceback(capsys):
    rc = main(["catalog", "build", "--no-such-option"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "No such option" in err
    assert "Traceback" not in err


def test_bad_integer_is_a_usage_error(capsys):
    rc = main(["catalog", "build", "--seed", "abc"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "--seed" in err and "Traceback" not in err


def test_version_and_help_exit_zero(capsys):
    assert main(["--version"]) == 0
    assert "pointcal" in capsys.readouterr().out
    assert main(["--help"]) == 0


def test_json_output_has_no_stray_stderr_lines(capsys):
    # The progress display is off when stderr is not a terminal (as under pytest).
    assert main(["plan", "strategies", "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip() == ""


def test_interrupt_exit_code_is_returned(monkeypatch):
    import planner.cli.root as cli

    monkeypatch.setattr(cli, "app", lambda **kw: 130)
    assert cli.main(["anything"]) == 130


@pytest.mark.parametrize(
    "argv",
    [
        ["catalog", "build", "--sky", "synthetic", "--out", ""],
        ["catalog", "build", "--sky", "synthetic", "--out="],
        ["plan", "weekly", "--catalog", " ", "--out", "x"],
    ],
)
def test_an_empty_path_option_is_a_usage_error(tmp_path, monkeypatch, capsys, argv):
    # --out "" (a script's unset variable) wrote into the current folder
    from planner.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert "empty value" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
