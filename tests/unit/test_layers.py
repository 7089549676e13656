"""The import layers hold: sim -> calib.likelihood -> calib.sampling -> calib.discrepancy
-> calib.cli, each importing only layers to its left (docs/architecture.md, "Layers").

Every module of sim/ and calib/ is parsed with ``ast`` (no import: a broken module still
gets checked) and every import in it -- at the top, inside functions, under
``TYPE_CHECKING``, and ``importlib.import_module("...")`` with a literal name -- is resolved
to a module path. A second rule: a private name (a ``_x`` module or attribute) belongs to
the package that holds it and is imported only from inside that package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: layer order, left to right; a module belongs to the layer of its longest listed prefix
#: ("calib" itself, the package's __init__, matches only exactly: a new calib module must
#: be placed here)
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("sim", ("sim",)),
    # the statistical model: likelihoods, priors, parameter space, model specs, posterior;
    # calib._names (user-typed name checks, used by models) where it exists
    ("calib.likelihood", ("calib.likelihood", "calib.priors", "calib.space", "calib.models",
                          "calib.posterior", "calib.paper", "calib._names")),
    # inference on it: sampling, MAP / Laplace, diagnostics, results, reports, calibrate()
    ("calib.sampling", ("calib.sampling", "calib.laplace", "calib.diagnostics",
                        "calib.executors", "calib.outputs", "calib.results", "calib.reparam",
                        "calib.identifiability", "calib.problem", "calib._series",
                        "calib.report")),
    ("calib.discrepancy", ("calib.discrepancy",)),
    # the user-facing top: command line and the public API of calib/__init__
    ("calib.cli", ("calib.cli", "calib.__main__", "calib")),
]
_RANK = {p: i for i, (_, prefixes) in enumerate(LAYERS) for p in prefixes}


def layer_of(module: str) -> int | None:
    """Rank of a module's layer (longest matching prefix), None if unlisted."""
    if module == "calib":
        return _RANK["calib"]
    parts = module.split(".")
    for n in range(len(parts), 1 if parts[0] == "calib" else 0, -1):
        rank = _RANK.get(".".join(parts[:n]))
        if rank is not None:
            return rank
    return None


def modules() -> dict[str, tuple[Path, bool]]:
    """{dotted name: (file, is_package)} of every module under sim/ and calib/."""
    out = {}
    for pkg in ("sim", "calib"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return out


def imports(module: str, path: Path, is_pkg: bool):
    """(line, target module, [imported names]) of every import in a module."""
    here = module.split(".") if is_pkg else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, []
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            yield node.lineno, target, [a.name for a in node.names]
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and (getattr(node.func, "attr", None) == "import_module"
                   or getattr(node.func, "id", None) == "import_module")):
            yield node.lineno, node.args[0].value, []


def _owner(dotted: str) -> str | None:
    """Package a private path belongs to: the package holding its first ``_x`` part (a
    ``_x`` module of package P, or a ``_x`` name in module P.m: P); None if public."""
    parts = dotted.split(".")
    for i, p in enumerate(parts):
        if p.startswith("_") and not p.startswith("__"):
            holder = ".".join(parts[:i])
            if holder in MODULES and not MODULES[holder][1]:     # a module, not a package
                holder = holder.rpartition(".")[0]
            return holder
    return None


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


MODULES = modules()
IMPORTS = [(m, line, target, names) for m, (f, is_pkg) in MODULES.items()
           for line, target, names in imports(m, f, is_pkg)
           if target.split(".")[0] in ("sim", "calib")]


def test_the_walk_sees_the_modules_and_imports_it_must_check():
    # guards the test itself: relative, deferred and from-package imports are resolved
    assert {"sim", "sim.errors", "calib", "calib.sampling.sampler", "calib.cli"} <= set(MODULES)
    found = {(m, t) for m, _, t, _ in IMPORTS}
    assert ("calib.sampling.sampler", "calib.sampling.lockstep") in found   # from .lockstep
    assert ("calib.sampling.start", "calib.laplace") in found               # inside a function
    assert ("calib.posterior", "calib.likelihood.base") in found
    assert ("calib.discrepancy.builder", "calib.discrepancy") in found     # from . import


def test_every_module_has_a_layer():
    assert layer_of("calib.some_new_module") is None  # no catch-all under calib
    missing = [m for m in MODULES if layer_of(m) is None]
    assert not missing, f"modules in no layer (add them to LAYERS in {__file__}): {missing}"


def test_layer_order():
    bad = []
    for m, line, target, names in IMPORTS:
        # ``from calib import laplace`` imports the module calib.laplace
        for t in {f"{target}.{n}" if f"{target}.{n}" in MODULES else target
                  for n in names} or {target}:
            lm, lt = layer_of(m), layer_of(t)
            if lt is None or (lm is not None and lt > lm):
                bad.append(f"{MODULES[m][0].relative_to(ROOT)}:{line}: {m} ({LAYERS[lm][0]}) "
                           f"imports {t} ("
                           + ("no layer" if lt is None else LAYERS[lt][0]) + ")")
    assert not bad, "imports against the layer order " + " -> ".join(
        n for n, _ in LAYERS) + ":\n" + "\n".join(bad)


def test_no_private_name_is_imported_from_outside_its_package():
    bad = []
    for m, line, target, names in IMPORTS:
        for dotted in [target] + [f"{target}.{n}" for n in names]:
            owner = _owner(dotted)
            if owner is not None and not _inside(m, owner):
                bad.append(f"{MODULES[m][0].relative_to(ROOT)}:{line}: {m} imports "
                           f"{dotted} (private to {owner})")
    assert not bad, "private names imported across packages (make them public or move " \
        "them):\n" + "\n".join(bad)


@pytest.mark.parametrize("module, target, ok", [
    ("calib.discrepancy.loop", "sim.measure.restoring_force", True),
    ("calib.likelihood.spectral", "calib.discrepancy.builder", False),
    ("sim.measure.chain", "calib.likelihood.base", False),
    ("calib.cli.diagnose_cmd", "calib.discrepancy.loop", True),
])
def test_layer_rule_on_known_cases(module, target, ok):
    assert (layer_of(target) <= layer_of(module)) is ok


@pytest.mark.parametrize("module, dotted, ok", [
    ("sim.beam.fe", "sim._validate.as_param", True),                    # inside sim
    ("calib.discrepancy.builder", "calib.likelihood._rf_data._label", False),
    ("calib.problem", "calib.sampling._indep_template", False),
    ("calib.discrepancy.signatures.amplitude", "calib.discrepancy.signatures._common._Sig",
     True),
])
def test_private_rule_on_known_cases(module, dotted, ok):
    owner = _owner(dotted)
    assert owner is not None and _inside(module, owner) is ok
