"""The sources behind a joint-rate estimate and their network SNRs, as a quadratic form in
the inclination: what every jet and instrument of one network, population, cosmology and
key share (`gw_selection`), and the redshift proposal tilted towards z = 0 they are drawn
from (`Z_TILT`).
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren._checks import require_x64
from jaxsiren.cosmology import Cosmology
from jaxsiren.gw.duty_cycle import cycled, on_states, state_probabilities
from jaxsiren.gw.network import Network, polarisation_snr2
from jaxsiren.gw.waveform import SourceParams
from jaxsiren.sirens.population import (
    Population,
    RedshiftTable,
    draw_sources,
    redshift_table,
    table_from_density,
)
from jaxsiren.sirens.priors import FlatPrior


def snr_quadratic(params, net: Network, **kw):
    """(A, B) of each source with rho^2(v) = A (1+v^2)^2 + B v^2 (`polarisation_snr2`).

    Exact: the strain is A f^(-7/6) [(1+v^2) F+ + 2 i v Fx] with real patterns, so
    |h|^2 has no term odd in v (tests check other v against direct SNRs). One pass over
    the sources, the cost of a joint-rate estimate's selection.
    """
    plus, cross = polarisation_snr2(params, net, **kw)
    return np.asarray(plus), 4.0 * np.asarray(cross)


def observing_masks(net: Network) -> tuple[np.ndarray, np.ndarray]:
    """(S, n_det) 0/1 masks of the on/off states with a detector on and their probabilities
    (S,): `on_states` less the state with none on (nothing detected, left out as in the
    forecast). Without duty cycles: one state, all on."""
    masks = on_states(net)
    seen = masks.sum(-1) > 0
    return masks[seen], np.asarray(state_probabilities(net))[seen]


def observing_states(net: Network, quad) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """(A, B) of each source in each on/off state with a detector on, (S, n) each, and the
    states' probabilities (S,), from per-detector `quad` ((n, n_det) each; `snr_quadratic`
    with ``per_detector=True``). Without duty cycles: the network's (A, B), S = 1."""
    if not cycled(net):
        return tuple(np.asarray(x)[None] for x in quad), np.ones(1)
    masks, prob = observing_masks(net)
    return tuple(masks @ np.asarray(x).T for x in quad), prob


def snr_at(quad, v):
    """Network SNR at inclination v = cos(iota) from `snr_quadratic`'s (A, B)."""
    a, b = (jnp.asarray(x)[..., None] for x in quad)
    return jnp.sqrt(jnp.maximum(a * (1.0 + v**2) ** 2 + b * v**2, 0.0))


Z_TILT = 0.1
"""Sources are drawn from q(z) ~ p(z)/(z + Z_TILT) and weighted by p/q: nearby events are
rare but each carries much more H0 information than one at z ~ 1 (its fractional error
is the v prior's floor, and H0 alone sets d_L there), so without the tilt the information
per event converges slowly (ET+CE, power-law jet, GBM, 4,096 sources, seeds 1-3: 6.3-12.4
events for 1% on H0 without the tilt, 5.4-7.9 with it)."""


def tilted_table(table: RedshiftTable) -> tuple[RedshiftTable, float]:
    """The redshift table of q(z) = p(z)/(z + Z_TILT)/norm and norm."""
    proposal, norm = table_from_density(table.z, table.pdf / (table.z + Z_TILT))
    return proposal, float(norm)


@dataclasses.dataclass(frozen=True, eq=False)
class GWSelection:
    """The sources behind a joint-rate estimate and their SNR quadratic forms: what every
    jet and instrument of one network, population, cosmology and key share (`gw_selection`).

    The pass over every source's strain is the dearest part of `joint_rates`; computing it
    once per network instead of once per (jet, instrument) is what this is for.
    """

    key_data: np.ndarray
    """`jax.random.key_data` of the key it was drawn with (checked by `joint_rates`)."""
    network: Network
    cosmo: Cosmology
    population: Population
    params: SourceParams
    """The sources (numpy fields; v is not used: the inclination is integrated)."""
    z: np.ndarray
    weight: np.ndarray
    """Importance weight p(z)/q(z) of each source (`Z_TILT`)."""
    quad: tuple[np.ndarray, np.ndarray]
    """`snr_quadratic` (A, B) of each source on `network`, (n,) each; with duty cycles per
    detector, (n, n_det) each (`observing_states`)."""

    @property
    def n_sources(self) -> int:
        return int(self.z.shape[0])


def gw_selection(key, *, network: Network, cosmo: Cosmology, population: Population, n_sources: int):
    """The `GWSelection` `joint_rates` with the same arguments would draw and evaluate."""
    require_x64("jaxsiren.gw_selection")
    if not n_sources >= 100:
        raise ValueError(f"n_sources must be >= 100, got {n_sources}")
    key_src, _ = jax.random.split(key)
    proposal, tilt_norm = tilted_table(redshift_table(cosmo, population))
    src = draw_sources(key_src, jnp.arange(n_sources), proposal, population, FlatPrior(), cosmo)
    params = jax.tree.map(np.asarray, src.params)
    z = np.asarray(src.z)
    return GWSelection(
        key_data=np.asarray(jax.random.key_data(key)),
        network=network,
        cosmo=cosmo,
        population=population,
        params=params,
        z=z,
        weight=tilt_norm * (z + Z_TILT),  # p(z)/q(z), exact: q = p/(z + Z_TILT)/norm
        quad=snr_quadratic(params, network, per_detector=bool(cycled(network))),
    )


def _check_selection(sel: GWSelection, key, network, cosmo, population, n_sources):
    """Raise ValueError unless `sel` is what `gw_selection` gives for these arguments."""
    same = (
        np.array_equal(sel.key_data, np.asarray(jax.random.key_data(key)))
        and sel.n_sources == n_sources
        and all(_same_tree(a, b) for a, b in ((sel.network, network), (sel.cosmo, cosmo),
                                               (sel.population, population)))
    )  # fmt: skip
    if not same:
        raise ValueError(
            "selection was made for another key, network, cosmology, population or n_sources; "
            "make it with gw_selection(...) and the same arguments"
        )


def _same_tree(a, b) -> bool:
    la, ta = jax.tree.flatten(a)
    lb, tb = jax.tree.flatten(b)
    return ta == tb and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb, strict=True))


__all__ = [
    "Z_TILT",
    "GWSelection",
    "gw_selection",
    "observing_masks",
    "observing_states",
    "snr_at",
    "snr_quadratic",
    "tilted_table",
]
