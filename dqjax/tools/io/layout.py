"""How a text trajectory laid its lines out, so that a file is written back as it came: the
lines before its first pose (comments, a CSV's header) as written, its later comment lines
where they stood, its separator, the order of its columns, and the columns dqjax does not
read (copied as written while the poses written are the input's, row for row)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["Layout", "separator", "layout_of", "render", "row_for_row", "pose_cells"]


class Layout(NamedTuple):
    """A text file's layout (module doc).

    ``head``: the lines before the first pose, as written (blank lines left out);
    ``header``: the index in ``head`` of the line that names the columns, or ``None``;
    ``notes``: each later comment line ``(k, text)``, before pose ``k`` (``k = N``: after the
    last); ``sep``: the separator of the fields (``" "``, ``"\\t"``, ``","`` or ``", "``);
    ``slots``: what each column holds (``"t"``, ``"x"``, ``"y"``, ``"z"``, ``"qw"``, ``"qx"``,
    ``"qy"``, ``"qz"``, or ``None``: a column dqjax does not read); ``rows``: each pose's
    line as written (stripped).
    """

    head: tuple[str, ...] = ()
    header: int | None = None
    notes: tuple[tuple[int, str], ...] = ()
    sep: str = " "
    slots: tuple[str | None, ...] = ()
    rows: tuple[str, ...] = ()

    def select(self, idx: np.ndarray, n: int) -> Layout:
        """The layout of poses ``idx`` of the ``n`` read: their rows; the notes only when
        every pose is kept in order."""
        whole = len(idx) == n and bool(np.array_equal(idx, np.arange(n)))
        rows = tuple(self.rows[i] for i in idx) if self.rows else ()
        return self._replace(notes=self.notes if whole else (), rows=rows)


def separator(line: str) -> str:
    """The separator of a data line as written: ``", "``, ``","``, a tab or a space."""
    if "," in line:
        return ", " if ", " in line else ","
    return "\t" if "\t" in line else " "


def layout_of(
    text: Sequence[str],
    lines: Sequence[int],
    slots: Sequence[str | None],
    first: int | None = None,
    header: int | None = None,
) -> Layout:
    """The layout of a file whose lines are ``text`` and whose poses are on the lines
    ``lines`` (numbered from 1); ``first``: the line (numbered from 1) after which the poses'
    part begins (default: before the first pose); ``header``: the line that names the
    columns."""
    start = (lines[0] - 1) if first is None else first
    head, at = [], None
    for no, s in enumerate(text[:start], start=1):
        if s.strip():
            at = len(head) if no == header else at
            head.append(s.rstrip("\r\n"))
    data = set(lines)
    notes, k = [], 0
    for no, s in enumerate(text[start:], start=start + 1):
        if no in data:
            k += 1
        elif s.strip().startswith("#"):
            notes.append((k, s.rstrip("\r\n")))
    sep = separator(text[lines[0] - 1].strip())
    rows = tuple(text[no - 1].strip() for no in lines)
    return Layout(tuple(head), at, tuple(notes), sep, tuple(slots), rows)


def pose_cells(
    tr: np.ndarray, r: np.ndarray, dx: str, dq: str, stamps: Sequence[str] | None = None
) -> dict[str, list[str]]:
    """The fields of poses, a slot at a time: translations ``tr`` ``(N, 3)`` formatted by
    ``dx``, rotations ``r`` ``(N, 4)`` wxyz by ``dq``, and the ``stamps`` as given."""
    cells = {k: [f"{v:{dx}}" for v in tr[:, i]] for i, k in enumerate(("x", "y", "z"))}
    cells |= {k: [f"{v:{dq}}" for v in r[:, i]] for i, k in enumerate(("qw", "qx", "qy", "qz"))}
    return cells if stamps is None else {"t": list(stamps), **cells}


def row_for_row(like_t: np.ndarray | None, like_n: int, t: np.ndarray | None, n: int) -> bool:
    """Whether poses ``n`` at times ``t`` are the input's (``like_n`` poses at ``like_t``)
    row for row: the same count, at the same times where both have times."""
    if n != like_n:
        return False
    return t is None or like_t is None or bool(np.array_equal(like_t, t))


def render(
    layout: Layout | None,
    fallback: Layout,
    cells: Mapping[str, Sequence[str]],
    same: bool,
    before: Mapping[str, Sequence[str]] | None = None,
) -> str:
    """The text of a file of poses whose fields are ``cells`` (each slot's strings, one a
    pose), laid out as ``layout`` (the input's) or, when ``None``, as ``fallback`` (the
    format's own). A slot of ``fallback`` that ``layout`` lacks comes first (times added);
    a slot ``cells`` lacks is left out, and so are the columns dqjax does not read unless
    the poses are the input's row for row (``same``), which also keeps its comments where
    they stood and, where a field prints as the input's own pose printed (``before``: the
    input's poses' fields, as ``cells``), the field as the input wrote it: a pose left as
    it is comes back as it was written."""
    lay = layout or fallback
    n = len(next(iter(cells.values())))
    raw = [_split(x) for x in lay.rows] if same and len(lay.rows) == n else None
    names = _names(lay)
    cols = [(s, s, -1) for s in fallback.slots if s in cells and s not in lay.slots]
    for i, s in enumerate(lay.slots):
        if (s is not None and s in cells) or (s is None and raw is not None):
            cols.append((names[i] if names else s, s, i))
    head = list(lay.head)
    if lay.header is not None and [c[2] for c in cols] != list(range(len(lay.slots))):
        head[lay.header] = lay.sep.join(str(c[0]) for c in cols)
    notes: dict[int, list[str]] = {}
    for k, s in lay.notes if same else ():
        notes.setdefault(k, []).append(s)
    out = list(head)
    for k in range(n):
        out += notes.get(k, [])
        out.append(lay.sep.join(_field(cells, before, raw, s, i, k) for _, s, i in cols))
    out += notes.get(n, [])
    return "\n".join(out) + "\n"


def _field(
    cells: Mapping[str, Sequence[str]],
    before: Mapping[str, Sequence[str]] | None,
    raw: list[list[str]] | None,
    slot: str | None,
    col: int,
    k: int,
) -> str:
    """Field ``col`` (slot ``slot``) of pose ``k``: the input's as written where it is
    another column, or where the new field prints as the input's own did; else the new."""
    if raw is None or col < 0:
        return cells[slot][k]  # type: ignore[index]
    if slot is None:
        return raw[k][col]
    new = cells[slot][k]
    was = before.get(slot) if before is not None else None
    return raw[k][col] if was is not None and was[k] == new else new


def _split(line: str) -> list[str]:
    return [p.strip() for p in line.split(",")] if "," in line else line.split()


def _names(lay: Layout) -> list[str] | None:
    """The columns' names as the header wrote them (``None``: no header)."""
    if lay.header is None:
        return None
    parts = _split(lay.head[lay.header].strip())
    return parts if len(parts) == len(lay.slots) else None
