"""`jaxsiren validate-fisher CATALOG`: a catalog's Fisher errors checked event by event
against NUTS on the full likelihood (`jaxsiren.analysis.fisher_check`).

Events are taken at evenly spaced ranks in SNR, so the check spans the catalog's loudness;
each is sampled with the catalog's analysis prior on the inclination and a d_L prior
uniform in comoving volume of its cosmology (our assumption, as for method "exact").
"""

import jax
import numpy as np

from jaxsiren.analysis.fisher_check import FisherCheck, check_event
from jaxsiren.sirens.catalog import Catalog
from jaxsiren.sirens.exact_posterior import DistancePrior
from jaxsiren.study.assemble import cosmology_of, network_of, priors_of
from jaxsiren.study.config import Configuration


def pick_events(cat: Catalog, n: int) -> np.ndarray:
    """Indices of `n` events at evenly spaced SNR ranks, quietest and loudest included."""
    if not 1 <= n <= len(cat.snr):
        raise ValueError(f"events must be in [1, {len(cat.snr)}] (the catalog's size), got {n}")
    order = np.argsort(cat.snr)
    return order[np.unique(np.round(np.linspace(0, len(order) - 1, n)).astype(int))]


def validate_catalog(
    cat: Catalog, cfg: Configuration, n_events: int = 20, seed: int = 0, progress=None, **nuts
) -> list[FisherCheck]:
    """`check_event` for `n_events` events of `cat` (`pick_events`); `nuts` passes
    n_chains, n_warmup, n_samples. `progress(i, n)` after each event."""
    prior = priors_of(cfg)[0]
    net, dprior = network_of(cfg), DistancePrior.comoving(cosmology_of(cfg))
    idx = pick_events(cat, n_events)
    out = []
    for i, j in enumerate(idx):
        ev = jax.tree.map(lambda x, j=j: np.asarray(x)[j], cat.params)
        out.append(
            check_event(jax.random.fold_in(jax.random.key(seed), int(j)), ev, net, prior, dprior, **nuts)
        )
        if progress is not None:
            progress(i + 1, len(idx))
    return out


def render(rows: list[FisherCheck]) -> list[str]:
    """A markdown table: SNR, inclination, the three d_L errors and the sampler's R-hat."""
    lines = [
        "| SNR | iota [deg] | d_L [Mpc] | Fisher sigma | exact sigma | NUTS sigma | NUTS / Fisher "
        "| NUTS / exact | R-hat | divergent |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in rows:
        iota = np.degrees(np.arccos(np.clip(c.v, -1.0, 1.0)))
        lines.append(
            f"| {c.snr:.1f} | {iota:.1f} | {c.dl:.0f} | {c.sigma_fisher:.4g} | {c.sigma_exact:.4g} | "
            f"{c.sigma_nuts:.4g} | {c.sigma_nuts / c.sigma_fisher:.3f} | "
            f"{c.sigma_nuts / c.sigma_exact:.3f} | {c.rhat:.3f} | {c.n_divergent} |"
        )
    return lines


def as_dict(c: FisherCheck) -> dict:
    return {k: (int(v) if k == "n_divergent" else float(v)) for k, v in vars(c).items()}


__all__ = ["as_dict", "pick_events", "render", "validate_catalog"]
