"""The docs site (``mkdocs.yml``, ``docs/``): ``mkdocs build --strict`` passes, its API
reference holds every public name (read from the site's object inventory against each
public module's ``__all__``), the notebooks are rendered with their outputs, the command
line's page holds every command's help, and every Python example on its pages runs."""

from __future__ import annotations

import importlib
import os
import pathlib
import re
import subprocess
import sys
import zlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PUBLIC = [
    "dqjax", "dqjax.smoothing", "dqjax.filters", "dqjax.chooser.risk", "dqjax.chooser.decide",
    "dqjax.chooser.noise", "dqjax.filters.windowing",
    "dqjax.tune", "dqjax.tune.loop", "dqjax.tune.losses", "dqjax.tune.masks", "dqjax.tune.runs",
    "dqjax.tune.start",
    "dqjax.tools", "dqjax.tools.io", "dqjax.tools.metrics", "dqjax.tools.plot",
    "dqjax.tools.samples", "dqjax.tools.synthetic", "dqjax.tools.compilation", "dqjax.geometry",
    "dqjax.geometry.quat", "dqjax.geometry.dualquat", "dqjax.geometry.manifold",
    "dqjax.geometry.series", "dqjax.geometry.components", "dqjax.geometry.algebra",
    "dqjax.geometry.align",
    "dqjax.engine", "dqjax.fits",
]  # fmt: skip
PAGES = sorted((ROOT / "docs").rglob("*.md"))


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> pathlib.Path:
    try:
        import mkdocs  # noqa: F401
        import mkdocs_jupyter  # noqa: F401
        import mkdocstrings  # noqa: F401
    except ImportError as e:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"the docs extra is not installed ({e}): pip install -e '.[docs]'")
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(out)],
        cwd=ROOT, capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, f"mkdocs build --strict failed:\n{r.stdout[-2000:]}{r.stderr[-4000:]}"
    return out


@pytest.mark.slow  # quick tier: a secondary property (issue 55)
def test_the_site_builds_strict_with_its_pages(site):
    for page in ("index.html", "getting-started/index.html", "guide/index.html",
                 "default/index.html", "architecture/index.html", "paper/index.html"):  # fmt: skip
        assert (site / page).is_file(), page
    assert (site / "benchmarks" / "readme_figure.png").is_file()  # the README's picture
    cli = (site / "cli" / "index.html").read_text()
    for cmd in ("demo", "smooth", "eval", "plot", "tune", "topics"):
        assert f"dqjax {cmd} --help" in cli, cmd
    assert "--delta-distance" in cli and "--real" in cli  # the help itself, not a copy
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        html = (site / "notebooks" / nb.stem / "index.html").read_text()
        assert "jp-OutputArea" in html and "<img" in html, f"{nb.name}: rendered without outputs"


@pytest.mark.slow  # quick tier: a secondary property (issue 55)
def test_the_api_reference_holds_every_public_name(site):
    raw = (site / "objects.inv").read_bytes()
    body = zlib.decompress(raw.split(b"\n", 4)[4]).decode()
    documented = {line.split()[0] for line in body.splitlines()}
    missing = [f"{m}.{n}" for m in PUBLIC for n in importlib.import_module(m).__all__
               if f"{m}.{n}" not in documented]  # fmt: skip
    assert not missing, f"not in the API reference: {missing}"


@pytest.mark.parametrize(
    "page, i",
    [(p.relative_to(ROOT / "docs"), i) for p in PAGES
     for i, _ in enumerate(re.findall(r"```python\n(.*?)```", p.read_text(), flags=re.S))],
)  # fmt: skip
def test_every_python_example_on_the_pages_runs(page, i, capsys):
    code = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / page).read_text(), flags=re.S)[i]
    exec(compile(code, f"docs/{page} example {i + 1}", "exec"), {"__name__": "docs"})
    assert capsys.readouterr().out.strip(), "the example prints its result"
