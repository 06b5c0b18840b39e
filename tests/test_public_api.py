"""The top-level namespace: every public name resolves, and `import jaxsiren` is lazy (PEP 562),
so the README's ten-line forecast loads none of the GP, sampler, optimiser or plotting libraries."""

import importlib
import subprocess
import sys
import textwrap

import pytest

import jaxsiren as js

HEAVY = ("tinygp", "blackjax", "optimistix", "matplotlib", "ripplegw")
"""Libraries only the later layers need (GP, NUTS, design optimisation, figures, IMR waveforms)."""


def test_every_public_name_resolves_to_its_home():
    for module, names in js._PUBLIC.items():
        home = importlib.import_module(module)
        for name in names:
            assert getattr(js, name) is getattr(home, name), name
    for name, module in js._SUBMODULES.items():
        assert getattr(js, name) is importlib.import_module(module), name
    assert set(js.__all__) <= set(dir(js))
    # No name is listed under two modules (the name -> module map would keep only one) or
    # is both a name and a whole module.
    listed = [name for names in js._PUBLIC.values() for name in names]
    assert len(listed) == len(set(listed)) and not set(listed) & set(js._SUBMODULES)
    assert sorted(js.__all__) == sorted({*listed, *js._SUBMODULES})
    with pytest.raises(AttributeError, match="'no_such_name'"):
        js.no_such_name  # noqa: B018


def test_the_ten_line_forecast_loads_no_heavy_library():
    # A fresh process (this one has everything loaded), touching every name the README's
    # ten lines use; nothing is computed, so it costs one `import jax`.
    code = textwrap.dedent(f"""
        import sys
        import jaxsiren as js
        assert not any(m.startswith("jaxsiren.") for m in sys.modules), "import jaxsiren loaded modules"
        for name in ("FlatLambdaCDM", "SourceParams", "luminosity_distance", "network",
                     "fisher_matrix", "distance_error", "FaceOnPrior", "snr"):
            getattr(js, name)
        print(sorted({{m.split(".")[0] for m in sys.modules}} & set({HEAVY!r})))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
