"""The command line's habits: ``pyspam`` alone lists the commands, ``--version`` names pyspam's and
LAMMPS's versions, every command's ``--help`` ends with examples that parse, ``--quiet`` exists
everywhere a command reports progress."""

import shlex

import pytest

from helpers import run_main
from pyspam import __version__, cli
from pyspam.lammps_session import lammps_version

COMMANDS = ["expand", "analyze", "validate", "shear", "bench stability", "bench accuracy",
            "bench exact", "movie"]


def test_pyspam_alone_lists_its_commands(capsys):
    code, out, err = run_main([], capsys)
    assert code == 0 and err == ""
    for name in ("expand", "analyze", "validate", "bench", "shear"):
        assert f"\n    {name} " in out
    assert "examples:" in out


def test_version_names_pyspam_and_lammps(capsys):
    code, out, _ = run_main(["--version"], capsys)
    assert code == 0
    assert out.splitlines() == [f"pyspam {__version__}", f"LAMMPS {lammps_version()}"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help_with_examples_and_quiet(command, capsys):
    code, out, _ = run_main([*command.split(), "--help"], capsys)
    assert code == 0
    assert "--quiet" in out
    examples = out.split("\nexamples:\n", 1)[1].splitlines()
    assert examples
    for line in examples:
        argv = shlex.split(line, comments=True)
        assert argv[:1 + len(command.split())] == ["pyspam", *command.split()], line
        args = cli.build_parser().parse_args(argv[1:])  # every example parses
        assert args.command == command.split()[0]


@pytest.mark.parametrize("command, runner", [
    ("expand", "_expand"), ("analyze x.lammpstrj --out x.h5", "_analyze"),
    ("validate", "_validate"), ("shear --rate 0.1", "_shear"),
    ("bench stability --out d", "_stability"), ("bench accuracy --out d", "_accuracy"),
    ("bench exact --out d", "_exact"), ("movie runs/x --out x.gif", "_movie")])
def test_every_command_runs_its_own_function(command, runner):
    """Each parser names its runner (set_defaults): no command can fall through to another's code
    (``bench stability`` once ran ``analyze``'s and died with a traceback)."""
    args = cli.build_parser().parse_args(command.split())
    assert args.run is getattr(cli, runner)


def test_a_command_alone_parses_as_in_the_whole_parser():
    """``pyspam CMD ...`` builds CMD's parser only (cli.build_parser(CMD)): the same help, the
    same parse of each example, the same runner as the parser of every command gives."""
    whole = cli.build_parser()
    assert list(cli.COMMANDS) == ["expand", "analyze", "validate", "bench", "shear", "lyapunov",
                                  "movie"]  # pyspam's listing, in this order
    for command in [*COMMANDS, "lyapunov"]:
        argv = command.split()
        alone = cli.build_parser(argv[0])
        assert _help(alone, argv) == _help(whole, argv)
        for line in cli.EXAMPLES[f"pyspam {command}"]:
            example = shlex.split(line, comments=True)[1:]
            assert vars(alone.parse_args(example)) == vars(whole.parse_args(example)), line


def _help(parser, argv) -> str:
    """The help of the subcommand ``argv`` of ``parser``."""
    import argparse

    for word in argv:
        (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        parser = action.choices[word]
    return parser.format_help()


def test_help_examples_exist_for_every_parser():
    """No command without examples: every prog the parser builds is a key of EXAMPLES."""
    import argparse

    progs = []

    def walk(parser):
        progs.append(parser.prog)
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    walk(sub)

    walk(cli.build_parser())
    assert set(progs) == set(cli.EXAMPLES)


def test_the_error_line_names_the_method_then_its_errors_then_its_times():
    """One line, errors next to run times; the method is not followed by "error:" (which read
    like a failure)."""
    from pyspam.report import error_report

    line = error_report({"method": "lammps-verlet-table-linear-20000", "energy_error_max": 1.3e-6,
                         "md_energy_error_max": 1.2e-6, "engine": "lammps",
                         "pair_style": "table linear 20000", "table_force_error": 1e-4,
                         "table_energy_error": 4.2e-7, "wall_md": 8.14, "wall_analysis": 0.71,
                         "wall_total": 9.3})
    assert line == ("lammps-verlet-table-linear-20000 | energy error 1.3e-06 (analysis of the "
                    "float32 dump); 1.2e-06 (lammps float64); table error 1.0e-04 force, 4.2e-07 "
                    "energy | run time: MD 8.1 s, analysis 0.7 s, total 9.3 s")
    beside = error_report({"energy_error_max": 1e-6, "wall_analysis": 0.04, "wall_md": 7.0,
                           "analysis_beside_md": 1})
    assert beside.endswith("| run time: MD 7.0 s, analysis after the MD 0.0 s (it ran beside "
                           "it)")
