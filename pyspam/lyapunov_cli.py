"""Command-line layer, Lyapunov: ``pyspam lyapunov`` (arguments, the report it prints)."""

from __future__ import annotations

import argparse

from .cli_args import check_resume_alone, integer, number


def add_lyapunov_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``pyspam lyapunov`` to an ``argparse`` subparsers object; return the new parser."""
    p = subparsers.add_parser(
        "lyapunov", help="Lyapunov spectrum and local KS entropy along a free expansion (numpy)",
        description="A free expansion of the paper's gas (2D, numpy engine) carried with its "
        "tangent vectors (the exact tangent map of velocity Verlet, QR re-orthonormalisation): "
        "the spectrum, the local exponents of every QR interval, the local Kolmogorov-Sinai "
        "entropy h(t) and the entropy series of the same states, in DIR/results.h5. The paper's "
        "open conjecture (Sec. V) compares h(t) with the entropy rise.")
    p.add_argument("--side", type=integer, default=8, help="lattice side L, N = L^2 (default 8)")
    p.add_argument("--h", type=number, default=3.0, help="Lucy kernel range (default 3)")
    p.add_argument("--dt", type=number, default=0.05, help="time step (default 0.05)")
    p.add_argument("--t-end", type=number, default=2.0,
                   help="the expansion's length in tau = 2L/c0 (default 2)")
    p.add_argument("--equilibrium", type=number, default=0.0, metavar="T",
                   help="continue T tau in the expanded state, whose mean h is h_eq (default 0)")
    p.add_argument("--vectors", default="full", metavar="full|ks|K",
                   help="tangent vectors: full (all 4N, default), ks (the first 2N: enough for "
                   "the KS entropy) or a number K")
    p.add_argument("--qr-every", type=integer, default=5, metavar="K",
                   help="steps between QR re-orthonormalisations (default 5)")
    p.add_argument("--seed", type=integer, default=1, help="seed of the random velocities")
    p.add_argument("--basis-seed", type=integer, default=0,
                   help="seed of the initial tangent basis (default 0)")
    p.add_argument("--warmup", type=number, default=0.5, metavar="T",
                   help="back-run of T tau before t = 0 over which the vectors converge "
                   "(default 0.5)")
    p.add_argument("--frames", type=integer, default=41,
                   help="entropy frames over the expansion (default 41)")
    p.add_argument("--integrator", default="verlet", metavar="verlet|rk4",
                   help="velocity Verlet (default) or RK4 with the variational equations")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="run directory (default a new runs/lyapunov-L<side>-NNN)")
    p.add_argument("--force", action="store_true", help="overwrite the outputs of a previous run")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue an interrupted run from its checkpoint (give no other run "
                   "options)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run_lyapunov_command(args, command_line: str = "", argv=()) -> int:
    """Run ``pyspam lyapunov`` from parsed arguments (ParameterError/PyspamError on bad input)."""
    from .lyapunov_run import LyapunovScene, report_lines, resume_lyapunov, run_lyapunov

    if args.resume is not None:
        check_resume_alone(argv)
        rep = resume_lyapunov(args.resume, verbose=not args.quiet, command_line=command_line)
        print(f"run directory: {rep.run_dir}  (resumed)")
    else:
        scene = LyapunovScene(side=args.side, h=args.h, dt=args.dt, t_end=args.t_end,
                              equilibrium=args.equilibrium, vectors=args.vectors,
                              qr_every=args.qr_every, seed=args.seed, basis_seed=args.basis_seed,
                              warmup=args.warmup, frames=args.frames, integrator=args.integrator)
        rep = run_lyapunov(scene, args.out, force=args.force, verbose=not args.quiet,
                       command_line=command_line)
        print(f"run directory: {rep.run_dir}")
    for line in report_lines(rep.attrs):
        print(line)
    return 0
