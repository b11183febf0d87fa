"""MkDocs hooks (``hooks:`` in ``mkdocs.yml``): the notebooks and the README's picture join the
site from where they live in the repository (no copies under ``docs/``), and the command-line
page gets every command's ``--help``, from the parser itself."""

from __future__ import annotations

import io
import pathlib
from contextlib import redirect_stdout

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files

ROOT = pathlib.Path(__file__).resolve().parents[1]
MARK = "<!-- the help of every command -->"


@event_priority(100)  # before mkdocs-jupyter's, which turns the notebooks into pages
def on_files(files: Files, config) -> Files:
    extra = [f"notebooks/{p.name}" for p in sorted((ROOT / "notebooks").glob("*.ipynb"))]
    for rel in extra + ["benchmarks/readme_figure.png"]:
        files.append(File(rel, str(ROOT), config["site_dir"], config["use_directory_urls"]))
    return files


def _help(argv: list[str]) -> str:
    from dqjax.cli import parser

    out = io.StringIO()
    with redirect_stdout(out):
        try:
            parser().parse_args(argv + ["--help"])
        except SystemExit:
            pass
    return out.getvalue().rstrip()


def on_page_markdown(markdown: str, page, config, files) -> str:
    if MARK not in markdown:
        return markdown
    from dqjax.cli import COMMANDS

    parts = ["```\n$ dqjax --help\n" + _help([]) + "\n```"]
    for name in (c.__name__.rsplit(".", 1)[-1] for c in COMMANDS):
        parts.append(f"## `dqjax {name}`\n\n```\n$ dqjax {name} --help\n{_help([name])}\n```")
    return markdown.replace(MARK, "\n\n".join(parts))
