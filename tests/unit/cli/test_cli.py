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


def test_help_of_commands_that_need_no_model_imports_neither_torch_nor_plugins(tmp_path):
    """``bevlab synth --help`` and ``bevlab prepare ... --help`` start in about a second: no torch, no plugin
    (benchmarks/startup.py times them)."""
    code = (
        "import contextlib, io, sys\n"
        "from bevlab.cli import main\n"
        "for args in (['synth', '--help'], ['prepare', 'nuscenes', '--help'],\n"
        "             ['prepare', 'argoverse2', '--help'], ['ablate', '--help'], ['viz', '--help']):\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        try:\n"
        "            main(args)\n"
        "        except SystemExit as e:\n"
        "            assert e.code == 0, args\n"
        "heavy = ('torch', 'torchvision', 'lightning', 'bevlab_attention_aggregator')\n"
        "assert not [m for m in heavy if m in sys.modules], [m for m in heavy if m in sys.modules]\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "BEVLAB_NO_PLUGINS"}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]


def test_fit_help_imports_no_dataset_devkit_and_freezes_the_imports(tmp_path):
    """``bevlab fit --help`` (as a program) builds the parsers from the classes alone: the datasets' devkits
    (nuscenes-devkit, av2), kornia (colour jitter, homographies) and the table libraries are imported only
    where data is read or augmented; the imported objects are frozen out of the garbage collector, which runs
    again afterwards (benchmarks/startup.py times the command)."""
    code = (
        "import contextlib, gc, io, sys\n"
        "from bevlab.cli import main\n"
        "sys.argv = ['bevlab', 'fit', '--help']\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    try:\n"
        "        main()\n"
        "    except SystemExit as e:\n"
        "        assert e.code == 0, e.code\n"
        "assert '--trainer.max_epochs' in out.getvalue() and 'NuScenesDataModule' in out.getvalue()\n"
        "heavy = ('nuscenes', 'av2', 'kornia', 'pandas', 'pyarrow', 'polars', 'sklearn', 'tensorboard')\n"
        "assert not [m for m in heavy if m in sys.modules], [m for m in heavy if m in sys.modules]\n"
        "assert gc.isenabled() and gc.get_freeze_count() > 0, (gc.isenabled(), gc.get_freeze_count())\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "BEVLAB_NO_PLUGINS"}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]


def test_in_process_calls_leave_the_garbage_collector_alone(capsys):
    import gc

    frozen = gc.get_freeze_count()
    try:
        main(["fit", "--help"])
    except SystemExit as e:
        assert e.code == 0
    assert gc.isenabled() and gc.get_freeze_count() == frozen
