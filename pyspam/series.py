"""Analysis layer, the per-frame series: their names and the steps every analysis shares.

Light on purpose (numpy only): the pipeline's own process names the series and concludes them
without importing MDAnalysis, whose import it pays in the analysis process instead
(:mod:`pyspam.analysis_worker`). :mod:`pyspam.analysis` re-exports every name here.
"""

from __future__ import annotations

import numpy as np

#: per-frame quantities written as the ``series`` group of results.h5 (an interface: keep names)
SERIES = ("step", "time", "t_over_tau", "S_lab", "S_lag", "S_grid", "S_gibbs", "E_total",
          "E_internal", "K_lab", "K_comoving", "pairs_per_particle", "energy_error")

#: series computed frame by frame (the rest, t_over_tau and energy_error, follow from them)
PER_FRAME = tuple(k for k in SERIES if k not in ("t_over_tau", "energy_error"))


def entropies_defined(eos, dim: int = 2) -> bool:
    """Whether the entropies S = mean ln[(e + comoving kinetic energy per mass) / rho] (and the
    grid and Gibbs forms) are those of the fluid: only if ``eos`` is the monatomic ideal gas's
    isentrope in ``dim`` dimensions, gamma = 1 + 2/dim (the paper's gas in 2D). For another
    barotropic gas the particles carry no thermodynamic temperature of that form; the analysis
    then reports the energies only (internal, comoving, lab; the heat is the fall of the internal
    energy)."""
    return eos.ideal_gas_dim == dim


def conclude_series(r, tau: float | None) -> None:
    """Finish per-frame results ``r`` (a mapping holding :data:`PER_FRAME`) in place: integer
    steps, ``t_over_tau`` (NaN without ``tau``) and the energy error against the first frame."""
    r["step"] = r["step"].astype(np.int64)
    r["t_over_tau"] = r["time"] / tau if tau else np.full(len(r["time"]), np.nan)
    r["energy_error"] = (r["E_total"] - r["E_total"][0]) / r["E_total"][0]
