"""The layering the design relies on: the estimators import no MAVLink and no
I/O, and the simulator shares no code with what it is used to judge."""

import ast
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _imports(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                yield node.module or ""
            else:  # relative: resolved against the file's package
                package = list(path.relative_to(ROOT).with_suffix("").parts[:-1])
                base = package[: len(package) - (node.level - 1)]
                yield ".".join(base + ([node.module] if node.module else []))


def test_estimation_imports_only_numpy_the_samples_the_constants_and_the_wmm():
    allowed = {"numpy", "pygeomag", "mavekf.samples", "mavekf.constants"}
    bad = []
    for path in sorted((ROOT / "mavekf" / "estimation").rglob("*.py")):
        for name in _imports(path):
            top = name.split(".")[0]
            if name in allowed or top in ("numpy", "pygeomag") or name.startswith("mavekf.estimation"):
                continue
            if top != "mavekf" and (top in sys.stdlib_module_names and top not in {
                    "socket", "subprocess", "serial", "asyncio", "http", "urllib"}):
                continue
            bad.append(f"{path.relative_to(ROOT)}: {name}")
    assert bad == []


def test_constants_import_nothing_of_the_package():
    assert {n.split(".")[0] for n in _imports(ROOT / "mavekf" / "constants.py")} <= {"__future__", "math", "numpy"}


def test_sitl_never_imports_mavekf():
    bad = [f"{p.relative_to(ROOT)}: {n}" for p in sorted((ROOT / "sitl").rglob("*.py"))
           for n in _imports(p) if n.split(".")[0] == "mavekf"]
    assert bad == []
