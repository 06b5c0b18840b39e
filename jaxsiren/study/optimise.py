"""Design studies: optimise sigma(H0)/H0 over named knobs (optimistix), with bounds and
several starts, and find the sigma_v a target precision needs.

Knobs are named ``KIND:DETECTOR`` (KIND one of gamma, lat, lon, noise; DETECTOR a
detector's name in the network, e.g. ``gamma:CE-AUS``) or ``sigma_v``, ``sigma_iota``,
``threshold``, ``f_low``. Each knob x lives in a box [lo, hi] and is optimised as
x = lo + (hi - lo) sigmoid(u) over unconstrained u with BFGS, the gradient from `jax.grad`
of `jaxsiren.study.design.forecast`.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren._chunks import as_traced
from jaxsiren._compile import jit
from jaxsiren.study.design import Design, PopulationSample, forecast, forecast_gradient

KINDS = {"gamma": "gamma", "lat": "latitude", "lon": "longitude", "noise": "noise_scale"}
GLOBAL = {"sigma_v": "sigma_v", "sigma_iota": "sigma_iota", "threshold": "snr_threshold"}


@dataclasses.dataclass(frozen=True)
class Knob:
    """One free knob: its name, how to reach it in a `Design`, and its box."""

    name: str
    path: tuple
    """("detector", k, field) or ("design", field)."""
    lo: float
    hi: float
    periodic: bool = False
    """True for an arm angle: optimised without bounds (the patterns repeat with period
    hi - lo up to sign), reported modulo the period."""

    def get(self, d: Design):
        if self.path[0] == "detector":
            return getattr(d.network.detectors[self.path[1]], self.path[2])
        if self.path[0] == "network":
            return getattr(d.network, self.path[1])
        return getattr(d, self.path[1])


def parse_knobs(design: Design, spec: str, *, box_deg: float = 10.0) -> tuple[Knob, ...]:
    """Knobs from ``"gamma:CE-AUS,lat:CE-AUS,sigma_v"``. gamma is periodic over [0, pi/2) (an
    L's tensor changes sign under gamma -> gamma + pi/2, so every SNR repeats; a V's span is 2 pi/3),
    lat/lon within `box_deg` of the current site, noise in [0.5, 2] x, sigma_v in
    [1e-3, 0.3], threshold in [4, 30]."""
    names = [d.name for d in design.network.detectors]
    knobs = []
    for item in (s.strip() for s in spec.split(",") if s.strip()):
        if item == "f_low":  # the inner products' lower limit [Hz], from the grid's start to 10 Hz
            knobs.append(
                Knob(
                    item, ("network", "f_low"), design.network.f_lower, max(10.0, 2 * design.network.f_lower)
                )
            )
            continue
        if item in GLOBAL:
            field = GLOBAL[item]
            lo, hi = {"sigma_v": (1e-3, 0.3), "sigma_iota": (0.01, 0.5), "snr_threshold": (4.0, 30.0)}[field]
            knobs.append(Knob(item, ("design", field), lo, hi))
            continue
        kind, _, det = item.partition(":")
        if kind not in KINDS or det not in names:
            raise ValueError(
                f"--free: unknown knob {item!r}; use KIND:DETECTOR with KIND in {sorted(KINDS)} and "
                f"DETECTOR in {names}, or one of {sorted(GLOBAL)}"
            )
        k = names.index(det)
        field = KINDS[kind]
        x = float(getattr(design.network.detectors[k], field))
        box = math.radians(box_deg)
        lo, hi = {
            "gamma": (0.0, math.pi / 2 if math.isclose(float(design.network.detectors[k].zeta), math.pi / 2)
                      else 2 * math.pi / 3),
            "latitude": (max(x - box, -math.pi / 2), min(x + box, math.pi / 2)),
            "longitude": (x - box, x + box),
            "noise_scale": (0.5 * x, 2.0 * x),
        }[field]  # fmt: skip
        knobs.append(Knob(item, ("detector", k, field), lo, hi, periodic=field == "gamma"))
    if not knobs:
        raise ValueError("--free: name at least one knob")
    return tuple(knobs)


def with_values(design: Design, knobs, x) -> Design:
    return eqx.tree_at(
        lambda d: tuple(k.get(d) for k in knobs), design, tuple(x[i] for i in range(len(knobs)))
    )


def _to_box(u, knobs):
    lo = jnp.array([k.lo for k in knobs])
    hi = jnp.array([k.hi for k in knobs])
    periodic = jnp.array([k.periodic for k in knobs])
    return jnp.where(periodic, u, lo + (hi - lo) * jax.nn.sigmoid(u))


def _from_box(x, knobs):
    lo = np.array([k.lo for k in knobs])
    hi = np.array([k.hi for k in knobs])
    periodic = np.array([k.periodic for k in knobs])
    p = np.clip((np.asarray(x) - lo) / (hi - lo), 1e-6, 1 - 1e-6)
    return np.where(periodic, np.asarray(x), np.log(p / (1 - p)))


def _wrap(x, knobs):
    """Periodic knobs brought back into [lo, hi)."""
    return np.array(
        [k.lo + (v - k.lo) % (k.hi - k.lo) if k.periodic else v for k, v in zip(knobs, x, strict=True)]
    )


def _objective(u, args):
    design, sample, knobs, tau = args
    return forecast(with_values(design, knobs, _to_box(u, knobs)), sample, tau=tau).sigma_H0_over_H0


@jit
def _bfgs(u0, design, sample, knobs, tau, max_steps):
    """One BFGS run from u0: (u at the end, its sigma(H0)/H0, steps, converged). Compiled as
    one top-level program (jaxsiren's CPU options, `jaxsiren._compile`), shared by every
    start and every call with the same network structure, knobs and sample size."""
    import optimistix as optx  # here, not at import: 0.12 s of `import jaxsiren`

    solver = optx.BFGS(rtol=1e-6, atol=1e-9)
    args = (design, sample, knobs, tau)
    sol = optx.minimise(_objective, solver, u0, args, max_steps=max_steps, throw=False)
    converged = sol.result == optx.RESULTS.successful
    return sol.value, _objective(sol.value, args), sol.stats["num_steps"], converged


def optimise(
    design: Design, sample: PopulationSample, knobs, *, n_starts: int = 3, max_steps: int = 60, tau=1.0
) -> dict:
    """Minimise sigma(H0)/H0 over `knobs` from `n_starts` starts (the current design and
    points spread over the box); returns every start's result and the best."""
    knobs = tuple(knobs)
    x0 = np.array([float(k.get(design)) for k in knobs])
    starts = [x0] + [
        np.array([k.lo + (k.hi - k.lo) * f for k in knobs])
        for f in np.linspace(0.15, 0.85, max(n_starts - 1, 1))
    ][: n_starts - 1]
    design, tau = as_traced((design, tau))
    runs = []
    for x_start in starts:
        u, value, steps, converged = _bfgs(jnp.asarray(_from_box(x_start, knobs)), design, sample, knobs, tau,
                                           int(max_steps))  # fmt: skip
        x = _wrap(np.asarray(_to_box(u, knobs)), knobs)
        runs.append(
            {
                "start": x_start.tolist(),
                "optimum": x.tolist(),
                "sigma_H0_over_H0": float(value),
                "steps": int(steps),
                "converged": bool(converged),
            }
        )
    best = min(runs, key=lambda r: r["sigma_H0_over_H0"])
    start_value = float(forecast(design, sample, tau=tau).sigma_H0_over_H0)
    return {"knobs": [k.name for k in knobs], "bounds": [[k.lo, k.hi] for k in knobs], "runs": runs,
            "best": best, "initial_sigma_H0_over_H0": start_value}  # fmt: skip


def scan(design: Design, sample: PopulationSample, knob: Knob, values, *, tau=1.0):
    """sigma(H0)/H0 and its derivative along one knob at `values` (the others as in `design`).

    The derivative is the knob's entry of `forecast_gradient` (reverse mode: the whole
    gradient costs one backward pass, as one entry would), so a scan runs the one program
    every gradient of this network and sample size shares, not a program of its own."""
    values_out, slopes = [], []
    for v in values:
        fc, grad = forecast_gradient(with_values(design, (knob,), np.array([float(v)])), sample, tau=tau)
        values_out.append(float(fc.sigma_H0_over_H0))
        slopes.append(float(knob.get(grad)))
    return np.array(values_out), np.array(slopes)


def _at_sigma_v(sv, design, sample, tau):
    return forecast(eqx.tree_at(lambda d: d.sigma_v, design, sv), sample, tau=tau).sigma_H0_over_H0


@jit
def _sigma_v_root(target, design, sample, tau, bounds):
    """ln sigma_v where sigma(H0)/H0 = target, by bisection in [ln lo, ln hi] (one
    top-level program, see `_bfgs`)."""
    import optimistix as optx

    log_lo, log_hi = (math.log(b) for b in bounds)
    sol = optx.root_find(
        lambda log_sv, _: _at_sigma_v(jnp.exp(log_sv), design, sample, tau) - target,
        optx.Bisection(rtol=1e-6, atol=1e-6),
        jnp.asarray(0.5 * (log_lo + log_hi)),
        options={"lower": log_lo, "upper": log_hi},
        throw=False,
    )
    return sol.value


def sigma_v_for(
    design: Design, sample: PopulationSample, target: float, *, tau=1.0, bounds=(1e-4, 0.5)
) -> dict:
    """The sigma_v at which sigma(H0)/H0 = `target` (optimistix bisection on ln sigma_v),
    with dsigma(H0)/dsigma_v there; NaN if the target is outside what the bounds reach."""
    design, tau = as_traced((design, tau))
    bounds = (float(bounds[0]), float(bounds[1]))
    lo, hi = (float(_at_sigma_v(jnp.asarray(b), design, sample, tau)) for b in bounds)
    if not (min(lo, hi) <= target <= max(lo, hi)):
        return {"target": target, "sigma_v": float("nan"), "reachable": [lo, hi]}
    sv = float(jnp.exp(_sigma_v_root(jnp.asarray(float(target)), design, sample, tau, bounds)))
    fc, grad = forecast_gradient(eqx.tree_at(lambda d: d.sigma_v, design, np.asarray(sv)), sample, tau=tau)
    return {
        "target": target,
        "sigma_v": sv,
        "sigma_H0_over_H0": float(fc.sigma_H0_over_H0),
        "dsigma_dsigma_v": float(grad.sigma_v),
        "reachable": [lo, hi],
    }
