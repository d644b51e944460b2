"""The bevlab command line, in process and as a program."""

from __future__ import annotations

import json
import subprocess
import sys

from bevlab.cli import COMMANDS, LIGHTNING_COMMANDS, main


def test_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in [*LIGHTNING_COMMANDS, *COMMANDS]:
        assert f"  {name} " in out


def test_unknown_command_is_a_clear_error(capsys):
    assert main(["fitt"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'fitt'" in err and "fit" in err


def test_python_dash_m_and_plugins_json():
    out = subprocess.run(
        [sys.executable, "-m", "bevlab", "--help"], capture_output=True, text=True, check=True
    )
    assert "bevlab commands:" in out.stdout
    out = subprocess.run(
        [sys.executable, "-m", "bevlab", "plugins", "--json"], capture_output=True, text=True, check=True
    )
    listing = json.loads(out.stdout)
    assert set(listing["components"]) >= {
        "backbones",
        "image branches",
        "aggregators",
        "BEV decoders",
        "data modules",
    }


def test_fit_help_is_lightning(capsys):
    try:
        main(["fit", "--help"])
    except SystemExit as e:
        assert e.code == 0
    assert "--trainer.max_epochs" in capsys.readouterr().out
