"""Command-line layer, shear: ``pyspam shear`` (arguments, validation, the report it prints)."""

from __future__ import annotations

import argparse

from .cli_args import check_resume_alone, integer, number
from .kernels import check_nonnegative
from .errors import ParameterError
from .shear import TABLE_RATES, Shear


def add_shear_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``pyspam shear`` to an ``argparse`` subparsers object; return the new parser."""
    p = subparsers.add_parser(
        "shear", help="shear viscosity by isoenergetic homogeneous shear (Table I)",
        description="Isoenergetic SLLOD shear of the Lucy fluid (Hoover and Posch, Sec. IV, "
        "Table I): N = side^2 particles at rho0/4, Lees-Edwards images, the total energy held "
        "constant; eta = -Pxy/eps from the last half; results in DIR/results.h5.")
    p.add_argument("--rate", type=number, default=None, metavar="EPS",
                   help="shear rate du_x/dy (>= 0; required unless --table)")
    p.add_argument("--time", type=number, default=None, metavar="T",
                   help="shear run length (default: by rate: 400 at 0.1 ... 3000 at 0.01, else "
                   "30/EPS)")
    p.add_argument("--dt", type=number, default=0.005, help="time step (default 0.005)")
    p.add_argument("--side", type=integer, default=32, help="N = side^2, box 2 side (default 32)")
    p.add_argument("--seed", type=integer, default=1, help="seed of the start velocities")
    p.add_argument("--t-melt", type=number, default=Shear.t_melt, metavar="T",
                   help="time of the equilibrium run that melts the lattice before the shear "
                   f"(>= 0; default {Shear.t_melt:g})")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="run directory (default a new runs/shear-eps<EPS>-NNN)")
    p.add_argument("--force", action="store_true", help="overwrite the outputs of a previous run")
    p.add_argument("--table", action="store_true",
                   help="run several rates and print a table in the shape of Table I")
    p.add_argument("--rates", type=number, nargs="+", default=None, metavar="EPS",
                   help=f"rates for --table (default {' '.join(f'{r:g}' for r in TABLE_RATES)})")
    p.add_argument("--dump", action="store_true",
                   help="also write a trajectory dump (every sample, 1 time unit)")
    p.add_argument("--checkpoint-every", type=number, default=None, metavar="T",
                   help="write a checkpoint every T time units (default a twentieth of the run)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue an interrupted run (or --table) from its last checkpoint (its "
                   "parameters come from DIR/run.json; give no other run options)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run_shear_command(args, command_line: str = "", argv=()) -> int:
    """Run ``pyspam shear`` from parsed arguments; raise ParameterError/PyspamError on bad input.
    ``argv`` (the command line's arguments) is checked for options given beside ``--resume``."""
    # here, not at the top: the parser of every pyspam command imports this module (issue 17)
    from .shear_pipeline import (ShearReport, _read_run, default_time, report_lines,
                                 resume_shear, shear, shear_table)

    if args.resume is not None:
        check_resume_alone(argv)
        rep = resume_shear(args.resume, verbose=not args.quiet, command_line=command_line)
        if isinstance(rep, ShearReport):
            print(f"run directory: {rep.run_dir}  (resumed)")
            for line in report_lines(Shear.from_arguments(_read_run(rep.run_dir)["scene"]),
                                     rep.attrs):
                print(line)
        return 0
    if args.table:
        if args.rate is not None:
            raise ParameterError("rate", "not given with --table (use --rates)", args.rate)
        rates = args.rates if args.rates else list(TABLE_RATES)
        for r in rates:
            check_nonnegative("rates", r)
        base = Shear(dt=args.dt, side=args.side, seed=args.seed, t_melt=args.t_melt)
        shear_table(rates, times=args.time, out=args.out, force=args.force, base=base,
                    verbose=not args.quiet, command_line=command_line,
                    checkpoint_every=args.checkpoint_every)
        return 0
    if args.rates is not None:
        raise ParameterError("rates", "given only with --table", args.rates)
    if args.rate is None:
        raise ParameterError("rate", "given (--rate EPS, a finite number >= 0) unless --table",
                             None)
    rate = check_nonnegative("rate", args.rate)
    scene = Shear(rate=rate, time=default_time(rate) if args.time is None else args.time,
                  dt=args.dt, side=args.side, seed=args.seed, t_melt=args.t_melt)
    rep = shear(scene, args.out, force=args.force, dump=args.dump, verbose=not args.quiet,
                command_line=command_line, checkpoint_every=args.checkpoint_every)
    print(f"run directory: {rep.run_dir}")
    for line in report_lines(scene, rep.attrs):
        print(line)
    return 0
