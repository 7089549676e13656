"""On-disk numba kernel cache (sim.jit): same machine code from the cache as compiled,
never a stale entry, and kernels that still work where nothing can be cached.

The cross-process tests run fresh interpreters with their own empty NUMBA_CACHE_DIR.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import numba
import pytest
from numba.core.dispatcher import Dispatcher

from sim.jit import fingerprint, load_generated

ROOT = Path(__file__).resolve().parents[2]


def _run(code: str, env_extra: dict, tmp_path: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(tmp_path)])
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-W", "error", "-c", textwrap.dedent(code)],
                         env=env, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


# one s.d.o.f. record with a non-linear, stateful isolator through the compiled integrator
# (driver + composite kernels) and a component test (RK4 core, Berg path kernels)
_SIM = """
import json, numpy as np
from sim.effects import BergFriction, LinearSpring, Maxwell, PolynomialStiffness, ViscousDamper
from sim.integrate import simulate, simulate_component
from sim.rigs import SdofRig
from sim.structure import sdof_structure
iso = LinearSpring() + PolynomialStiffness(orders=(3,)) + ViscousDamper() + Maxwell()
st = sdof_structure(SdofRig(m1=1.33, k_d=81e3))
f = np.random.default_rng(1).normal(0.0, 3.0, 512)
th = iso.default_theta()
r = simulate(st, iso, th, f, 2048.0)
iso2 = LinearSpring() + BergFriction()
t = np.arange(256) / 2048.0
c = simulate_component(iso2, iso2.default_theta(), 1e-4 * np.sin(2 * np.pi * 40 * t), 2048.0)
assert r.status == 0 and c.status == 0
k = iso.kernel()
z = np.full(iso.n_states, 1e-5)
g = k(th, 1e-4, 1e-2, z, np.zeros(iso.n_states))
print(json.dumps({"x": (r.dx.tobytes() + r.G.tobytes() + r.z.tobytes()).hex(),
                  "G": (np.asarray(c.G).tobytes() + np.float64(g).tobytes()).hex(),
                  "hits": sum(k.stats.cache_hits.values()),
                  "misses": sum(k.stats.cache_misses.values())}))
"""


def test_cached_kernels_bit_identical_to_compiled(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "nc")}
    cold = _run(_SIM, env, tmp_path)  # compiles, writes the cache
    warm = _run(_SIM, env, tmp_path)  # loads the machine code from it
    assert cold["misses"] == 1 and cold["hits"] == 0
    assert warm["hits"] == 1 and warm["misses"] == 0
    assert warm["x"] == cold["x"] and warm["G"] == cold["G"]
    gen = sorted(p.name for p in (tmp_path / "nc" / "isocal-kernels").glob("*.py"))
    assert any(n.startswith("_isocal_integrator_core_") for n in gen)
    assert any(n.startswith("_isocal_component_") for n in gen)
    assert not list((tmp_path / "nc" / "isocal-kernels").glob("*.tmp"))
    # the warm run generated no new module: the names are stable across processes
    again = _run(_SIM, env, tmp_path)
    assert again["x"] == cold["x"]
    assert sorted(p.name for p in (tmp_path / "nc" / "isocal-kernels").glob("*.py")) == gen


def test_nothing_writable_still_works_without_caching(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    env = {"NUMBA_CACHE_DIR": str(blocker / "sub"),  # cannot be created
           "NUMBA_CACHE_LOCATOR_CLASSES": "UserProvidedCacheLocator"}  # no other place
    code = """
    import json, numpy as np
    from sim.jit import kernel_cache_dir
    from sim.effects import LinearSpring, Maxwell, PolynomialStiffness
    from sim.effects.linear import _spring_kernel
    iso = LinearSpring() + PolynomialStiffness(orders=(3,)) + Maxwell()
    th = iso.default_theta()
    z = np.zeros(iso.n_states)
    g = iso.kernel()(th, 1e-3, 0.02, z, np.zeros(iso.n_states))
    print(json.dumps({"dir": kernel_cache_dir() is None, "g": g,
                      "ref": float(iso.force(th, 1e-3, 0.02, z)),
                      "cached": _spring_kernel._cache.__class__.__name__}))
    """
    out = _run(code, env, tmp_path)
    assert out["dir"]
    assert out["cached"] == "NullCache"
    assert out["g"] == pytest.approx(out["ref"], rel=1e-12)


def test_changed_callee_source_is_never_served_stale(tmp_path):
    # a kernel in a user file, called by a generated module; the user edits the file
    user = tmp_path / "userkern.py"
    code = """
    import json
    import userkern
    from sim.jit import load_generated
    src = ("from sim.jit import cached_njit\\n\\n\\n@cached_njit\\n"
           "def call(x):\\n    return _f0(x)\\n")
    mod = load_generated("test_callee", src, {"_f0": userkern.g})
    print(json.dumps({"y": mod.call(1.0), "hits": sum(mod.call.stats.cache_hits.values())}))
    """
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "nc")}
    user.write_text("import numba\n\n\n@numba.njit\ndef g(x):\n    return x + 1.0\n")
    assert _run(code, env, tmp_path) == {"y": 2.0, "hits": 0}
    assert _run(code, env, tmp_path) == {"y": 2.0, "hits": 1}
    user.write_text("import numba\n\n\n@numba.njit\ndef g(x):\n    return x + 2.0\n")
    assert _run(code, env, tmp_path)["y"] == 3.0


def test_fingerprint_sees_closure_values_callees_and_globals():
    from sim.effects import PolynomialStiffness

    a = PolynomialStiffness(orders=(2, 3)).kernel()
    b = PolynomialStiffness(orders=(2, 4)).kernel()
    assert fingerprint(a) is not None and fingerprint(a) != fingerprint(b)

    def make(c):
        @numba.njit
        def f(x):
            return x + c
        return f

    assert fingerprint(make(1.0)) == fingerprint(make(1.0)) != fingerprint(make(2.0))
    mod = types.ModuleType("fp_test")
    exec("import numba\nK = 3\n@numba.njit\ndef h(x):\n    return x * K\n", mod.__dict__)
    before = fingerprint(mod.h)
    mod.K = 4
    assert fingerprint(mod.h) != before
    mod.K = object()  # not a compile-time value numba or the hash knows: no caching
    assert fingerprint(mod.h) is None


def test_unfingerprintable_refs_compile_in_memory(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    src = "from sim.jit import cached_njit\n\n\n@cached_njit\ndef f(x):\n    return x + 1.0\n"
    m1 = load_generated("t_mem", src, {"_unused": object()})
    assert m1.f(1.0) == 2.0
    assert not list((tmp_path / "isocal-kernels").glob("_isocal_t_mem_*.py"))
    m2 = load_generated("t_disk", src, {})
    m3 = load_generated("t_disk", src.replace("1.0", "2.0"), {})
    assert m2.f(1.0) == 2.0 and m3.f(1.0) == 3.0
    assert Path(m2.__file__) != Path(m3.__file__)


def test_static_cached_kernels_call_only_their_own_module():
    """numba re-validates a cached kernel by its own source file only; a static kernel
    calling a kernel of another module would be served stale after that module changes
    (generated modules are protected by the fingerprint instead)."""
    import importlib

    mods = ["calib.discrepancy.term_search", "calib.likelihood._rf_data",
            "calib.likelihood.modal_predict", "sim.beam._assembly", "sim.beam._fast",
            "sim.effects.base", "sim.effects.damping", "sim.effects.friction",
            "sim.effects.hysteresis", "sim.effects.linear", "sim.effects.stiffness",
            "sim.effects.viscoelastic", "sim.integrate._component_paths",
            "sim.integrate.component", "sim.integrate.linear_part", "sim.linearize._fast"]
    from sim.jit import _global_names

    bad = []
    for name in mods:
        mod = importlib.import_module(name)
        for k, v in vars(mod).items():
            if not (isinstance(v, Dispatcher) and v.py_func.__module__ == name
                    and v._cache.__class__.__name__ != "NullCache"):
                continue
            for g in _global_names(v.py_func.__code__):
                w = v.py_func.__globals__.get(g)
                if isinstance(w, Dispatcher) and w.py_func.__module__ != name:
                    bad.append(f"{name}.{k} -> {w.py_func.__module__}.{g}")
    assert not bad, bad


def test_disabled_by_environment(monkeypatch):
    from sim.jit import cached_njit, kernel_cache_dir

    monkeypatch.setenv("ISOCAL_KERNEL_CACHE", "0")
    assert kernel_cache_dir() is None

    @cached_njit
    def f(x):
        return 2.0 * x

    assert f(1.5) == 3.0
    assert f._cache.__class__.__name__ == "NullCache"
