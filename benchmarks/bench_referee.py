"""What the referee's terms cost: catalogs and forecasts with the paper's settings against
the full error budget, 85% duty cycles and 90% sky areas, side by side in one process.

For each of configurations A (ET+CE) and C (ET): the wall time of a 1,000-event catalog
(after compilation, best of `--repeat`, the same seed) under
  paper        the preset as the paper has it (lensing alone, every detector always on);
  budget       + peculiar velocities and host redshifts (`ErrorBudget.full`);
  realistic    + every detector on 85% of the time (the "-realistic" preset);
  sky          the paper's catalog with each event's 90% sky area (``sky_areas=True``);
and of the forecast (sigma(H0)/H0, forward and value-and-grad) on 1,024 sources for the
preset and its "-realistic" twin. Ratios are to the paper's row of the same network.

Usage: python benchmarks/bench_referee.py [--small] [--repeat 3]
"""

import argparse
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit, timed

import jaxsiren as js
from jaxsiren.study import pipeline

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="200 events and 256 sources")
parser.add_argument("--repeat", type=int, default=3)
args = parser.parse_args()
n_events, n_sources = (200, 256) if args.small else (1000, 1024)


def best_of(fn, repeat):
    fn()  # compile
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


for k in ("A", "C"):
    paper = js.preset(k).replace(n_events=n_events)
    cases = {
        "paper": paper,
        "budget": js.preset(f"{k}-full-budget").replace(n_events=n_events),
        "realistic": js.preset(f"{k}-realistic").replace(n_events=n_events),
        "sky": paper.replace(sky_areas=True),
    }
    times = {name: best_of(lambda c=cfg: pipeline.simulate(c), args.repeat) for name, cfg in cases.items()}
    emit(
        {
            "bench": "referee_catalog",
            "config": k,
            "n_events": n_events,
            "wall_s": {name: round(t, 3) for name, t in times.items()},
            "ratio_to_paper": {name: round(t / times["paper"], 3) for name, t in times.items()},
        }
    )
    fc = {}
    for name in ("paper", "realistic"):
        cfg = cases[name]
        design = js.Design.from_config(cfg)
        sample = js.population_sample(cfg, jax.random.key(0), n_sources)

        def fwd(d, s):
            return js.forecast(d, s).sigma_H0_over_H0

        _, t_fwd, value = timed(fwd, design, sample, repeat=args.repeat)
        _, t_vg, _ = timed(lambda d, s: js.forecast_gradient(d, s), design, sample, repeat=args.repeat)
        fc[name] = {"forward_s": round(t_fwd, 3), "value_and_grad_s": round(t_vg, 3), "sigma": float(value)}
    emit(
        {
            "bench": "referee_forecast",
            "config": k,
            "n_sources": n_sources,
            "forecast": fc,
            "ratio_to_paper": {
                q: round(fc["realistic"][q] / fc["paper"][q], 3) for q in ("forward_s", "value_and_grad_s")
            },
        }
    )
