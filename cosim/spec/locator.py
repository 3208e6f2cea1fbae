"""Line numbers for a TOML text, and the scenario error that carries them.

``tomllib`` reports no line numbers for semantic errors, so ``KeyLocator`` finds every key,
table, inline-table key and array element in the text itself; every ``ScenarioError`` reads
``file:line: message``.
"""

from __future__ import annotations

import re


class ScenarioError(ValueError):
    """A scenario problem, formatted ``<file>:<line>: <message>``."""

    def __init__(self, path: str, line: int | None, message: str):
        self.path, self.line, self.message = path, line, message
        where = f"{path}:{line}" if line else str(path)
        super().__init__(f"{where}: {message}")


def toml_syntax_error(path, text: str, exc) -> ScenarioError:
    """``tomllib``'s syntax error ``exc`` of ``text`` as a ``ScenarioError`` at its line:
    tomllib's ``(at line N, column M)``, or the last line for ``(at end of document)``."""
    msg = str(exc)
    m = re.search(r"\(at line (\d+), column \d+\)", msg)
    if m:
        line = int(m.group(1))
    else:
        line = max(1, len(text.splitlines())) if "(at end of document)" in msg else None
    msg = re.sub(r" \(at (line|end of document).*", "", msg)
    return ScenarioError(str(path), line, f"TOML syntax: {msg}")


def _strip_comment(line: str) -> str:
    """The line without a trailing ``# comment`` (quotes respected)."""
    quote = None
    i = 0
    while i < len(line):
        ch = line[i]
        if quote:
            if ch == "\\" and quote == '"':
                i += 2
                continue
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return line[:i]
        i += 1
    return line


def _dotted(text: str) -> tuple[str, ...]:
    parts = []
    for p in re.findall(r'"[^"]*"|\'[^\']*\'|[^.\s]+', text):
        parts.append(p[1:-1] if p[0] in "\"'" else p)
    return tuple(parts)


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"|\'[^\']*\'')
_KEYVAL = re.compile(
    r"""^\s*((?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'))*)\s*="""
)


class KeyLocator:
    """Maps key paths of a TOML text to their line numbers.

    ``line(("components", "motor_1", "kind"))`` is the line defining that key; the elements of
    an array are ``(..., "connections", 3)``; keys of inline tables are found as well. Falls back
    to the nearest enclosing key or table.
    """

    def __init__(self, text: str):
        self.lines: dict[tuple, int] = {}
        table: tuple = ()
        array_counts: dict[tuple, int] = {}
        open_array: tuple | None = None  # key of a multi-line array being read
        depth = 0
        count = 0
        for n, raw in enumerate(text.splitlines(), 1):
            s = _strip_comment(raw).strip()
            if not s:
                continue
            if open_array is not None:
                count = self._array_items(s, open_array, count, n)
                depth += s.count("[") - s.count("]")
                if depth <= 0:
                    open_array = None
                continue
            m = re.match(r"^\[\[\s*(.+?)\s*\]\]$", s)
            if m:
                base = _dotted(m.group(1))
                idx = array_counts.get(base, 0)
                array_counts[base] = idx + 1
                table = (*base, idx)
                self.lines.setdefault(table, n)
                self.lines.setdefault(base, n)
                continue
            m = re.match(r"^\[\s*(.+?)\s*\]$", s)
            if m:
                table = _dotted(m.group(1))
                for k in range(1, len(table) + 1):
                    self.lines.setdefault(table[:k], n)
                continue
            m = _KEYVAL.match(s)
            if not m:
                continue
            key = (*table, *_dotted(m.group(1)))
            for k in range(len(table) + 1, len(key) + 1):
                self.lines.setdefault(key[:k], n)
            value = s[m.end() :].strip()
            if value.startswith("{"):
                for im in re.finditer(r"[{,]\s*([A-Za-z0-9_\-]+|\"[^\"]*\")\s*=", value):
                    self.lines.setdefault((*key, _dotted(im.group(1))[0]), n)
            elif value.startswith("["):
                d = value.count("[") - value.count("]")
                c = self._array_items(value[1:], key, 0, n)
                if d > 0:
                    open_array, depth, count = key, d, c
        self._text_lines = text.splitlines()

    def _array_items(self, s: str, key: tuple, count: int, n: int) -> int:
        items = _STRING.findall(s)
        if not items:
            # numbers or other scalars: one per comma-separated token
            items = [t for t in re.split(r"[,\[\]]", s) if t.strip()]
        for _ in items:
            self.lines.setdefault((*key, count), n)
            count += 1
        return count

    def line(self, key: tuple) -> int | None:
        key = tuple(key)
        while key:
            if key in self.lines:
                return self.lines[key]
            key = key[:-1]
        return None
