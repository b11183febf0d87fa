"""The layers import only the layers below them (``docs/architecture.md``), read from every
module's import statements: ``checks``, ``geometry``, ``tools`` (NumPy: files, metrics,
figures, samples), ``engine``, ``fits``, ``chooser``, ``filters``, ``smoothing``, ``tune``,
``cli``. So ``dqjax.tune`` and ``dqjax.tools`` never import each other both ways, and ``dqjax eval``
needs no JAX."""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1] / "dqjax"
ORDER = ["checks", "geometry", "tools", "engine", "fits", "chooser", "filters", "smoothing",
         "fleet", "online", "tune", "cli"]  # fmt: skip


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "dqjax" and parts[1] in ORDER else None


def _imports(path: pathlib.Path, module: str) -> list[tuple[str, int]]:
    """Every ``dqjax`` module (or name) that ``path`` imports, with its line."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            names = [base] if node.module else [f"{base}.{a.name}" for a in node.names]
            out += [(n, node.lineno) for n in names]
        elif isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
    return out


def test_every_import_goes_down_the_layers():
    upward = []
    for path in sorted(ROOT.rglob("*.py")):
        module = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts)
        module = module.removesuffix(".__init__")
        me = _layer(module)
        if me is None:
            continue
        for target, line in _imports(path, module):
            it = _layer(target)
            if it is not None and ORDER.index(it) > ORDER.index(me):
                upward.append(f"{path.relative_to(ROOT.parent)}:{line} ({me}) imports {target}")
    assert not upward, "imports up the layers:\n" + "\n".join(upward)


def test_the_rule_sees_an_upward_import(tmp_path):
    """The check itself can fail: a module of ``tools`` that imports ``dqjax.tune``."""
    p = tmp_path / "metrics.py"
    p.write_text("from ..tune.runs import match\nimport dqjax.cli\n")
    found = [t for t, _ in _imports(p, "dqjax.tools.metrics")]
    assert found == ["dqjax.tune.runs", "dqjax.cli"]
    assert [ORDER.index(_layer(t)) > ORDER.index("tools") for t in found] == [True, True]


def test_no_module_is_over_400_lines():
    long = [f"{p.relative_to(ROOT.parent)}: {n}" for p in sorted(ROOT.rglob("*.py"))
            if (n := len(p.read_text().splitlines())) > 400]  # fmt: skip
    assert not long, "split by concern: " + ", ".join(long)


def test_no_function_is_over_80_lines_of_code():
    """Docstrings not counted: a function that needs more is two."""
    long = []
    for p in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = node.body[0]
                doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                start = first.end_lineno + 1 if doc and len(node.body) > 1 else first.lineno
                if node.end_lineno - start + 1 > 80:
                    long.append(f"{p.relative_to(ROOT.parent)}:{node.lineno} {node.name}")
    assert not long, "split: " + ", ".join(long)


def _filter_classes() -> set[str]:
    """The names of every class that ``dqjax.filters`` defines (filters and windows)."""
    names = set()
    for path in (ROOT / "filters").glob("*.py"):
        names |= {
            n.name for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.ClassDef)
        }
    return names


def _isinstance_on(tree: ast.AST, classes: set[str]) -> list[int]:
    """Lines where ``isinstance``/``issubclass`` tests against one of ``classes``."""
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) in (
            "isinstance",
            "issubclass",
        ):
            kinds = node.args[1:2]
            kinds = kinds[0].elts if kinds and isinstance(kinds[0], ast.Tuple) else kinds
            named = {getattr(k, "id", getattr(k, "attr", None)) for k in kinds}
            if named & classes:
                lines.append(node.lineno)
    return lines


def test_no_dispatch_on_filter_classes_outside_the_filters_and_no_context_variables():
    """Every filter is called the same way (``apply``, ``apply_reported``, ``at``): only
    ``dqjax.filters`` may test a filter's class; settings travel as arguments."""
    classes = _filter_classes()
    assert {"Auto", "Loess", "Filter", "Fixed", "Seconds"} <= classes
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        text = path.read_text()
        if "contextvars" in text:
            found.append(f"{path.relative_to(ROOT.parent)}: contextvars")
        if path.parent.name == "filters":
            continue
        found += [
            f"{path.relative_to(ROOT.parent)}:{n}" for n in _isinstance_on(ast.parse(text), classes)
        ]
    assert not found, "\n".join(found)
    # the check itself can fail
    assert _isinstance_on(ast.parse("isinstance(f, (int, filters.Auto))"), classes) == [1]


def test_no_module_imports_a_name_from_its_own_package():
    """A module inside a package imports its siblings (``from . import losses``, ``from
    .defaults import STEPS``), never a name that the package's ``__init__`` defines, which
    imports the module in turn (a cycle that depends on import order). ``__main__`` runs
    the package, which never imports it."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name in ("__init__.py", "__main__.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module is None:
                for a in node.names:
                    sibling = path.parent / a.name
                    if not (sibling.with_suffix(".py").is_file() or sibling.is_dir()):
                        found.append(f"{path.relative_to(ROOT.parent)}:{node.lineno} {a.name}")
    assert not found, found
