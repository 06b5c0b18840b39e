r"""Detector duty cycles: which detectors observe an event, and the expectation over them.

A detector with a duty cycle $p_I$ (`Detector.duty_cycle`; None: always on, the paper's
assumption) observes each event independently of the others with probability $p_I$. For
a network whose cycled detectors are $I_1 \dots I_k$, the $2^k$ on/off states $s$ have
probabilities $P_s = \prod_I p_I^{m_{sI}} (1 - p_I)^{1 - m_{sI}}$ (smooth in every $p_I$,
summing to 1), and any per-event quantity built from the observing detectors (SNR^2 and
Fisher matrices are sums over detectors: $F_s = \sum_I m_{sI} F_I$) has the exact
expectation $\sum_s P_s\, g(F_s)$: what the forecast and the joint rates use. A catalog
instead draws each event's state from its seed (`draw_on`).

ET's three interferometers each get their own duty cycle, uncorrelated, as GWFAST does
(Iacovelli et al. 2022, ApJS 263, 2: "each detector independently in the case of a
triangular detector") and the ET design study (Branchesi et al. 2023, JCAP 07, 068) with
0.85 per detector. Our assumption, labelled as such: their down times share a site
(seismic storms, site-wide maintenance), so independence is optimistic for the chance
that all three are off (0.34% at 0.85 each); a correlated model is not built.
"""

import dataclasses
import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxsiren._chunks import in_blocks
from jaxsiren.gw.network import Network

ALL_ON = -1
"""`detectors_on` bit mask of an event every detector observed (every bit set)."""


def cycled(net: Network) -> tuple[int, ...]:
    """Positions of the network's detectors that have a duty cycle (a static property)."""
    return tuple(k for k, d in enumerate(net.detectors) if d.duty_cycle is not None)


def with_duty_cycle(net: Network, duty_cycle: float | None) -> Network:
    """`net` with every detector's duty cycle set to `duty_cycle` (None: always on)."""
    dets = tuple(dataclasses.replace(d, duty_cycle=duty_cycle) for d in net.detectors)
    return eqx.tree_at(lambda n: n.detectors, net, dets)


def on_states(net: Network) -> np.ndarray:
    """(S, n_det) 0/1 masks of every on/off state of the cycled detectors (S = 2^k; the
    always-on detectors are 1 in all of them); S = 1, all ones, without a duty cycle."""
    k = cycled(net)
    masks = np.ones((2 ** len(k), net.n_det))
    for s, bits in enumerate(itertools.product((1.0, 0.0), repeat=len(k))):
        masks[s, list(k)] = bits
    return masks


def state_probabilities(net: Network) -> Float[Array, " S"]:
    """Probability of each state of `on_states`, smooth in the duty cycles (sum: 1)."""
    masks = on_states(net)
    prob = jnp.ones(masks.shape[0])
    for k in cycled(net):
        p = jnp.asarray(net.detectors[k].duty_cycle, dtype=float)
        prob = prob * jnp.where(masks[:, k] > 0, p, 1.0 - p)
    return prob


def draw_on(key, index: np.ndarray, net: Network) -> np.ndarray:
    """(n, n_det) booleans: which detectors observe the events numbered `index`.

    Event i's states come from ``fold_in(key, i)`` alone, so a catalog is the same for any
    batch size; a detector without a duty cycle is always on."""
    duty = np.array([1.0 if d.duty_cycle is None else float(d.duty_cycle) for d in net.detectors])
    template = jnp.zeros(net.n_det)
    u = in_blocks(lambda b: _uniform_block(key, b, template), np.asarray(index), DRAW_BLOCK)
    return u < duty


DRAW_BLOCK = 1024
"""Events per call of the program that draws the states: any batch runs one program."""


@jax.jit
def _uniform_block(key, index, template):
    return jax.vmap(lambda i: jax.random.uniform(jax.random.fold_in(key, i), template.shape))(index)


def on_bits(on: np.ndarray) -> np.ndarray:
    """Bit masks (int64) of (n, n_det) booleans: bit I set where detector I observed."""
    on = np.asarray(on, dtype=bool)
    bits = (on * (1 << np.arange(on.shape[-1]))).sum(-1).astype(np.int64)
    return np.where(on.all(-1), ALL_ON, bits)


def bits_on(bits: np.ndarray, n_det: int) -> np.ndarray:
    """The (n, n_det) booleans of `on_bits`' masks (ALL_ON: every detector)."""
    return (np.asarray(bits, dtype=np.int64)[:, None] >> np.arange(n_det)) & 1 == 1


__all__ = [
    "ALL_ON",
    "bits_on",
    "cycled",
    "draw_on",
    "on_bits",
    "on_states",
    "state_probabilities",
    "with_duty_cycle",
]
