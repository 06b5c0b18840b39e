"""A likelihood-level check of the Fisher forecast: one event's full posterior, every
parameter free, sampled with NUTS, against its Fisher and exact (d_L, v) errors.

The likelihood is the zero-noise one of `jaxsiren.gw.likelihood` (relative binning,
checked against a dense sum), the same waveform, network, noise curves and Earth rotation
as the Fisher matrix. The sampler works in coordinates whitened by the event's Fisher
matrix (plus the priors' curvature where the Fisher matrix is singular), so the step size
is ~1 wherever the posterior is near Gaussian and NUTS follows the banana where it is not.

Priors (our assumptions, each a user's choice in a real analysis): flat in t_c, phi, M_c
and eta (on (0, 1/4]); isotropic sky (sin theta); the analysis prior on the inclination
(`Prior.log_density_iota`, sampled in iota, so isotropy's sin(iota) is no singularity);
the d_L prior of `DistancePrior`; psi within pi/4 and phi_c within pi/2 of the truth
(sampled through a tanh map onto those windows, so NUTS meets no wall there). The last
removes the exact symmetry (psi, phi_c) -> (psi + pi/2, phi_c + pi/2) of the strain,
a second mode with the same d_L, and cuts the psi-phi_c ridge of face-on sources, which d_L
does not see.

Compared: the posterior standard deviation of d_L from NUTS; `distance_error` of the
Fisher block marginalised over the seven other parameters ("posterior", the paper's
method), and of the same block by the exact (d_L, v) posterior ("exact").
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren._checks import require_x64
from jaxsiren.analysis.inference import _blackjax, nuts_chains
from jaxsiren.gw.fisher import ALL_PARAMETERS, fisher_matrix, marginal_fisher, parameter_values
from jaxsiren.gw.likelihood import N_BINS, heterodyne, log_likelihood
from jaxsiren.gw.network import Network, snr
from jaxsiren.gw.waveform import SourceParams
from jaxsiren.sirens.distance_errors import distance_error
from jaxsiren.sirens.exact_posterior import DistancePrior
from jaxsiren.sirens.priors import FlatPrior, Prior

SAMPLED = ("tc", "phic", "mc", "eta", "theta", "phi", "psi", "iota", "dl")
"""The sampled parameters: `ALL_PARAMETERS` with v as iota."""
PSI_HALF_WIDTH, PHIC_HALF_WIDTH = np.pi / 4, np.pi / 2


class FisherCheck(eqx.Module):
    """One event's d_L errors [Mpc] three ways, and the sampler's diagnostics."""

    snr: float
    v: float
    dl: float
    sigma_nuts: float
    """Posterior standard deviation of d_L from NUTS (every parameter free)."""
    bias_nuts: float
    """Posterior mean of d_L minus the truth."""
    sigma_fisher: float
    """`distance_error` ("posterior") of the Fisher block marginalised over the others."""
    sigma_exact: float
    """The exact (d_L, v) posterior of that block (`method="exact"`)."""
    bias_exact: float
    """Its mean minus the truth."""
    rhat: float
    """Gelman-Rubin R-hat of d_L over the chains."""
    n_divergent: int


def _log_posterior(z, ev0, net, het, x0, back, prior, dprior, v0):
    x = x0 + back @ z
    # psi and phi_c map onto their windows smoothly: x0 + w tanh((x - x0) / w), slope 1 at
    # the truth (so the whitening holds there) and no wall for NUTS to diverge on; the
    # Jacobian's log(1 - tanh^2) keeps the prior flat on each window.
    t_psi, t_phic = (jnp.tanh((x[i] - x0[i]) / w) for i, w in ((6, PSI_HALF_WIDTH), (1, PHIC_HALF_WIDTH)))
    x = x.at[6].set(x0[6] + PSI_HALF_WIDTH * t_psi).at[1].set(x0[1] + PHIC_HALF_WIDTH * t_phic)
    log_jac = jnp.log1p(-(t_psi**2)) + jnp.log1p(-(t_phic**2))
    tc, phic, mc, eta, theta, phi, psi, iota, dl = (x[i] for i in range(9))
    inside = (
        (mc > 0) & (eta > 0) & (eta <= 0.25) & (theta > 0) & (theta < jnp.pi) & (iota > 0) & (iota < jnp.pi)
        & (dl > 0) & (jnp.abs(t_psi) < 1) & (jnp.abs(t_phic) < 1)
    )  # fmt: skip
    # Outside the box every term is evaluated at the truth (finite), then replaced by -inf.
    xs = jnp.where(inside, x, x0)
    log_l = log_likelihood(xs, ev0, net, het, SAMPLED)
    log_p = jnp.log(jnp.sin(xs[4])) + prior.log_density_iota(xs[7], v0) + dprior.log_prob(xs[8])
    return jnp.where(inside, log_l + log_p + log_jac, -jnp.inf)


def _whitening(ev0, full):
    """(x0, B): the truth in `SAMPLED` and B with x = x0 + B z whitening the Fisher matrix
    `full` (over `ALL_PARAMETERS`; carried to iota by dv/diota = -sin(iota), the position
    of v in both orders) plus the priors' curvature (psi, phi_c: their window's width;
    iota: 0.3 rad)."""
    x0 = parameter_values(ev0, SAMPLED)
    jac = np.ones(len(SAMPLED))
    jac[SAMPLED.index("iota")] = -np.sin(float(x0[SAMPLED.index("iota")]))
    fim = np.asarray(full) * np.outer(jac, jac)
    reg = np.diag(1e-10 * np.diag(fim))
    for name, width in (("psi", PSI_HALF_WIDTH), ("phic", PHIC_HALF_WIDTH), ("iota", 0.3)):
        i = SAMPLED.index(name)
        reg[i, i] += 1.0 / width**2
    chol = np.linalg.cholesky(fim + reg)
    return x0, jnp.asarray(np.linalg.inv(chol).T)


def check_event(
    key,
    ev0: SourceParams,
    net: Network,
    prior: Prior | None = None,
    distance_prior: DistancePrior | None = None,
    *,
    n_chains: int = 2,
    n_warmup: int = 400,
    n_samples: int = 600,
    n_bins: int = N_BINS,
) -> FisherCheck:
    """NUTS on one event's full zero-noise posterior (module docstring) against its
    Fisher and exact d_L errors. `ev0` holds scalar fields (the truth)."""
    require_x64("jaxsiren.check_event")
    prior = FlatPrior() if prior is None else prior
    dprior = DistancePrior.flat() if distance_prior is None else distance_prior
    het = _heterodyne(ev0, net, int(n_bins))
    full = fisher_matrix(ev0, net, ALL_PARAMETERS)
    x0, back = _whitening(ev0, full)
    data = (ev0, net, het, x0, back, prior, dprior, jnp.asarray(ev0.v, dtype=float))
    samples, divergent = _sample(key, data, int(n_chains), int(n_warmup), int(n_samples))
    dl = x0[8] + samples @ back[8]
    rhat = float(_blackjax().rhat(dl, chain_axis=0, sample_axis=1))
    block = marginal_fisher(full, ALL_PARAMETERS, ("dl", "v")).fim
    fisher = distance_error(block, ev0.dl, ev0.v, prior)
    exact = distance_error(block, ev0.dl, ev0.v, prior, "exact", distance_prior=dprior)
    return FisherCheck(
        snr=float(snr(ev0, net)),
        v=float(ev0.v),
        dl=float(ev0.dl),
        sigma_nuts=float(jnp.std(dl)),
        bias_nuts=float(jnp.mean(dl) - ev0.dl),
        sigma_fisher=float(fisher.sigma),
        sigma_exact=float(exact.sigma),
        bias_exact=float(exact.bias),
        rhat=rhat,
        n_divergent=int(np.sum(np.asarray(divergent))),
    )


_heterodyne = jax.jit(heterodyne, static_argnums=(2,))


@functools.partial(jax.jit, static_argnums=(2, 3, 4))
def _sample(key, data, n_chains: int, n_warmup: int, n_samples: int):
    """NUTS chains (diagonal mass matrix) from near z = 0, one after another: one program
    per network and prior kind, the event's data its input."""
    keys = jax.vmap(lambda k: jax.random.split(k, 3))(jax.random.split(key, n_chains))
    starts = 0.1 * jax.vmap(lambda k: jax.random.normal(k, (len(SAMPLED),)))(keys[:, 0])
    return nuts_chains(
        lambda z: _log_posterior(z, *data), keys[:, 1], keys[:, 2], starts, n_warmup, n_samples,
        dense_mass=False, vectorized=False,
    )  # fmt: skip


__all__ = ["SAMPLED", "FisherCheck", "check_event"]
