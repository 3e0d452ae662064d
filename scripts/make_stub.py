"""Write python/oitrack/_core.pyi, the typing stub of the C++ module, with
pybind11-stubgen (pinned in the Makefile). ``--check``: exit 1 and show the
difference when the committed stub is not what the built module gives.

    python scripts/make_stub.py [--check]
"""
from __future__ import annotations

import argparse
import difflib
import re
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STUB = REPO / "python" / "oitrack" / "_core.pyi"


def _for_type_checkers(text: str) -> str:
    """Two rewrites so that mypy reads the stub as the module behaves: the
    members of the native enums (``OK: typing.ClassVar[PoseStatus]``) become
    ``OK = ...`` (a member, by the typing spec), and the ``__hash__ = None`` of
    the records (unhashable: they have ``__eq__``) is declared without an
    assignment that mypy takes for a clash with ``object.__hash__``."""
    out: list[str] = []
    enum_class: str | None = None
    for line in text.splitlines(keepends=True):
        m = re.match(r"class (\w+)\(enum\.\w+\):", line)
        if m:
            enum_class = m.group(1)
        elif line.startswith("class ") or (line.strip() and not line.startswith(" ")):
            enum_class = None
        if enum_class is not None:
            line = re.sub(rf"^(    \w+): typing\.ClassVar\[{enum_class}\]$", r"\1 = ...", line)
        line = line.replace("__hash__: typing.ClassVar[None] = None",
                            "__hash__: typing.ClassVar[None]  # type: ignore[assignment]")
        out.append(line)
    return "".join(out)


def generate() -> str:
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pybind11_stubgen", "oitrack._core", "-o", tmp,
                        "--numpy-array-use-type-var", "--exit-code"], check=True, cwd=REPO)
        return _for_type_checkers((Path(tmp) / "oitrack" / "_core.pyi").read_text(encoding="utf-8"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the committed stub instead of writing it")
    args = ap.parse_args()
    text = generate()
    if args.check:
        old = STUB.read_text(encoding="utf-8") if STUB.exists() else ""
        if old != text:
            sys.stdout.writelines(difflib.unified_diff(old.splitlines(True), text.splitlines(True),
                                                       "committed _core.pyi", "generated"))
            print("python/oitrack/_core.pyi is stale: run `make stubs` and commit it", file=sys.stderr)
            return 1
        return 0
    STUB.write_text(text, encoding="utf-8")
    print(f"wrote {STUB.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
