"""YAML for the interchange formats (PyYAML, the ``interchange`` extra).

OpenCV's FileStorage YAML is not plain YAML: it starts with ``%YAML:1.0``
(OpenCV ≤ 4; OpenCV 5 writes ``%YAML 1.2``) and stores matrices under the
tag ``!!opencv-matrix`` as a mapping {rows, cols, dt, data}. :func:`load`
reads both dialects into Python values, matrices as numpy arrays.
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from oitrack._extras import require

__all__ = ["yaml", "load", "read_text", "number", "integer", "matrix", "fmt_float", "opencv_matrix", "dump_plain"]

_DIRECTIVE = re.compile(r"\A\s*%YAML[: ]\s*1\.\d+[^\n]*\n")
# OpenCV's dt codes: u uchar, c schar, w ushort, s short, i int, f float, d double (a count may precede).
_DT = re.compile(r"^\s*(\d*)\s*([ucwsifdh])\s*$")


def yaml() -> ModuleType:
    return require("yaml", "interchange", "reading and writing calibration YAML (OpenCV, Kalibr, ROS)")


def read_text(path: str | os.PathLike[str], what: str) -> str:
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise OSError(f"{p}: no such {what} file") from None
    except IsADirectoryError:
        raise OSError(f"{p}: is a folder, not a {what} file") from None
    except UnicodeDecodeError:
        raise ValueError(f"{p}: not UTF-8 text: not a {what} file") from None
    except OSError as exc:
        raise OSError(f"{p}: cannot read the {what} file ({exc.strerror})") from None


def _loader() -> type:
    y = yaml()

    class OpenCVLoader(y.SafeLoader):  # type: ignore[name-defined]
        """SafeLoader that also builds ``!!opencv-matrix`` nodes (``tag:yaml.org,2002:opencv-matrix``)."""

    def construct_matrix(loader: Any, node: Any) -> NDArray[np.float64]:
        m = loader.construct_mapping(node, deep=True)
        return opencv_matrix(m, f"the matrix at line {node.start_mark.line + 1}")

    def construct_other(loader: Any, suffix: str, node: Any) -> Any:
        raise y.constructor.ConstructorError(None, None, f"unsupported tag !!{suffix}", node.start_mark)

    OpenCVLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", construct_matrix)
    OpenCVLoader.add_multi_constructor("tag:yaml.org,2002:opencv-", construct_other)
    return OpenCVLoader


def opencv_matrix(m: Any, what: str) -> NDArray[np.float64]:
    """A FileStorage matrix mapping {rows, cols, dt, data} as a (rows, cols) array."""
    if not isinstance(m, dict) or not {"rows", "cols", "data"} <= set(m):
        raise ValueError(f"{what}: an opencv-matrix needs rows, cols and data")
    rows, cols = integer(m["rows"], f"{what}: rows"), integer(m["cols"], f"{what}: cols")
    dt = str(m.get("dt", "d"))
    g = _DT.match(dt)
    if not g or g.group(1) not in ("", "1"):
        raise ValueError(f"{what}: dt {dt!r} is not a single-channel element type (u, c, w, s, i, f or d)")
    data = m["data"]
    if not isinstance(data, list):
        data = [data]
    if len(data) != rows * cols:
        raise ValueError(f"{what}: {rows}x{cols} needs {rows * cols} numbers, data has {len(data)}")
    vals = [number(x, f"{what}: data[{i}]") for i, x in enumerate(data)]
    return np.array(vals, dtype=np.float64).reshape(rows, cols)


def load(text: str, where: str) -> Any:
    """Parse YAML (plain, or OpenCV FileStorage's dialect); ValueError naming ``where`` and the line."""
    y = yaml()
    body = _DIRECTIVE.sub("", text, count=1)
    try:
        return y.load(body, Loader=_loader())  # noqa: S506 - a SafeLoader subclass
    except y.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = "" if mark is None else f" (line {mark.line + 1 + (1 if len(body) != len(text) else 0)})"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ValueError(f"{where}: not valid YAML{line}: {problem}") from None


def number(x: Any, what: str) -> float:
    """A finite float from a YAML value (OpenCV's '1.' and '1e-05' are strings to YAML 1.1 readers)."""
    if isinstance(x, bool):
        raise ValueError(f"{what} must be a number, got {x!r}")
    if isinstance(x, (int, float)):
        v = float(x)
    elif isinstance(x, str):
        try:
            v = float(x.strip())
        except ValueError:
            raise ValueError(f"{what} must be a number, got {x!r}") from None
    else:
        raise ValueError(f"{what} must be a number, got {x!r}")
    if not math.isfinite(v):
        raise ValueError(f"{what} must be finite, got {x!r}")
    return v


def integer(x: Any, what: str) -> int:
    v = number(x, what)
    if v != int(v):
        raise ValueError(f"{what} must be an integer, got {x!r}")
    return int(v)


def matrix(x: Any, shape: tuple[int, ...], what: str) -> NDArray[np.float64]:
    """A nested list or array of numbers of the given shape (-1: any length)."""
    if isinstance(x, np.ndarray):
        a = x.astype(np.float64)
    else:
        if not isinstance(x, list):
            raise ValueError(f"{what} must be a list of numbers, got {x!r}")
        def walk(v: Any, depth: int) -> Any:
            if isinstance(v, list):
                return [walk(e, depth + 1) for e in v]
            return number(v, what)

        nested = walk(x, 0)
        try:
            a = np.array(nested, dtype=np.float64)
        except ValueError:
            raise ValueError(f"{what} is not a {'x'.join(map(str, shape))} matrix (ragged rows)") from None
    want = tuple(shape)
    if a.ndim != len(want) or any(w != -1 and w != s for w, s in zip(want, a.shape)):
        shown = "x".join("n" if s == -1 else str(s) for s in want)
        raise ValueError(f"{what} must be {shown}, got shape {'x'.join(map(str, a.shape))}")
    return a


def fmt_float(x: float) -> str:
    """The shortest text that reads back as the same double, with a '.' so YAML 1.1 readers take it as a float."""
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"cannot write the non-finite number {v}")
    r = repr(v)
    if "e" in r and "." not in r:
        m, e = r.split("e")
        r = f"{m}.e{e}" if e.startswith(("-", "+")) else f"{m}.e+{e}"
    elif "e" in r and not r.split("e")[1].startswith(("-", "+")):
        m, e = r.split("e")
        r = f"{m}e+{e}"
    return r


def dump_plain(obj: Any) -> str:
    """Plain YAML (Kalibr's, ROS's files): block mappings, leaf lists in flow style, keys in order."""
    y = yaml()

    class Dumper(y.SafeDumper):  # type: ignore[name-defined]
        pass

    def represent_float(dumper: Any, v: float) -> Any:
        return dumper.represent_scalar("tag:yaml.org,2002:float", fmt_float(v))

    Dumper.add_representer(float, represent_float)
    return str(y.dump(obj, Dumper=Dumper, default_flow_style=None, sort_keys=False, width=100))
