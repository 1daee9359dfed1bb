"""Command-line layer: ``pyspam`` and its commands (``expand``, ``analyze``, ``validate``,
``bench``; ``shear`` is :mod:`pyspam.shear_cli`).

``pyspam`` alone lists the commands, ``pyspam --version`` prints the versions of pyspam and LAMMPS,
every command's ``--help`` ends with examples (:data:`EXAMPLES`) and ``--quiet`` silences its
progress.

Every user error becomes one line on stderr (``pyspam <command>: <message>``) and exit status 2,
with no traceback and nothing overwritten; a run that fails on its way (a LAMMPS error) exits 1 with
LAMMPS's own message and says what the run directory kept.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys

from .cli_args import check_resume_alone, integer, number
from .errors import LammpsError, ParameterError, PyspamError


#: what ``--help`` of each command ends with: commands a user can paste (the parsers' ``prog``)
EXAMPLES = {
    "pyspam": ["pyspam expand                          # the paper's run on embedded defaults",
               "pyspam expand --help                   # every option of a command",
               "pyspam --version"],
    "pyspam expand": [
        "pyspam expand                                   # N = 4096, LAMMPS, to t = 2 tau",
        "pyspam expand --side 32 --out runs/small        # a quick N = 1024 run",
        "pyspam expand --engine numpy --integrator rk4   # the reference engine, RK4",
        "pyspam expand --cell hex --energy 2             # hexagonal cell, a hotter gas",
        "pyspam expand --eos polytrope --gamma 1.4       # another gas, as EAM in LAMMPS",
        "pyspam expand --dim 3 --side 12 --h 4           # the 3D ideal gas, N = 1728",
        "pyspam expand --scene slab --side 128           # against the exact rarefaction",
        "pyspam expand --scene ball --side 48            # against the exact expanding ball",
        "pyspam expand --np 2 --side 128                 # two MPI ranks",
        "pyspam expand --resume runs/expand-L64-001      # continue an interrupted run"],
    "pyspam analyze": [
        "pyspam analyze runs/expand-L64-001/trajectory.lammpstrj --out again.h5",
        "pyspam analyze my.lammpstrj --h 4 --dt 0.01 --grid off --out my.h5",
        "pyspam analyze my.lammpstrj --out my.h5 --backend multiprocessing --workers 2"],
    "pyspam validate": [
        "pyspam validate                       # N = 256, about 20 s here",
        "pyspam validate --side 24 --out runs/val24",
        "pyspam validate --eos polytrope --gamma 1.4    # LAMMPS's EAM against numpy",
        "pyspam validate --dim 3                        # the 3D ideal gas, N = 1000"],
    "pyspam bench": [
        "pyspam bench stability --quick --out runs/stability",
        "pyspam bench accuracy --quick --out runs/accuracy",
        "pyspam bench exact --quick --out runs/exact"],
    "pyspam bench stability": [
        "pyspam bench stability --quick --out runs/stability   # about 30 s",
        "pyspam bench stability --out runs/stability-full"],
    "pyspam bench exact": [
        "pyspam bench exact --quick --out runs/exact       # two resolutions, about a minute",
        "pyspam bench exact --out docs/exact --force"],
    "pyspam bench accuracy": [
        "pyspam bench accuracy --quick --out runs/accuracy      # under two minutes",
        "pyspam bench accuracy --out docs/accuracy --force"],
    "pyspam shear": [
        "pyspam shear --rate 0.1                     # Table I's first row, 400 time units",
        "pyspam shear --rate 0.05 --time 100 --side 16 --out runs/eta",
        "pyspam shear --rate 0.2 --time 20 --side 8 --t-melt 5   # a quick look",
        "pyspam shear --table --rates 0.1 0.05       # several rates, a Table I",
        "pyspam shear --resume runs/shear-eps0.1-001"],
    "pyspam lyapunov": [
        "pyspam lyapunov --side 8 --h 3                     # N = 64, the full spectrum, seconds",
        "pyspam lyapunov --side 16 --vectors ks --equilibrium 2 --out runs/ly16",
        "pyspam lyapunov --side 8 --seed 2 --basis-seed 1   # another start, another basis",
        "pyspam lyapunov --resume runs/lyapunov-L16-001"],
    "pyspam movie": [
        "pyspam movie runs/expand-L64-001 --out expansion.gif           # particles, entropies",
        "pyspam movie runs/expand-L64-001 --field density --out rho.mp4  # an MP4 of rho_g",
        "pyspam movie runs/expand-L64-001 --field all --fps 5 --dpi 60 --out fig1.gif"],
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``error: ...``, exit status 2) and a help that ends with
    examples (:data:`EXAMPLES`, by ``prog``)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message}\n")

    def format_help(self) -> str:
        text = super().format_help()
        examples = EXAMPLES.get(self.prog)
        if examples:
            text += "\nexamples:\n" + "".join(f"  {line}\n" for line in examples)
        return text


class _Version(argparse.Action):
    """``--version``: pyspam's version and that of the LAMMPS library it drives."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="print the versions of pyspam and LAMMPS and exit"):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from . import __version__
        from .lammps_session import lammps_version

        print(f"pyspam {__version__}\nLAMMPS {lammps_version()}")  # stdout, as argparse's own
        parser.exit(0)


def _grid(text: str):
    return None if text.strip().lower() == "off" else number(text)


def _gas_arguments(p) -> None:
    """``--eos`` and ``--gamma``, the same for every command that takes a gas."""
    p.add_argument("--eos", default="ideal", metavar="ideal|polytrope|isothermal",
                   help="equation of state, sound speed 1 at rho0: ideal (default: the paper's "
                   "P = rho^2/2 in 2D, P ~ rho^(5/3) in 3D), polytrope P = K rho^gamma (with "
                   "--gamma), isothermal P = rho; any but the paper's gas runs LAMMPS as EAM")
    p.add_argument("--gamma", type=number, default=None, metavar="G",
                   help="the exponent of --eos polytrope (> 1)")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser: every command's, or, given one of :data:`COMMANDS`, that
    command's alone. ``pyspam expand ...`` parses with expand's parser only, as pip loads only
    the command it runs: the other commands' parsers import their modules (the shear's and the
    studies' defaults: 0.04 s here before a run could start, issue 17)."""
    p = _Parser(prog="pyspam", description="pyspam: the smooth-particle / molecular-dynamics "
                "confined free expansion of Hoover and Posch, run by LAMMPS, analysed by "
                "MDAnalysis.")
    p.add_argument("--version", action=_Version)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser,
                           metavar="command", title="commands")
    for name, add in COMMANDS.items():
        if command is None or name == command:
            add(sub)
    return p


def _add_expand(sub) -> None:
    e = sub.add_parser("expand", help="run the confined free expansion (LAMMPS) and analyse it",
                       description="Confined free expansion of Hoover and Posch (Secs. III-IV): "
                       "an L x L lattice in a periodic 2L x 2L box, run by LAMMPS, analysed by "
                       "MDAnalysis, results in DIR/results.h5.")
    e.add_argument("--side", type=integer, default=64, help="lattice side L, N = L^2 (default 64)")
    e.add_argument("--h", type=number, default=6.0, help="Lucy kernel range (default 6)")
    e.add_argument("--dt", type=number, default=0.05, help="time step (default 0.05)")
    e.add_argument("--t-end", type=number, default=None,
                   help="run length in sound-traversal times tau = 2L/c0 (default 2; the slab: "
                   "as long as its exact solution holds)")
    e.add_argument("--frames", type=integer, default=41,
                   help="frames dumped and analysed, t = 0 included (default 41)")
    e.add_argument("--seed", type=integer, default=1, help="seed of the random velocities")
    e.add_argument("--grid", type=_grid, default=1.0, metavar="SPACING|off",
                   help="grid spacing for S_grid, or off (default 1)")
    e.add_argument("--engine", default="lammps", metavar="lammps|numpy",
                   help="lammps (default) or numpy (the SPAM form, the reference engine)")
    e.add_argument("--integrator", default="verlet", metavar="verlet|rk4",
                   help="velocity Verlet (default; the only one LAMMPS offers here) or rk4 (numpy)")
    e.add_argument("--pair", default=None, metavar="table|lepton|eam",
                   help="how LAMMPS evaluates the forces: table (default for the paper's gas), "
                   "lepton (exact Lucy) or eam (embedded-atom table; the default, and the only "
                   "choice, for any other --eos)")
    _gas_arguments(e)
    e.add_argument("--eam-points", type=integer, default=2001, metavar="N",
                   help="points in r and in rho of an EAM table (default 2001)")
    e.add_argument("--max-table-error", type=number, default=1e-5, metavar="E",
                   help="the largest force error (of the largest force) an EAM table may have, "
                   "measured from LAMMPS before the run; a coarser table is refused (default 1e-5)")
    e.add_argument("--scene", default="block", metavar="block|slab|ball",
                   help="block (default: the paper's L x L block); slab: a layer L thick along "
                   "x, --width across, at rest, checked against the exact rarefaction into vacuum; "
                   "ball: the exact expanding ball of the ideal gas, checked against it")
    e.add_argument("--width", type=integer, default=None, metavar="W",
                   help="the slab's periodic width in lattice spacings (default the smallest "
                   "above 2h)")
    e.add_argument("--u0", type=number, default=None, metavar="U",
                   help="the slab's halves move apart at -U and +U (in c0; default 0, at rest): "
                   "the double rarefaction from its middle, checked against its exact solution")
    e.add_argument("--dim", type=integer, default=2, metavar="1|2|3",
                   help="dimension (default 2); 3 runs an L^3 cube in a (2L)^3 box, the ideal gas "
                   "P ~ rho^(5/3) by default (embedded-atom in LAMMPS); 1 is a slab in the numpy "
                   "engine")
    e.add_argument("--cell", default="square", metavar="square|hex",
                   help="periodic cell: square (default) or hex, a 60-degree rhombus whose images "
                   "form a hexagonal lattice (paper Sec. IV)")
    e.add_argument("--energy", type=number, default=None,
                   help="total energy per particle, self terms included (default m u(rho0), the "
                   "gas at rest: 0.5 = rho0 D^2/2 for the paper's; larger makes a hot gas)")
    e.add_argument("--reversal", type=integer, default=0, metavar="K",
                   help="also check time reversal: K steps out, velocities reversed, K back "
                   "(the paper's accuracy check; reported beside the energy error)")
    e.add_argument("--out", default=None, metavar="DIR",
                   help="run directory (default: a new runs/expand-L<side>-NNN)")
    e.add_argument("--force", action="store_true", help="overwrite the outputs of a previous run")
    e.add_argument("--resume", default=None, metavar="DIR",
                   help="continue an interrupted run from its last checkpoint (its parameters "
                   "come from DIR/run.json; give no other run options)")
    e.add_argument("--checkpoint-every", type=integer, default=None, metavar="FRAMES",
                   help="frames between checkpoints, which --resume continues from (default: "
                   "about every 1000 steps with LAMMPS, every frame with numpy)")
    e.add_argument("--np", type=integer, default=1, metavar="K", dest="nprocs",
                   help="run the MD over K MPI ranks (mpiexec, LAMMPS's domain decomposition; "
                   "default 1, in-process)")
    e.add_argument("--threads", type=integer, default=1, metavar="T",
                   help="OpenMP threads per rank (LAMMPS's /omp styles; default 1)")
    e.add_argument("--balance", default=None, metavar="none|static|dynamic",
                   help="load balance of the ranks: recursive bisection once (static) or also "
                   "every 100 steps (dynamic, the default with --np > 1), or LAMMPS's default "
                   "grid (none)")
    e.add_argument("--oversubscribe", action="store_true",
                   help="allow more ranks x threads than this machine's cores")
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    e.set_defaults(run=_expand)


def _add_analyze(sub) -> None:
    a = sub.add_parser("analyze", help="analyse a LAMMPS text dump (id, x, y, z, vx, vy, vz)",
                       description="SPAM densities, energies and entropies of every frame of a "
                       "LAMMPS text dump, written to an HDF5 file.")
    a.add_argument("dump", help="LAMMPS text dump with id, x, y, z, vx, vy, vz in any order")
    a.add_argument("--h", type=number, default=6.0, help="Lucy kernel range (default 6)")
    a.add_argument("--dt", type=number, default=0.05, help="MD time step of the dump (default 0.05)")
    a.add_argument("--tau", type=number, default=None,
                   help="time unit of t_over_tau (default: box side / c0, that is 2L/c0)")
    a.add_argument("--grid", type=_grid, default=1.0, metavar="SPACING|off",
                   help="grid spacing for S_grid, or off (default 1)")
    a.add_argument("--backend", default="serial", metavar="serial|multiprocessing|dask",
                   help="MDAnalysis backend for the frames (default serial, with a progress bar)")
    a.add_argument("--workers", type=integer, default=1,
                   help="processes for a parallel backend (default 1)")
    a.add_argument("--dim", type=integer, default=None, metavar="2|3",
                   help="dimension (default the dump's: 3 if its z coordinates vary)")
    _gas_arguments(a)
    a.add_argument("--out", required=True, metavar="FILE.h5", help="results file to write")
    a.add_argument("--force", action="store_true", help="overwrite an existing results file")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(run=_analyze)


def _add_validate(sub) -> None:
    val = sub.add_parser("validate", help="cross-validate LAMMPS against the numpy SPAM engine",
                         description="One initial state through both engines: forces, "
                         "trajectories, a full expansion, convergence orders (2D paper's gas) and "
                         "time reversal, as a table of checks; exit status 1 if any fails.")
    val.add_argument("--side", type=integer, default=None,
                     help="lattice side L (default 16 in 2D, 10 in 3D)")
    val.add_argument("--h", type=number, default=None,
                     help="Lucy kernel range (default 6 in 2D, 4 in 3D)")
    val.add_argument("--dim", type=integer, default=2, metavar="2|3", help="dimension (default 2)")
    _gas_arguments(val)
    val.add_argument("--out", default=None, metavar="DIR",
                     help="run directory (default: a new runs/validate-L<side>-NNN)")
    val.add_argument("--force", action="store_true", help="overwrite a previous validation")
    val.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    val.set_defaults(run=_validate)


def _add_bench(sub) -> None:
    b = sub.add_parser("bench", help="studies of accuracy and stability",
                       description="Work-precision and stability studies.")
    bsub = b.add_subparsers(dest="study", required=True, parser_class=_Parser)
    bs = bsub.add_parser("stability", help="stiff and extreme cases, each judged by its behaviour",
                         description="Run the named stiff and extreme cases and write a report "
                         "table (stability.csv, stability.md; stability.json with every row's "
                         "figures); exit status 1 if any behaves wrongly.")
    bs.add_argument("--quick", action="store_true", help="small versions (about 30 s)")
    bs.add_argument("--out", required=True, metavar="DIR", help="directory for the report")
    bs.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    bs.set_defaults(run=_stability)
    from .accuracy_report import add_accuracy_parser
    from .exact_study import add_exact_parser

    # each command's parser names the function that runs it (argparse's set_defaults idiom)
    add_accuracy_parser(bsub).set_defaults(run=_accuracy)
    add_exact_parser(bsub).set_defaults(run=_exact)


def _add_shear(sub) -> None:
    from .shear_cli import add_shear_parser

    add_shear_parser(sub).set_defaults(run=_shear)


def _add_lyapunov(sub) -> None:
    from .lyapunov_cli import add_lyapunov_parser

    add_lyapunov_parser(sub).set_defaults(run=_lyapunov)


def _add_movie(sub) -> None:
    from .movie import add_movie_parser

    add_movie_parser(sub).set_defaults(run=_movie)


#: the commands, in the order ``pyspam`` lists them, each with the function adding its parser
COMMANDS = {"expand": _add_expand, "analyze": _add_analyze, "validate": _add_validate,
            "bench": _add_bench, "shear": _add_shear, "lyapunov": _add_lyapunov,
            "movie": _add_movie}


def _option_names(parser: argparse.ArgumentParser) -> set[str]:
    """Every option name of the parser and its subcommands, without the leading dashes."""
    names = set()
    for action in parser._actions:
        names.update(o.lstrip("-") for o in action.option_strings)
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                names |= _option_names(sub)
    return names


def _flag(name: str, options: set[str]) -> str:
    """A parameter's name as the user typed it: ``t_end`` -> ``--t-end`` where that is an option."""
    flag = name.replace("_", "-")
    return f"--{flag}" if flag in options else name


def _progress_lines(args):
    """Progress as lines on stderr, or nothing with ``--quiet``."""
    if getattr(args, "quiet", False):
        return lambda msg: None
    return lambda msg: print(msg, file=sys.stderr, flush=True)


def _expand(args, command_line: str, argv) -> int:
    from .runs import expand, resume
    from .scenes import FreeExpansion

    if args.resume is not None:
        check_resume_alone(argv)
        report = resume(args.resume, verbose=not args.quiet, command_line=command_line)
        print(f"run directory: {report.run_dir}  (resumed, {report.attrs['method']})")
        return _print_report(report)
    scene = FreeExpansion(side=args.side, h=args.h, dt=args.dt, t_end=args.t_end,
                          frames=args.frames, seed=args.seed, grid=args.grid,
                          energy=args.energy, cell=args.cell, eos_name=args.eos,
                          gamma=args.gamma, dim=args.dim, shape=args.scene,
                          width=args.width, u0=args.u0)
    report = expand(scene, args.out, engine=args.engine, integrator=args.integrator,
                    pair=args.pair, reversal=args.reversal, nprocs=args.nprocs,
                    threads=args.threads, balance=args.balance,
                    oversubscribe=args.oversubscribe, eam_points=args.eam_points,
                    max_table_error=args.max_table_error,
                    checkpoint_every=args.checkpoint_every,
                    force=args.force, verbose=not args.quiet, command_line=command_line)
    print(f"run directory: {report.run_dir}  ({report.attrs['method']}, N = {scene.n}, "
          f"h = {scene.h:g}, dt = {scene.dt:g}, {scene.steps} steps, tau = {scene.tau:g})")
    return _print_report(report)


def _analyze(args, command_line: str, argv) -> int:
    from .kernels import check_positive
    from .analyze_dump import analyze

    h = check_positive("h", args.h)
    dt = check_positive("dt", args.dt)
    tau = None if args.tau is None else check_positive("tau", args.tau)
    grid = None if args.grid is None else check_positive("grid", args.grid)
    report = analyze(args.dump, args.out, h=h, dt=dt, grid=grid, tau=tau, force=args.force,
                     verbose=not args.quiet, command_line=command_line,
                     backend=args.backend, workers=args.workers, dim=args.dim,
                     eos_name=args.eos, gamma=args.gamma)
    print(f"results: {report.results_file}  (N = {report.attrs['N']})")
    return _print_report(report)


def _print_report(report) -> int:
    from .report import error_report, summary_table

    print(summary_table(report.series, n=int(report.attrs["N"])))
    print(error_report(report.attrs))
    return 0


def _validate(args, command_line: str, argv) -> int:
    from .validate import format_table, validate

    checks, run_dir = validate(args.side, args.out, force=args.force,
                               progress=_progress_lines(args), dim=args.dim,
                               eos_name=args.eos, gamma=args.gamma, h=args.h)
    print(format_table(checks))
    failed = [c for c in checks if c.passed is False]
    print(f"{len(checks) - len(failed)} of {len(checks)} checks passed or informed, "
          f"{len(failed)} failed; table in {run_dir / 'validation.csv'}")
    return 1 if failed else 0


def _stability(args, command_line: str, argv) -> int:
    from .extremes import format_markdown, run_stability

    rows = run_stability(args.out, quick=args.quick, progress=_progress_lines(args))
    print(format_markdown(rows), end="")
    wrong = [r for r in rows if not r.ok]
    print(f"{len(rows) - len(wrong)} of {len(rows)} behaved as promised; report in {args.out}")
    return 1 if wrong else 0


def _accuracy(args, command_line: str, argv) -> int:
    from .accuracy_report import accuracy_main

    return accuracy_main(args, command_line)


def _exact(args, command_line: str, argv) -> int:
    from .exact_study import format_orders, run_exact_study

    res = run_exact_study(args.out, quick=args.quick, progress=_progress_lines(args),
                          force=args.force)
    print(format_orders(res["orders"]))
    print(f"wrote exact.csv, exact_orders.csv, exact.json, exact.png in {res['out']} "
          f"({res['wall_s']:.0f} s)")
    return 0


def _shear(args, command_line: str, argv) -> int:
    from .shear_cli import run_shear_command

    return run_shear_command(args, command_line, argv)


def _movie(args, command_line: str, argv) -> int:
    from .movie import make_movie

    movie = make_movie(args.run_path, args.out, field=args.field, fps=args.fps, grid=args.grid,
                       dpi=args.dpi, force=args.force, verbose=not args.quiet)
    print(f"wrote {movie.path} ({movie.frames} frames, {movie.field}, "
          f"{movie.path.stat().st_size / 1024:.0f} KB, {movie.wall:.1f} s)")
    return 0


def _lyapunov(args, command_line: str, argv) -> int:
    from .lyapunov_cli import run_lyapunov_command

    return run_lyapunov_command(args, command_line, argv)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["expand"] and not {"-h", "--help"} & set(argv):
        from .analysis_worker import start_early

        start_early()  # its start-up overlaps the parser's imports (issue 17)
    parser = build_parser(argv[0] if argv[:1] and argv[0] in COMMANDS else None)
    if not argv:  # ``pyspam`` alone: what it can do
        print(parser.format_help(), end="")
        return 0
    args = parser.parse_args(argv)
    prog = f"pyspam {args.command}"
    command_line = shlex.join(["pyspam", *argv])
    try:
        return args.run(args, command_line, argv)
    except ParameterError as exc:
        print(f"{prog}: {_flag(exc.name, _option_names(parser))} must be {exc.allowed}, "
              f"got {exc.got!r}", file=sys.stderr)
        return exc.exit_status
    except LammpsError as exc:
        run_dir = getattr(exc, "run_dir", None)
        where = f"; {run_dir} keeps in.lammps, log.lammps and the frames so far" if run_dir else ""
        print(f"{prog}: {exc}{where}", file=sys.stderr)
        return exc.exit_status
    except PyspamError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a permission: one line, the run directory says the rest
        print(f"{prog}: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 1


def console() -> None:
    """The ``pyspam`` command: :func:`main`, its output flushed, then the process's end without
    the interpreter's teardown. Nothing is left to it: LAMMPS's instances are closed, every file
    a command writes is closed (and renamed into place) before :func:`main` returns, and a kept
    analysis process ends with this one (:mod:`pyspam.analysis_worker`: the kernel's
    PR_SET_PDEATHSIG, else the end of its input). The teardown (the kept worker's exit waited
    for, 0.03 s, then numpy's and pyspam's modules) took 0.16 s of every run here, after its
    work was done (issue 17). A library caller's :func:`main` returns as before."""
    code = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a closed pipe: Python's own exit reports it, as before
        sys.exit(code)
    os._exit(code)


if __name__ == "__main__":
    console()
