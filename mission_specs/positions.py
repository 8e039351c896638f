"""The TOML line scanner: the 1-based line of every table, key and array element of a spec's text.

Problems name a field path (`goals[1].cell`); this module finds where that path is written so
that `etgoa validate` can print `file:line: field.path: what`.
"""
from __future__ import annotations

import bisect
import re


def join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


PARENT = re.compile(r"^(.*?)(\[\d+\]|\.[^.\[\]]*)$")


def parent(path: str) -> str:
    m = PARENT.match(path)
    return m.group(1) if m else ""


class _Scanner:
    """Finds the line of every table, key and array element in *valid* TOML text.

    Keys are concrete paths in the form problems use: `world.origin.lat`, `goals[1].cell`,
    `hazards.craters[3]`, `events[1].generate[0].kind`. Arrays of tables are counted per
    parent element (so the first `[[events.generate]]` after the second `[[events]]` is
    `events[1].generate[0]`); dotted keys, inline tables and arrays spanning lines get
    entries of their own. It runs only after tomllib has accepted the text, so it can skip
    what it does not need without judging it.
    """

    def __init__(self, text: str):
        self.s = text
        self.n = len(text)
        self.i = 0
        self.newlines = [k for k, ch in enumerate(text) if ch == "\n"]
        self.lines: dict[str, int] = {}
        self.aot: dict[str, int] = {}  # concrete path of an array of tables -> elements so far

    def run(self) -> dict[str, int]:
        table = ""
        while True:
            self.skip_ws()
            if self.i >= self.n:
                return self.lines
            start = self.i
            if self.s[self.i] == "[":
                table = self.header()
            else:
                self.keyval(table)
            if self.i == start:  # never stall, whatever the text
                self.i += 1

    def mark(self, path: str, pos: int) -> None:
        if path and path not in self.lines:
            self.lines[path] = bisect.bisect_left(self.newlines, pos) + 1

    def peek(self) -> str:
        return self.s[self.i] if self.i < self.n else ""

    def skip_ws(self, newlines: bool = True) -> None:
        while self.i < self.n:
            c = self.s[self.i]
            if c in " \t\r" or (newlines and c == "\n"):
                self.i += 1
            elif c == "#":
                while self.i < self.n and self.s[self.i] != "\n":
                    self.i += 1
            else:
                return

    def header(self) -> str:
        pos = self.i
        aot = self.s.startswith("[[", self.i)
        self.i += 2 if aot else 1
        keys = self.key()
        self.skip_ws(False)
        self.i += 2 if aot else 1
        path = ""
        for j, k in enumerate(keys):
            path = join(path, k)
            if aot and j == len(keys) - 1:
                idx = self.aot.get(path, 0)
                self.aot[path] = idx + 1
                self.mark(path, pos)
                path = f"{path}[{idx}]"
            elif path in self.aot:
                path = f"{path}[{self.aot[path] - 1}]"
            self.mark(path, pos)
        return path

    def keyval(self, table: str) -> None:
        pos = self.i
        path = table
        for k in self.key():
            path = join(path, k)
            self.mark(path, pos)
        self.skip_ws(False)
        if self.peek() == "=":
            self.i += 1
        self.skip_ws(False)
        self.value(path)

    def key(self) -> list[str]:
        keys = []
        while True:
            self.skip_ws(False)
            if self.peek() in ("'", '"'):
                keys.append(self.string())
            else:
                j = self.i
                while self.i < self.n and (self.s[self.i].isalnum() or self.s[self.i] in "_-"):
                    self.i += 1
                keys.append(self.s[j:self.i])
            self.skip_ws(False)
            if self.peek() != ".":
                return keys
            self.i += 1

    def string(self) -> str:
        s = self.s
        q3 = s[self.i:self.i + 3]
        if q3 in ('"""', "'''"):
            self.i += 3
            while self.i < self.n:
                if q3 == '"""' and s[self.i] == "\\":
                    self.i += 2
                    continue
                if s.startswith(q3, self.i):
                    self.i += 3
                    for _ in range(2):  # up to two more quotes still belong to the string
                        if self.peek() == q3[0]:
                            self.i += 1
                    return ""
                self.i += 1
            return ""
        q = s[self.i]
        self.i += 1
        j = self.i
        while self.i < self.n and s[self.i] != q and s[self.i] != "\n":
            if q == '"' and s[self.i] == "\\":
                self.i += 1
            self.i += 1
        out = s[j:self.i]
        self.i += 1
        return out

    def value(self, path: str) -> None:
        c = self.peek()
        if c in ("'", '"'):
            self.string()
        elif c == "[":
            self.i += 1
            idx = 0
            while self.i < self.n:
                self.skip_ws()
                if self.peek() == "]":
                    self.i += 1
                    return
                start = self.i
                self.mark(f"{path}[{idx}]", self.i)
                self.value(f"{path}[{idx}]")
                self.skip_ws()
                if self.peek() == ",":
                    self.i += 1
                idx += 1
                if self.i == start:
                    self.i += 1
        elif c == "{":
            self.i += 1
            while self.i < self.n:
                self.skip_ws()
                if self.peek() == "}":
                    self.i += 1
                    return
                if self.peek() == ",":
                    self.i += 1
                    continue
                start = self.i
                sub = path
                for k in self.key():
                    sub = join(sub, k)
                    self.mark(sub, start)
                self.skip_ws(False)
                if self.peek() == "=":
                    self.i += 1
                self.skip_ws(False)
                self.value(sub)
                if self.i == start:
                    self.i += 1
        else:  # number, boolean, date: up to the next delimiter
            while self.i < self.n and self.s[self.i] not in ",]}\n#":
                self.i += 1


def key_lines(text: str) -> dict[str, int]:
    """Field path -> 1-based line, for TOML text that tomllib accepts (best effort otherwise)."""
    sc = _Scanner(text)
    try:
        return sc.run()
    except (IndexError, ValueError):  # pragma: no cover - the scanner only sees valid TOML
        return sc.lines

