"""Lyapunov spectra of the SPAM / Lucy-potential dynamics (issue 16, first part): the tangent map
of velocity Verlet and the Benettin / Shimada-Nagashima algorithm, in the numpy engine.

The paper's gas is molecular dynamics with the pair potential phi = m D^2 w (paper Sec. II); its
tangent dynamics is one Hessian per step, in 2x2 (d x d) blocks

    K(r) = (phi'/r) I + (phi'' - phi'/r) r_hat r_hat^T,   H_ii = sum_j K_ij,  H_ij = -K_ij,

with phi'/r = -m D^2 F(r) (F = -w'/r, :attr:`pyspam.kernels.Lucy.f_over_r`) and
phi'' = m D^2 w''(r). Lucy's w, w' and w'' vanish at r = h and phi'' - phi'/r vanishes at r = 0,
so K is continuous at the cutoff and at coincident particles: the tangent flow is well defined.
(The pair Hessian is exact only for the rho^2 gas; other equations of state add many-body terms.)

The tangent map is the exact linearisation of the velocity-Verlet step of
:func:`pyspam.numpy_engine.verlet_step` (J = -H/m the Jacobian of the accelerations):

    dv' = dv + (dt/2) J(x) dx,   dx_new = dx + dt dv',   dv_new = dv' + (dt/2) J(x_new) dx_new,

a symplectic map, so the sum of all 2dN exponents vanishes: each QR step's sum of ln R_ii is
zero to round-off, a hard check (:func:`spectrum` returns it). The k tangent vectors are
re-orthonormalised by QR (R_ii > 0) every ``qr_every`` steps and the ln R_ii accumulated; the
sum of the first j exponents is the growth rate of j-volumes, so the Kolmogorov-Sinai sum
(Pesin: the sum of the positive exponents) needs the first 2dN/2 vectors only.
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError
from .neighbours import columns, neighbour_pairs, pair_components, positions_in


def pair_hessian(x, box, kernel, m: float = 1.0, D: float = 1.0, pairs=None):
    """The Hessian H (dN x dN, scipy.sparse CSR, row i*d + a) of the pair potential m D^2 w at
    positions ``x``: blocks H_ij = -K_ij and H_ii = sum_j K_ij (module notes). ``pairs`` (i, j)
    default: all pairs closer than h."""
    from scipy.sparse import coo_matrix

    x, box = positions_in(x, box)
    n, dim = x.shape
    if pairs is None:
        pairs = neighbour_pairs(x, box, kernel.radius)
    i, j = (np.asarray(p, dtype=np.intp) for p in pairs)
    comps, r2 = pair_components(columns(x), box, i, j)
    r = np.sqrt(r2)
    amp = m * D * D
    phi1_r = -amp * kernel.f_over_r(r)                   # phi'/r
    diff = amp * kernel.d2wdr2(r) - phi1_r               # phi'' - phi'/r, zero at r = 0
    rvec = np.stack(comps, axis=1)                       # (M, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        rhat = np.where(r[:, None] > 0, rvec / r[:, None], 0.0)
    blocks = (phi1_r[:, None, None] * np.eye(dim)[None]
              + diff[:, None, None] * rhat[:, :, None] * rhat[:, None, :])   # K_ij, (M, d, d)
    a, b = np.meshgrid(np.arange(dim), np.arange(dim), indexing="ij")
    rows, cols, vals = [], [], []
    for p, q, sign in ((i, j, -1.0), (j, i, -1.0), (i, i, 1.0), (j, j, 1.0)):
        rows.append((p[:, None, None] * dim + a[None]).ravel())
        cols.append((q[:, None, None] * dim + b[None]).ravel())
        vals.append((sign * blocks).ravel())
    return coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(dim * n, dim * n)).tocsr()


def hessian_product(x, box, kernel, dx, m: float = 1.0, D: float = 1.0, pairs=None):
    """H dx for the pair potential m D^2 w: ``dx`` of shape (N, d, k) (k tangent vectors), the
    result of the same shape (:func:`pair_hessian`)."""
    n, dim, k = dx.shape
    hess = pair_hessian(x, box, kernel, m, D, pairs)
    return (hess @ dx.reshape(n * dim, k)).reshape(n, dim, k)


def spectrum(x, v, box, kernel, *, dt: float, steps: int, n_vectors: int | None = None,
             qr_every: int = 1, m: float = 1.0, D: float = 1.0, seed: int = 0, skin: float = 1.0,
             on_qr=None):
    """The Lyapunov spectrum of velocity Verlet for the Lucy pair potential from ``(x, v)``.

    Parameters
    ----------
    x, v : array_like, shape (N, d)
    box : array_like, shape (d,)
    kernel : Lucy
    dt, steps : the time step and the number of steps
    n_vectors : int, optional
        Tangent vectors (default all 2dN: the full spectrum).
    qr_every : int
        Steps between re-orthonormalisations.
    on_qr : callable, optional
        ``on_qr(state, ln_r)`` after every QR step (the numpy engine's State and that step's
        ln R_ii): what a study records along the way (its entropies, the local exponents).

    Returns
    -------
    dict
        ``exponents`` (n_vectors,), time averages in the order of the vectors (the first
        converges to the largest, Benettin); ``local`` (n_qr, n_vectors) the
        local exponents ln R_ii / (qr_every dt) of every QR step; ``sum_per_qr`` the largest
        |sum ln R_ii| of a QR step over all 2dN vectors (round-off, if n_vectors is 2dN);
        ``x``, ``v`` the final state.
    """
    from .eos import IsomorphicIdealGas
    from .numpy_engine import init_state, verlet_step
    from .spam import SpamForce

    x, box = positions_in(x, box)
    v = np.asarray(v, dtype=np.float64)
    n, dim = x.shape
    size = 2 * dim * n
    k = size if n_vectors is None else int(n_vectors)
    if not 1 <= k <= size:
        raise ParameterError("n_vectors", f"an integer in [1, {size}]", n_vectors)
    if steps < qr_every or qr_every < 1:
        raise ParameterError("steps", f"at least qr_every = {qr_every}", steps)
    force = SpamForce(box, kernel, IsomorphicIdealGas(D=D, m=m), m=m, skin=skin)
    state = init_state(x, v, force)
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((size, k)))
    dx = q[: dim * n].reshape(n, dim, k).copy()
    dv = q[dim * n:].reshape(n, dim, k).copy()

    def jac(xx, vec):  # J vec = -H vec / m, with the force's own (cached) pair list
        nb = force.neighbours(xx)
        return -(pair_hessian(xx, box, kernel, m, D, (nb.i, nb.j)) @ vec.reshape(dim * n, -1)
                 ).reshape(vec.shape) / m

    logs, sums = [], []
    j_dx = jac(state.x, dx)
    for step in range(1, steps + 1):
        dv_half = dv + (0.5 * dt) * j_dx
        dx = dx + dt * dv_half
        state = verlet_step(state, dt, force)
        j_dx = jac(state.x, dx)
        dv = dv_half + (0.5 * dt) * j_dx
        if step % qr_every == 0:
            mat = np.concatenate([dx.reshape(dim * n, k), dv.reshape(dim * n, k)])
            q, rr = np.linalg.qr(mat)
            diag = np.diag(rr)
            sign = np.sign(diag)
            q *= sign
            ln_r = np.log(np.abs(diag))
            logs.append(ln_r)
            sums.append(float(np.sum(ln_r)))
            if on_qr is not None:
                on_qr(state, ln_r)
            dx = q[: dim * n].reshape(n, dim, k).copy()
            dv = q[dim * n:].reshape(n, dim, k).copy()
            j_dx = jac(state.x, dx)
    logs = np.array(logs)
    interval = qr_every * dt
    return {"exponents": logs.sum(axis=0) / (len(logs) * interval), "local": logs / interval,
            "sum_per_qr": float(np.max(np.abs(sums))) if k == size else float("nan"),
            "x": state.x, "v": state.v, "time": steps * dt}
