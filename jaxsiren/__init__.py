"""jaxsiren: differentiable gravitational-wave standard-siren forecasts in JAX.

The library never switches on float64 itself; entry points that need it (SNR, Fisher
inversions, catalogs) raise with the one line to add:
``jax.config.update("jax_enable_x64", True)``.

Layout, in the order data flows (each imports only from those before it; the
import-linter contracts in pyproject.toml hold this): `constants`; `cosmology` and
`gw` (noise, detectors, waveform, network, Fisher); `sirens` (priors, counterparts,
populations, catalogs, streams); `analysis` (inference, GP, the GRB sky and the jets
calibrated on it, joint rates, the selection term of a GRB-selected sample); `study`
(configurations, design, the paper's pipeline and report); `cli` (the command).
Private helpers: `_checks`, `_chunks` (batching and sharding), `_compile`, `_io`,
`_quadrature`.

`import jaxsiren` loads none of these modules: each public name loads its own on first use
(PEP 562, as scipy does). A script that needs only the Fisher forecast then never loads
the GP, the samplers or the design layer (tinygp, blackjax, optimistix): ~0.2 s of the
README's ten-line cold start.
"""

import importlib

_PUBLIC = {
    "jaxsiren.analysis.calibration": ("Calibration", "calibrate"),
    "jaxsiren.analysis.fisher_check": ("FisherCheck", "check_event"),
    "jaxsiren.analysis.gp": ("fit_gp", "hubble_from_distances", "reconstruct"),
    "jaxsiren.analysis.grb_sky": ("grb_sky_rate",),
    "jaxsiren.analysis.inference": ("cosmology_fisher", "fisher_sigmas", "sample_posterior"),
    "jaxsiren.analysis.rates": ("JointEvents", "JointRates", "joint_rates"),
    "jaxsiren.analysis.redshift_selection": ("RedshiftSelection", "redshift_selection"),
    "jaxsiren.analysis.selection": ("GWSelection", "gw_selection"),
    "jaxsiren.sirens.conditioned_prior": ("RedshiftBinnedPrior",),
    "jaxsiren.sirens.host": ("HostModel", "host_odds"),
    "jaxsiren.cosmology": (
        "Cosmology",
        "FlatLambdaCDM",
        "FlatW0WaCDM",
        "age",
        "comoving_distance",
        "cosmic_time",
        "differential_comoving_volume",
        "hubble_parameter",
        "lookback_time",
        "luminosity_distance",
        "redshift_at_time",
    ),
    "jaxsiren.gw.detectors": (
        "Detector",
        "antenna_pattern",
        "cosmic_explorer",
        "detector_tensor",
        "et_triangle",
        "position",
    ),
    "jaxsiren.gw.approximants": ("WAVEFORMS", "approximant", "waveform_strain"),
    "jaxsiren.gw.fisher": (
        "Inverse",
        "MarginalFisher",
        "fisher_matrix",
        "invert_fisher",
        "marginal_fisher",
        "waveform_parameters",
    ),
    "jaxsiren.gw.duty_cycle": ("with_duty_cycle",),
    "jaxsiren.gw.localisation": ("sky_area",),
    "jaxsiren.gw.network": ("Network", "network", "snr", "whitened_strain"),
    "jaxsiren.gw.psd": ("NoiseCurve", "load_noise_curve", "noise_curve"),
    "jaxsiren.gw.waveform": (
        "PARAMETER_NAMES",
        "SOURCE_FIELDS",
        "SourceParams",
        "f_lso",
        "pn_phase",
        "strain",
        "strain_envelope",
        "strain_phase",
        "time_to_merger",
    ),
    "jaxsiren.gw.likelihood": ("dense_log_likelihood", "heterodyne", "log_likelihood"),
    "jaxsiren.sirens.catalog": ("Catalog", "simulate_catalog"),
    "jaxsiren.sirens.catalog_io": ("read_catalog", "write_catalog"),
    "jaxsiren.sirens.population": ("FiducialSFR", "HopkinsSFR", "KistlerSFR", "Population"),
    "jaxsiren.sirens.priors": (
        "DistanceError",
        "FaceOnPrior",
        "FlatPrior",
        "JetPrior",
        "MeasuredVPrior",
        "Prior",
        "PriorTable",
        "TabulatedPrior",
    ),
    "jaxsiren.sirens.distance_errors": ("distance_error", "fisher_validity"),
    "jaxsiren.sirens.exact_posterior": (
        "DistancePrior",
        "NoiseAveragedError",
        "exact_distance_error",
    ),
    "jaxsiren.sirens.error_budget": (
        "BudgetErrors",
        "ErrorBudget",
        "lensing_error",
        "peculiar_velocity_error",
        "redshift_error",
        "sigma_dl_0",
        "total_error",
    ),
    "jaxsiren.sirens.stream": ("StreamedCatalog", "open_stream", "stream_catalog"),
    "jaxsiren.study.config": ("Configuration", "load_configuration", "preset"),
    "jaxsiren.study.design": (
        "Design",
        "Forecast",
        "PopulationSample",
        "forecast",
        "forecast_gradient",
        "population_sample",
    ),
}
"""The public names, by the module that defines them."""

_SUBMODULES = {
    "constants": "jaxsiren.constants",
    "network_module": "jaxsiren.gw.network",
    "counterpart": "jaxsiren.sirens.counterpart",
    "assemble": "jaxsiren.study.assemble",
}
"""Modules the top level exposes whole, as in ``js.counterpart.Jet``."""

_HOME = {name: module for module, names in _PUBLIC.items() for name in names}

__version__ = "0.1.0"
__all__ = sorted([*_HOME, *_SUBMODULES])


def __getattr__(name: str):
    if name in _SUBMODULES:
        value = importlib.import_module(_SUBMODULES[name])
    elif name in _HOME:
        value = getattr(importlib.import_module(_HOME[name]), name)
    else:
        raise AttributeError(f"module 'jaxsiren' has no attribute {name!r}")
    globals()[name] = value  # later lookups are ordinary attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
