"""Scale beyond one device and one process (issue 12): results do not depend on either.

Each check runs in its own Python processes, because the device count is fixed when JAX
starts: `XLA_FLAGS=--xla_force_host_platform_device_count=4` gives four CPU devices, and
two `jaxsiren --distributed` processes on 127.0.0.1 form one JAX job over gloo. Grids
are small (41 frequencies) so that the fresh processes' compilations stay short.
"""

import json
import os
import socket
import subprocess
import sys
import textwrap

import pytest

SHARDED = textwrap.dedent(
    """
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jaxsiren as js
    from jaxsiren.study.assemble import cosmology_of, population_of, priors_of
    from jaxsiren.study.config import preset
    from jaxsiren.study.design import Design, forecast_gradient, population_sample

    assert len(jax.devices()) == 4, jax.devices()
    cfg = preset("D")  # ET: three detectors compile faster than ET+CE's five
    net = js.network("ET", n_freq=41)
    prior, drawn = priors_of(cfg)
    def catalog(devices):
        return js.simulate_catalog(
            jax.random.key(3), network=net, population=population_of(cfg), prior=prior, inclination=drawn,
            cosmo=cosmology_of(cfg), snr_threshold=8.0, n_events=60, batch_size=512, devices=devices)
    one, four = catalog(1), catalog(None)
    fields = ("index", "z", "dl", "v", "snr", "fisher_dl_dl", "fisher_dl_v", "fisher_v_v",
              "sigma_inst", "d_obs")
    cat_equal = all(np.array_equal(getattr(one, f), getattr(four, f)) for f in fields)

    ev = jax.tree.map(lambda x: x[:40], one.params)   # 40 events: 10 per device
    def rel(a, b):  # per event, relative to the event's largest entry
        a, b = np.asarray(a).reshape(len(a), -1), np.asarray(b).reshape(len(b), -1)
        return float(np.max(np.abs(a - b).max(1) / np.abs(b).max(1)))
    batch = jax.tree.map(lambda x: np.resize(x, 512), one.params)  # the catalog's chunk program
    snr4, snr1 = js.snr(batch, net), js.snr(batch, net, devices=1)
    pol4, pol1 = (np.stack(js.gw.network.polarisation_snr2(batch, net, devices=d), -1) for d in (None, 1))
    fim4, fim1 = js.fisher_matrix(ev, net), js.fisher_matrix(ev, net, devices=1)
    err4 = js.distance_error(fim4, ev.dl, ev.v, prior)
    err1 = js.distance_error(fim1, ev.dl, ev.v, prior, devices=1)

    design = Design.from_config(cfg, n_freq=41)
    sample = population_sample(cfg, jax.random.key(1), 64)
    def sigma_h0(devices):  # the forecast and its gradient (every knob), sharded both ways
        fc, grad = forecast_gradient(design, sample, devices=devices)
        leaves = [np.ravel(np.asarray(x, dtype=float)) for x in jax.tree.leaves(grad)]
        return np.concatenate([[float(fc.sigma_H0_over_H0)], *leaves]).reshape(1, -1)
    value_grad = {d: sigma_h0(d) for d in (1, None)}
    print(json.dumps({
        "catalog_equal": cat_equal,
        "snr": rel(snr4, snr1), "polarisations": rel(pol4, pol1), "fisher": rel(fim4, fim1),
        "sigma": rel(err4.sigma, err1.sigma),
        "forecast": rel(value_grad[None][:, :1], value_grad[1][:, :1]),
        "grad": rel(value_grad[None][:, 1:], value_grad[1][:, 1:]),
        "snr_devices": len(snr4.sharding.device_set), "fisher_devices": len(fim4.sharding.device_set),
        "one_device": len(snr1.sharding.device_set),
    }))
    """
).replace("import jax\n", "import json, jax\n", 1)


def _run(cmd, env, timeout=420):
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_four_devices_give_one_devices_results():
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    res = json.loads(_run([sys.executable, "-c", SHARDED], env).strip().splitlines()[-1])
    # Every device runs the same chunk program on chunks of the same length, so the
    # numbers are the same to the last bit in practice; 1e-12 (the bound) leaves
    # room for XLA fusing a per-device program differently, and nothing more.
    assert res["catalog_equal"], res
    for key in ("snr", "polarisations", "fisher", "sigma", "forecast", "grad"):
        assert res[key] <= 1e-12, (key, res)
    # Results stay sharded over the four devices until the caller gathers them.
    assert res["snr_devices"] == res["fisher_devices"] == 4 and res["one_device"] == 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(sys.platform != "linux", reason="gloo CPU collectives are built for Linux")
def test_two_processes_give_one_processes_catalog_and_sigma_h0(tmp_path, capsys):
    from jaxsiren import cli

    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    sim = ["simulate", "D", "--events", "30", "--json"]
    port = _free_port()
    dist = ["jaxsiren", "--no-compile-cache", "--distributed", "--coordinator", f"127.0.0.1:{port}",
            "--num-processes", "2"]  # fmt: skip
    out = tmp_path / "two.csv"
    procs = [
        subprocess.Popen(
            [*dist, "--process-id", str(i), *sim, "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for i in (1, 0)
    ]
    try:
        # The one-process reference runs here, in this test's process, meanwhile.
        one = tmp_path / "one.csv"
        assert cli.main(["--no-compile-cache", *sim, "--out", str(one)]) == 0
        single = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        results = [p.communicate(timeout=420) for p in procs]
    finally:
        for p in procs:
            p.kill()
    for p, (_, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err[-3000:]
    worker, leader = ([ln for ln in r[0].splitlines() if not ln.startswith("[Gloo]")] for r in results)
    assert worker == []  # only process 0 prints ...
    two = json.loads(leader[-1])
    # ... and writes: the two-process catalog is the one-process file, byte for byte.
    assert one.read_bytes() == out.read_bytes()
    for key in ("n_events", "n_drawn", "snr_mean", "sigma_H0_over_H0", "sigma_Om"):
        assert two[key] == single[key], key
