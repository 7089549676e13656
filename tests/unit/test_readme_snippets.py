"""The README's Python snippets run as written and print what the README says they print."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"
_BLOCK = re.compile(r"```python\n(.*?)```\n\s*prints\s*\n\s*```\n(.*?)```", re.S)


def _snippets():
    return _BLOCK.findall(README.read_text(encoding="utf-8"))


def test_readme_has_a_python_example_with_its_output():
    assert _snippets(), "README.md: no ```python block followed by 'prints' and its output"


def test_readme_snippets_print_what_the_readme_says():
    for code, expected in _snippets():
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
        assert out.getvalue().split() == expected.split(), code


def test_readme_imports_only_public_names():
    import calib
    import sim

    public = {"sim": set(sim.__all__), "calib": set(calib.__all__)}
    text = README.read_text(encoding="utf-8")
    for pkg, names in re.findall(r"from (sim|calib) import ([\w, ]+)", text):
        for name in (n.strip() for n in names.split(",")):
            assert name in public[pkg], f"README imports {pkg}.{name}, not in {pkg}.__all__"
