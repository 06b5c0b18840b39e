r"""The BNS source population: star-formation rates, delayed merger rate, P(z), sampling.

Merger rate (paper Sec. 2.4, following Belgacem et al. 2019): the source-frame rate is the
star-formation rate convolved with the delay distribution $P_d(t_d) \propto 1/t_d$ on
$[t_{min}, t_H]$ ($t_{min}$ = 20 Myr, $t_H = 1/H_0$), delays counted in cosmic time:
$R_m(z) = \int SFR[z_f(t(z) - t_d)] P_d(t_d) dt_d$, formation after the Big Bang only.
In $u = \ln t_d$ the integrand is smooth: $R_m = \int SFR\, du / \ln(t_H/t_{min})$.
Observed-frame redshift density: $R_z = R_m/(1+z)\, dV/dz$, normalised on (0, z_max).
SFRs are in Msun/yr/Mpc^3 (their normalisation cancels in P(z)); times in Gyr.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range, is_concrete
from jaxsiren._chunks import as_input, as_traced, in_blocks
from jaxsiren._compile import jit, jit_when_concrete
from jaxsiren._quadrature import gauss_legendre
from jaxsiren.constants import SIDEREAL_DAY_S
from jaxsiren.cosmology import (
    Cosmology,
    cosmic_time,
    differential_comoving_volume,
    hubble_time,
    luminosity_distance,
)
from jaxsiren.gw.waveform import SourceParams
from jaxsiren.sirens.priors import Prior


class SFR(eqx.Module):
    """A cosmic star-formation-rate model, SFR(z).

    The models' ``__call__`` is `jaxsiren._compile.jit_when_concrete`: evaluated on
    values (a plot of the SFR) it is one compiled program, not one per array operation.
    """

    def __call__(self, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
        raise NotImplementedError


def _springel_hernquist(z, nu, z_m, a, b):
    # nu a e^{b(z-zm)}/(a - b + b e^{a(z-zm)}) written without overflow at large z.
    x = jnp.asarray(z) - z_m
    return nu * a / ((a - b) * jnp.exp(-b * x) + b * jnp.exp((a - b) * x))


class FiducialSFR(SFR):
    r"""$SFR = \nu\, a e^{b(z-z_m)}/[a - b + b e^{a(z-z_m)}]$ (Springel & Hernquist 2003 form).

    Parameters of Vangioni et al. 2015 (normal mode): nu = 0.178, z_m = 2, a = 2.37,
    b = 1.8 (paper Eq. SFR, "Fiducial"). With ``pop3=True`` the massive-mode (PopIII)
    component nu = 0.002, z_m = 11.87, a = 13.8, b = 13.36 is added; those values are
    quoted from memory of Vangioni 2015 Table 1 (unverified, physics_facts.md 2.1) and
    change P(z) by less than 1% above z = 5.
    """

    nu: float = 0.178
    z_m: float = 2.0
    a: float = 2.37
    b: float = 1.8
    pop3: bool = eqx.field(static=True, default=False)

    @jit_when_concrete
    def __call__(self, z):
        sfr = _springel_hernquist(z, self.nu, self.z_m, self.a, self.b)
        if self.pop3:
            sfr = sfr + _springel_hernquist(z, 0.002, 11.87, 13.8, 13.36)
        return sfr


class KistlerSFR(SFR):
    r"""GRB-inferred SFR of Kistler et al. 2013 (paper Sec. 5.2), up to normalisation:
    $[(1+z)^{a\zeta} + ((1+z)/B)^{b\zeta} + ((1+z)/C)^{c\zeta}]^{1/\zeta}$."""

    a: float = 3.4
    b: float = -0.3
    c: float = -2.5
    B: float = 5160.0
    C: float = 11.5
    zeta: float = -10.0

    @jit_when_concrete
    def __call__(self, z):
        lz = jnp.log1p(jnp.asarray(z))
        terms = jnp.stack(
            [
                self.a * self.zeta * lz,
                self.b * self.zeta * (lz - jnp.log(self.B)),
                self.c * self.zeta * (lz - jnp.log(self.C)),
            ]
        )
        return jnp.exp(jax.scipy.special.logsumexp(terms, axis=0) / self.zeta)


class HopkinsSFR(SFR):
    r"""UV+FIR SFR of Hopkins & Beacom 2006 as in Wang 2013 (paper Sec. 5.2): a broken power law
    $(1+z)^{3.44}$, $(1+z)^{-0.26}$, $(1+z)^{-7.8}$ with breaks at z = 0.97 and 4.48, made
    continuous at the breaks (the paper writes each piece only up to proportionality)."""

    slopes: tuple[float, float, float] = (3.44, -0.26, -7.8)
    breaks: tuple[float, float] = (0.97, 4.48)

    @jit_when_concrete
    def __call__(self, z):
        lz = jnp.log1p(jnp.asarray(z))
        l1, l2 = jnp.log1p(self.breaks[0]), jnp.log1p(self.breaks[1])  # traceable: breaks may be fitted
        s0, s1, s2 = self.slopes
        log_sfr = jnp.where(
            lz < l1,
            s0 * lz,
            jnp.where(lz < l2, s0 * l1 + s1 * (lz - l1), s0 * l1 + s1 * (l2 - l1) + s2 * (lz - l2)),
        )
        return jnp.exp(log_sfr)


SFR_MODELS = {"fiducial": FiducialSFR, "kistler": KistlerSFR, "hopkins": HopkinsSFR}

# Grids of the rate integrals. Delay integral: Gauss-Legendre in ln t_d; z(t) from a table
# in ln(1+z) up to Z_FORMATION_MAX (the SFRs are < 1e-4 of their peak beyond z = 20).
N_DELAY_NODES = 256
Z_FORMATION_MAX = 100.0
N_TIME_TABLE = 4096
T_MIN_GYR = 0.02


class Population(eqx.Module):
    """BNS population: SFR, delay distribution, masses and the redshift range."""

    sfr: SFR = FiducialSFR()
    t_min_gyr: float = T_MIN_GYR
    """Shortest delay between formation and merger [Gyr] (paper: 20 Myr)."""
    mass_mean: float = 1.33
    """Mean of the Gaussian source-frame neutron-star mass [Msun] (Ozel et al. 2012)."""
    mass_std: float = 0.09
    """Standard deviation of the neutron-star mass [Msun]."""
    z_max: float = 10.0
    """Sources are drawn on (0, z_max) (paper: 10)."""
    spin_max: float = 0.0
    """Aligned spins chi1, chi2 uniform in [-spin_max, spin_max]; 0: none drawn (the paper's).
    0.05 is the LVK low-spin prior for Galactic-like BNS (Abbott et al. 2019, PRX 9,
    011001, Sec. II)."""
    lambda_14: float = 0.0
    """Tidal deformability of a 1.4 Msun star; each star gets Lambda(m) = lambda_14 (1.4
    Msun / m)^6 of its source-frame mass m (the m^-6 scaling of De et al. 2018, PRL 121,
    091102, Eq. 7: Lambda_1 = q^6 Lambda_2 for a common equation of state). 0: none drawn.
    190 is the GW170817 median (Abbott et al. 2018, PRL 121, 161101)."""

    def __check_init__(self):
        check_range("t_min_gyr [Gyr]", self.t_min_gyr, 0.0, 1.0, lo_open=True)
        check_range("mass_mean [Msun]", self.mass_mean, 0.5, 3.0)
        check_range("mass_std [Msun]", self.mass_std, 0.0, 1.0)
        check_range("z_max", self.z_max, 0.0, 20.0, lo_open=True)
        check_range("spin_max", self.spin_max, 0.0, 1.0)
        check_range("lambda_14", self.lambda_14, 0.0, 5000.0)

    @property
    def draws_spins_or_tides(self) -> bool:
        """Whether sources carry spins or tides: a setting > 0, or a traced one (a knob)."""
        return any(not is_concrete(x) or float(x) > 0 for x in (self.spin_max, self.lambda_14))


def _time_table(cosmo: Cosmology):
    lz = jnp.linspace(0.0, np.log1p(Z_FORMATION_MAX), N_TIME_TABLE)
    return jnp.log(cosmic_time(cosmo, jnp.expm1(lz))), lz


def merger_rate(cosmo: Cosmology, pop: Population, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    """Source-frame BNS merger rate R_m(z) in SFR units (P_d normalised on [t_min, t_H])."""
    # One compiled program per SFR model and z shape (the floats are inputs).
    return _merger_rate(*as_traced((cosmo, pop)), as_input(z))


@jit
def _merger_rate(cosmo, pop, z):
    z = jnp.asarray(z, dtype=float)
    log_t_tab, lz_tab = _time_table(cosmo)
    t_z = cosmic_time(cosmo, z)
    t_h = hubble_time(cosmo)
    # Formation no earlier than the Big Bang (and the table's z_max); t(z) < t_H always.
    t_first = jnp.exp(log_t_tab[-1])
    u, w = gauss_legendre(
        jnp.log(pop.t_min_gyr), jnp.log(jnp.maximum(t_z - t_first, pop.t_min_gyr)), N_DELAY_NODES
    )
    t_form = t_z[..., None] - jnp.exp(u)
    # log t decreases along the table: flip it for jnp.interp.
    z_form = jnp.expm1(jnp.interp(jnp.log(t_form), log_t_tab[::-1], lz_tab[::-1]))
    return jnp.sum(w * pop.sfr(z_form), axis=-1) / jnp.log(t_h / pop.t_min_gyr)


def redshift_density(cosmo: Cosmology, pop: Population, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    r"""Unnormalised observed-frame density $R_z = R_m(z)/(1+z)\, dV/dz$ (paper Eq. redshift distribution)."""
    z = jnp.asarray(z, dtype=float)
    return merger_rate(cosmo, pop, z) / (1.0 + z) * differential_comoving_volume(cosmo, z)


N_Z_GRID = 4001
SOURCE_CHUNK = 256


class RedshiftTable(eqx.Module):
    """P(z) on a fine grid over (0, z_max) and its CDF, for inverse-CDF sampling."""

    z: Array
    pdf: Array
    cdf: Array


@jax.jit
def table_from_density(z, density) -> tuple[RedshiftTable, Array]:
    """The normalised table of an unnormalised density on the grid `z` (trapezoid), and
    the normalisation (the trapezoid integral of `density`)."""
    z, density = jnp.asarray(z), jnp.asarray(density)
    cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (density[1:] + density[:-1]) * jnp.diff(z))])
    return RedshiftTable(z=z, pdf=density / cum[-1], cdf=cum / cum[-1]), cum[-1]


def redshift_table(cosmo: Cosmology, pop: Population, n: int = N_Z_GRID) -> RedshiftTable:
    """Normalised P(z) on (0, z_max) (trapezoid on n points) and its cumulative distribution."""
    return _redshift_table(*as_traced((cosmo, pop)), int(n))


@jit
def _redshift_table(cosmo, pop, n):
    # One compiled program per SFR model (its floats are inputs), not ~40 eager operations.
    z = jnp.linspace(0.0, pop.z_max, n)
    return table_from_density(z, redshift_density(cosmo, pop, z))[0]


def source_frame_chirp_mass(m1, m2):
    """Chirp mass (m1 m2)^(3/5)/(m1 + m2)^(1/5) [Msun]."""
    return (m1 * m2) ** 0.6 / (m1 + m2) ** 0.2


class Sources(eqx.Module):
    """Drawn sources: their parameters and redshift, index i of the stream."""

    params: SourceParams
    z: Array
    xi: Array
    """Standard-normal deviate behind each source's v (`Prior.v_from_deviate`), kept so a
    forecast can redraw v for another prior width from the same sources."""


DRAW_BLOCK = 4096
"""Sources per call of the draw program. A concrete batch is drawn in blocks of this, the last
padded, so every batch size (a catalog's, a rate estimate's, a forecast sample's) runs one
compiled draw program (~1.2 s to compile) instead of one per size. A lone block costs ~8 ms
on a 2-core CPU, ~6 ms more than 256 sources would, far less than a second program's
compile; blocks of 256 throughout would cost 3x the time per source in dispatch."""


def draw_sources(
    key: Array, index: Array, table: RedshiftTable, pop: Population, inclination: Prior, cosmo: Cosmology
) -> Sources:
    """Sources number `index` (int array) of the stream seeded by `key`.

    Each source has its own key ``fold_in(key, i)``, so the same seed gives the same
    sources whatever the batch they are drawn in (bit for bit: concrete batches run in
    blocks of `DRAW_BLOCK`, whose program computes each source alike, in chunks of
    `SOURCE_CHUNK`).
    Redshift by inverse CDF; source-frame masses N(mass_mean, mass_std) each; isotropic
    sky; psi in (0, pi); t_c over one sidereal day; phi_c in (0, 2 pi); v from
    `inclination.sample`; spins and tides as `Population.spin_max` and `lambda_14` (only
    where set: then from a third key per source, so the other draws stay as without them).
    """
    # Two programs: everything but v (the same for every prior and population: the SFR is
    # in `table`, only the masses enter as numbers), then v from each source's own key by
    # the prior. A new prior or SFR model compiles only the small second one.
    masses = as_traced((pop.mass_mean, pop.mass_std))
    shared = (table, masses, as_traced(cosmo))
    inclination = as_traced(inclination)
    knobs = as_traced((pop.spin_max, pop.lambda_14))
    if not is_concrete(index):  # inside a caller's trace: one program over the batch
        src = _draw(key, index, shared, inclination)
        extra = _draw_spins_tides(key, index, src, knobs) if pop.draws_spins_or_tides else {}
        return dataclasses.replace(src, params=dataclasses.replace(src.params, **extra))
    index = np.asarray(index)
    if index.shape[0] == 0:
        raise ValueError("index: no sources to draw (an empty batch)")
    src = in_blocks(lambda b: _draw(key, jnp.asarray(b), shared, inclination), index, DRAW_BLOCK, jnp)
    if not pop.draws_spins_or_tides:
        return src
    extra = in_blocks(lambda b: _draw_spins_tides(key, *b, knobs), (jnp.asarray(index), src), DRAW_BLOCK, jnp)
    return dataclasses.replace(src, params=dataclasses.replace(src.params, **extra))


@jit
def _draw_spins_tides(key, index, src: Sources, knobs) -> dict:
    """chi1, chi2 ~ U(-spin_max, spin_max) from key fold_in(fold_in(key, i), SPIN_KEY) and
    Lambda(m) of the source-frame masses (from M_c, eta and z), heavier body first."""
    spin_max, lambda_14 = knobs

    def one(i, mc, eta, z):
        k = jax.random.split(jax.random.fold_in(jax.random.fold_in(key, i), SPIN_KEY))
        chi = spin_max * jax.random.uniform(k[0], (2,), minval=-1.0, maxval=1.0)
        m = mc / (1.0 + z) * eta**-0.6
        delta = jnp.sqrt(jnp.maximum(1.0 - 4.0 * eta, 0.0))
        m1, m2 = 0.5 * m * (1.0 + delta), 0.5 * m * (1.0 - delta)
        return {"chi1": chi[0], "chi2": chi[1], "lambda1": lambda_14 * (1.4 / m1) ** 6,
                "lambda2": lambda_14 * (1.4 / m2) ** 6}  # fmt: skip

    p = src.params
    return jax.vmap(one)(index, p.mc, p.eta, src.z)


SPIN_KEY = 1_000_003
"""Tag folded into a source's key for its spins (draws no other field uses)."""


def _draw(key, index, shared, inclination) -> Sources:
    src, keys_v = _draw_but_v(key, index, *shared)
    v = _draw_v(keys_v, inclination)
    return Sources(params=dataclasses.replace(src.params, v=v), z=src.z, xi=src.xi)


# Both programs map fixed-size chunks: XLA may round the last bit differently for
# different vector lengths, so a batch that is a multiple of SOURCE_CHUNK is evaluated
# chunk by chunk with one compiled body and gives bit-identical sources for any such size.


@jit
def _draw_but_v(key, index, table, masses, cosmo) -> tuple[Sources, Array]:
    def one(i):
        k = jax.random.split(jax.random.fold_in(key, i), 9)
        u = jax.random.uniform(k[0])
        z = jnp.interp(u, table.cdf, table.z)
        m1 = masses[0] + masses[1] * jax.random.normal(k[1])
        m2 = masses[0] + masses[1] * jax.random.normal(k[2])
        m1, m2 = jnp.maximum(m1, 0.1), jnp.maximum(m2, 0.1)  # > 10 sigma below the mean
        params = SourceParams(
            mc=source_frame_chirp_mass(m1, m2) * (1.0 + z),
            eta=m1 * m2 / (m1 + m2) ** 2,
            dl=luminosity_distance(cosmo, z),
            theta=jnp.arccos(jax.random.uniform(k[3], minval=-1.0, maxval=1.0)),
            phi=jax.random.uniform(k[4], maxval=2 * jnp.pi),
            psi=jax.random.uniform(k[5], maxval=jnp.pi),
            v=jnp.zeros(()),
            tc=jax.random.uniform(k[7], maxval=SIDEREAL_DAY_S),
            phic=jax.random.uniform(k[8], maxval=2 * jnp.pi),
        )
        return Sources(params=params, z=z, xi=jax.random.normal(k[6])), k[6]

    return jax.lax.map(one, jnp.asarray(index), batch_size=SOURCE_CHUNK)


@jit
def _draw_v(keys, inclination: Prior) -> Array:
    return jax.lax.map(inclination.sample, keys, batch_size=SOURCE_CHUNK)
