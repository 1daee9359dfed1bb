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

from dataclasses import dataclass

import numpy as np

from .eos import IsomorphicIdealGas
from .errors import ParameterError
from .neighbours import columns, neighbour_pairs, pair_components, positions_in
from .numpy_engine import State, init_state, verlet_step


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
    # only the pairs in range: a Verlet list's skin pairs (K = 0) would change the order in which
    # the sparse matrix sums its duplicates, and so the last bits, with the list's age
    keep = r2 < kernel.radius ** 2
    i, j, r2 = i[keep], j[keep], r2[keep]
    comps = [c[keep] for c in comps]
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


@dataclass(frozen=True, eq=False)
class Tangent:
    """A trajectory's :class:`~pyspam.numpy_engine.State` with k tangent vectors: ``dx`` and
    ``dv`` of shape (N, d, k), and ``j_dx`` = J(x) dx cached (None: not yet computed)."""

    state: State
    dx: np.ndarray
    dv: np.ndarray
    j_dx: np.ndarray | None = None

    @property
    def step(self) -> int:
        return self.state.step


class TangentMap:
    """J(x) vec = -H(x) vec / m (:func:`pair_hessian`) on the force's own neighbour list (the
    Verlet list :class:`~pyspam.spam.SpamForce` keeps), for ``vec`` of shape (N, d, k)."""

    def __init__(self, force, box, kernel, m: float = 1.0, D: float = 1.0):
        self.force, self.box, self.kernel, self.m, self.D = force, box, kernel, m, D

    def __call__(self, x, vec) -> np.ndarray:
        n, dim = x.shape
        nb = self.force.neighbours(x)
        hess = pair_hessian(x, self.box, self.kernel, self.m, self.D, (nb.i, nb.j))
        return -(hess @ vec.reshape(dim * n, -1)).reshape(vec.shape) / self.m


def verlet_tangent_step(tan: Tangent, dt: float, force, jac: TangentMap) -> Tangent:
    """One velocity-Verlet step of the trajectory (:func:`pyspam.numpy_engine.verlet_step`) and its
    exact linearisation (module notes): dv' = dv + (dt/2) J(x) dx, dx_new = dx + dt dv',
    dv_new = dv' + (dt/2) J(x_new) dx_new."""
    j_dx = jac(tan.state.x, tan.dx) if tan.j_dx is None else tan.j_dx
    dv_half = tan.dv + (0.5 * dt) * j_dx
    dx = tan.dx + dt * dv_half
    state = verlet_step(tan.state, dt, force)
    j_new = jac(state.x, dx)
    return Tangent(state, dx, dv_half + (0.5 * dt) * j_new, j_new)


def rk4_tangent_step(tan: Tangent, dt: float, force, jac: TangentMap) -> Tangent:
    """One classical RK4 step of the trajectory and of the variational equations
    d(dx)/dt = dv, d(dv)/dt = J(x) dx, integrated together (the stages of dx use the trajectory's
    stage positions). The second implementation of the tangent flow, for the dt check: it tends
    to the same flow as :func:`verlet_tangent_step` as dt -> 0, at fourth order instead of second.
    The trajectory is :func:`pyspam.numpy_engine.rk4_step`'s, operation for operation."""
    st = tan.state
    x, v = st.x, st.v
    dx, dv = tan.dx, tan.dv
    a1 = force(x) if st.a is None else st.a
    j1 = jac(x, dx) if tan.j_dx is None else tan.j_dx
    half = 0.5 * dt
    v2, dv2 = v + half * a1, dv + half * j1
    x2, dx2 = x + half * v, dx + half * dv
    a2, j2 = force(x2), jac(x2, dx2)
    v3, dv3 = v + half * a2, dv + half * j2
    x3, dx3 = x + half * v2, dx + half * dv2
    a3, j3 = force(x3), jac(x3, dx3)
    v4, dv4 = v + dt * a3, dv + dt * j3
    x4, dx4 = x + dt * v3, dx + dt * dv3
    a4, j4 = force(x4), jac(x4, dx4)
    sixth = dt / 6.0
    x_new = x + sixth * (v + 2.0 * (v2 + v3) + v4)
    v_new = v + sixth * (a1 + 2.0 * (a2 + a3) + a4)
    dx_new = dx + sixth * (dv + 2.0 * (dv2 + dv3) + dv4)
    dv_new = dv + sixth * (j1 + 2.0 * (j2 + j3) + j4)
    state = State(x=x_new, v=v_new, t=st.t + dt, a=force(x_new), step=st.step + 1)
    return Tangent(state, dx_new, dv_new, None)


TANGENT_STEPS = {"verlet": verlet_tangent_step, "rk4": rk4_tangent_step}


def random_basis(n: int, dim: int, k: int, seed: int):
    """k orthonormal random tangent vectors in the 2dN-dimensional phase space (from ``seed``), as
    ``(dx, dv)`` of shape (N, d, k) each. Vector i is drawn before vector i + 1 and
    orthonormalised against the earlier ones only, so the first j vectors of a basis of k > j are
    those of a basis of j: a partial spectrum is the beginning of the full one."""
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((k, 2 * dim * n)).T)
    return (q[: dim * n].reshape(n, dim, k).copy(), q[dim * n:].reshape(n, dim, k).copy())


def orthonormalise(tan: Tangent, jac: TangentMap) -> tuple[Tangent, np.ndarray]:
    """Gram-Schmidt by QR with R_ii > 0 (Benettin; Shimada and Nagashima): the new orthonormal
    vectors (J dx recomputed for them) and ln R_ii, the growth of each vector's share of the
    volume since the last QR step."""
    n, dim, k = tan.dx.shape
    mat = np.concatenate([tan.dx.reshape(dim * n, k), tan.dv.reshape(dim * n, k)])
    q, rr = np.linalg.qr(mat)
    diag = np.diag(rr)
    q *= np.sign(diag)
    dx = q[: dim * n].reshape(n, dim, k).copy()
    dv = q[dim * n:].reshape(n, dim, k).copy()
    return Tangent(tan.state, dx, dv, jac(tan.state.x, dx)), np.log(np.abs(diag))


def spectrum(x, v, box, kernel, *, dt: float, steps: int, n_vectors: int | None = None,
             qr_every: int = 1, m: float = 1.0, D: float = 1.0, seed: int = 0, skin: float = 1.0,
             on_qr=None, integrator: str = "verlet", blas_threads: int = 1):
    """The Lyapunov spectrum of velocity Verlet (or RK4) for the Lucy pair potential from ``(x, v)``.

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
    seed : int
        Seed of the initial orthonormal tangent basis (:func:`random_basis`).
    on_qr : callable, optional
        ``on_qr(state, ln_r)`` after every QR step (the numpy engine's State and that step's
        ln R_ii): what a study records along the way (its entropies, the local exponents).
    integrator : {"verlet", "rk4"}
        :func:`verlet_tangent_step` or :func:`rk4_tangent_step`.
    blas_threads : int
        BLAS threads for the QR steps and products (threadpoolctl; one is faster at these sizes,
        and OpenBLAS's spinning threads are far slower when the other core is busy).

    Returns
    -------
    dict
        ``exponents`` (n_vectors,), time averages in the order of the vectors (the first
        converges to the largest, Benettin); ``local`` (n_qr, n_vectors) the
        local exponents ln R_ii / (qr_every dt) of every QR step; ``sum_per_qr`` the largest
        |sum ln R_ii| of a QR step over all 2dN vectors (round-off, if n_vectors is 2dN);
        ``x``, ``v`` the final state.

    Examples
    --------
    >>> from pyspam.kernels import Lucy
    >>> from pyspam.scenes import FreeExpansion
    >>> st = FreeExpansion(side=8, h=3.0).initial_state()
    >>> res = spectrum(st.x - st.box_lo, st.v, st.box, Lucy(3.0), dt=0.05, steps=20,
    ...                qr_every=5)
    >>> res["exponents"].shape, res["sum_per_qr"] < 1e-12
    ((256,), True)
    """
    from threadpoolctl import threadpool_limits

    from .numpy_engine import Periodic, drive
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
    if integrator not in TANGENT_STEPS:
        raise ParameterError("integrator", "verlet or rk4", integrator)
    force = SpamForce(box, kernel, IsomorphicIdealGas(D=D, m=m), m=m, skin=skin)
    jac = TangentMap(force, box, kernel, m, D)
    dx, dv = random_basis(n, dim, k, seed)
    tan = Tangent(init_state(x, v, force), dx, dv)
    logs = []

    def qr(t: Tangent) -> Tangent:
        t, ln_r = orthonormalise(t, jac)
        logs.append(ln_r)
        if on_qr is not None:
            on_qr(t.state, ln_r)
        return t

    step = TANGENT_STEPS[integrator]
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        tan = drive(tan, lambda t: step(t, dt, force, jac), steps, [(Periodic(qr_every), qr)])
    logs = np.array(logs)
    interval = qr_every * dt
    sums = logs.sum(axis=1)
    return {"exponents": logs.sum(axis=0) / (len(logs) * interval), "local": logs / interval,
            "sum_per_qr": float(np.max(np.abs(sums))) if k == size else float("nan"),
            "x": tan.state.x, "v": tan.state.v, "time": steps * dt}
