"""Stop early with one clear line instead of carrying on: a stage with nothing to work on, and a
parallel stage started from a script that lacks the ``if __name__ == "__main__":`` guard.
"""
from __future__ import annotations

import ast
import os
import sys
from pathlib import Path

from . import paths
from .errors import PharlError


class EmptyStageInput(PharlError, RuntimeError):
    """A stage has nothing to work on; the message names the stage and the report file that says why."""


class MainGuardMissing(PharlError, RuntimeError):
    """A parallel stage was called at the top level of a script without ``if __name__ == "__main__":``."""


def shown(path: Path | str) -> str:
    """A path as an error message shows it: repository-relative inside the repository, else absolute."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(paths.REPO))
    except ValueError:
        return str(p)


def require(stage: str, n: int, why: str, report: Path | str | None = None) -> None:
    """Raise :class:`EmptyStageInput` ``"<stage>: <why>; see <report>"`` when ``n`` (what the stage
    has to work on) is 0."""
    if n == 0:
        raise EmptyStageInput(f"{stage}: {why}" + (f"; see {shown(report)}" if report is not None else ""))


def _is_main_test(test: ast.expr) -> bool:
    """``__name__ == "__main__"`` (either side)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1 and isinstance(test.ops[0], ast.Eq)):
        return False
    sides = [test.left, test.comparators[0]]
    return (any(isinstance(s, ast.Name) and s.id == "__name__" for s in sides)
            and any(isinstance(s, ast.Constant) and s.value == "__main__" for s in sides))


def inside_main_guard(source: str, line: int) -> bool:
    """Whether ``line`` of ``source`` lies inside an ``if __name__ == "__main__":`` block."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.If) and _is_main_test(node.test) and node.body:
            if node.body[0].lineno <= line <= (node.body[-1].end_lineno or node.body[-1].lineno):
                return True
    return False


def check_main_guard(stage: str, workers_field: str, depth: int = 1) -> None:
    """Raise :class:`MainGuardMissing` when ``stage`` is about to start ``spawn`` worker processes from
    the top level of a script outside ``if __name__ == "__main__":`` (each worker re-imports the script
    and would run the stage again; multiprocessing then fails with a long traceback).

    ``workers_field`` (e.g. ``"simfall.workers"``) is named as the other way out. Notebooks,
    ``python -c`` and the interactive prompt have no script file and pass.
    """
    main = sys.modules.get("__main__")
    script = getattr(main, "__file__", None)
    if not script or not str(script).endswith(".py"):
        return
    script = os.path.abspath(script)
    frame = sys._getframe(depth)               # the caller of check_main_guard, and up
    while frame is not None:
        if (frame.f_code.co_name == "<module>" and frame.f_globals is getattr(main, "__dict__", None)
                and os.path.abspath(frame.f_code.co_filename) == script):
            try:
                source = Path(script).read_text()
                guarded = inside_main_guard(source, frame.f_lineno)
            except (OSError, SyntaxError, ValueError):
                return
            if not guarded:
                raise MainGuardMissing(
                    f"{stage} runs in worker processes, which re-import {Path(script).name}: put the script's "
                    f"calls (line {frame.f_lineno}) under `if __name__ == \"__main__\":`, or set "
                    f"{workers_field} = 1")
            return
        frame = frame.f_back
