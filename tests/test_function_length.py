"""No function much over 80 lines in aquasim/, marvis/ or bench/: a long one is split into named steps."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aquasim", "marvis", "bench")
MAX_LINES = 80


def long_functions(source: str, path: str) -> list[str]:
    """`path:line name (N lines)` for each function or method of `source` longer than MAX_LINES, counted from its
    `def` line to its last line: decorators left out, the docstring in."""
    found = []
    for node in ast.walk(ast.parse(source, path)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines = node.end_lineno - node.lineno + 1
            if lines > MAX_LINES:
                found.append((node.lineno, f"{path}:{node.lineno} {node.name} ({lines} lines)"))
    return [text for _, text in sorted(found)]


def _function(name: str, body_lines: int, decorators: int = 0, indent: str = "", docstring: bool = False) -> str:
    """A function of 1 + (2 docstring lines) + body_lines lines after its decorators."""
    head = "".join(f"{indent}@staticmethod\n" for _ in range(decorators)) + f"{indent}def {name}():\n"
    doc = f'{indent}    """Two lines\n{indent}    of docstring."""\n' if docstring else ""
    return head + doc + "".join(f"{indent}    x{i} = {i}\n" for i in range(body_lines))


def test_the_count_runs_from_the_def_line_to_the_last_line_without_decorators():
    source = "\n".join(
        [
            _function("exactly_80", 79, decorators=3),  # 83 lines with its decorators, 80 without
            "class Holder:\n" + _function("method_81", 80, indent="    "),
            _function("with_docstring_81", 78, docstring=True).replace("def ", "async def ", 1),
            "def outer_83():\n" + _function("nested_82", 81, indent="    "),
            _function("short", 3),
        ]
    )
    lines = source.splitlines()

    def def_line(name):
        return next(i for i, line in enumerate(lines, start=1) if f"def {name}()" in line)

    assert long_functions(source, "example.py") == [
        f"example.py:{def_line(name)} {name} ({name.rsplit('_', 1)[1]} lines)"
        for name in ("method_81", "with_docstring_81", "outer_83", "nested_82")
    ]


def test_no_function_is_over_80_lines():
    files = sorted(path for package in PACKAGES for path in (ROOT / package).rglob("*.py"))
    assert len(files) > 50  # the packages were found
    found = [line for path in files for line in long_functions(path.read_text(), str(path.relative_to(ROOT)))]
    assert not found, "split these into named steps:\n" + "\n".join(found)
