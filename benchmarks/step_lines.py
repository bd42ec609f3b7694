"""Count the lines of code that encode one control step: stage arithmetic plus the loop.

    python benchmarks/step_lines.py            # this tree
    python benchmarks/step_lines.py --layout before --root DIR   # a checkout of 11072f9

Counted: every numba-compiled function outside the QP solver (``qp_structured.py`` /
``qp_kernel.py``, the same in both layouts), plus the Python methods that compute a step's
arithmetic or run the loop (listed below per layout). Code lines only: no blank lines,
comments or docstrings. Construction (building parameters), logging and summaries are not
counted.
"""

from __future__ import annotations

import argparse
import ast
import io
import sys
import tokenize
from pathlib import Path

#: Python functions and methods (besides compiled functions) that do a step's work.
PYTHON_STEP = {
    "after": {
        "ct_pin/sim/loop.py": ["Simulation.step", "Simulation._allocate", "Simulation._control"],
        "ct_pin/sim/run.py": ["_loop", "run"],
        "ct_pin/sim/faults.py": ["FaultInjector.update", "FaultInjector._write", "rotor_health"],
        "ct_pin/plant/dynamics.py": [
            "Plant.apply_command",
            "Plant.step",
            "Plant._integrate_rk4",
            "Plant._integrate_euler",
        ],
        "ct_pin/control/allocation.py": ["_PinvBase.allocate"],
        "ct_pin/control/fuzzy.py": ["FuzzySurface.evaluate_scalar", "FuzzySurface.__call__"],
        "ct_pin/signals.py": ["object_state"],
    },
    "before": {
        "ct_pin/simulation.py": [
            "Simulation.control_step",
            "Simulation.check",
            "_run_fused",
            "run",
        ],
        "ct_pin/fused.py": ["FusedLoop.step", "FusedLoop._allocate"],
        "ct_pin/faults.py": ["FaultInjector.update", "FaultInjector.health"],
        "ct_pin/plant.py": [
            "Plant.body_wrench",
            "Plant.acceleration",
            "Plant.apply_command",
            "Plant.step",
            "Plant.integrate_held",
            "Plant.step_reference",
        ],
        "ct_pin/allocation.py": ["_PinvBase.allocate"],
        "ct_pin/fuzzy.py": [
            "FuzzySurface.evaluate_scalar",
            "FuzzySurface.__call__",
            "FuzzySurface._vector",
        ],
        "ct_pin/sensors.py": [
            "object_state",
            "FtSensors.set_faults",
            "FtSensors.true_wrenches",
            "FtSensors.true_wrenches_both",
            "FtSensors.to_world",
            "FtSensors._sensor_to_body",
            "FtSensors.measure_from_true",
        ],
        "ct_pin/reference.py": ["ReferenceModel.update", "ReferenceModel.update_reference"],
        "ct_pin/object_wrench.py": ["ObjectWrench.desired"],
        "ct_pin/drone_controller.py": [
            "DroneControllers.fl",
            "DroneControllers.step",
            "DroneControllers._filter_readings",
            "DroneControllers.step_reference",
        ],
    },
}
EXCLUDED = ("qp_structured.py", "qp_kernel.py")


def _code_lines(src: str, node: ast.AST) -> int:
    doc: set[int] = set()
    for sub in ast.walk(node):
        body = getattr(sub, "body", None)
        if (
            isinstance(sub, ast.FunctionDef | ast.ClassDef)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(getattr(body[0], "value", None), ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            doc.update(range(body[0].lineno, body[0].end_lineno + 1))
    first = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])
    lines = src.splitlines(keepends=True)[first - 1 : node.end_lineno]
    code: set[int] = set()
    skip = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
            tokenize.ENDMARKER}  # fmt: skip
    text = "".join(lines)
    try:
        toks = list(tokenize.generate_tokens(io.StringIO(text).readline))
    except (tokenize.TokenError, IndentationError):
        import textwrap

        toks = list(tokenize.generate_tokens(io.StringIO(textwrap.dedent(text)).readline))
    for tok in toks:
        if tok.type in skip:
            continue
        for ln in range(tok.start[0], tok.end[0] + 1):
            if ln + first - 1 not in doc:
                code.add(ln)
    return len(code)


def _functions(tree: ast.Module) -> dict[str, ast.FunctionDef]:
    out: dict[str, ast.FunctionDef] = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            out[node.name] = node
        elif isinstance(node, ast.ClassDef):
            for sub in node.body:
                if isinstance(sub, ast.FunctionDef):
                    out[f"{node.name}.{sub.name}"] = sub
    return out


def count(root: Path, layout: str) -> dict[str, int]:
    """Code lines per file (compiled functions + the listed Python functions)."""
    per_file: dict[str, int] = {}
    wanted = PYTHON_STEP[layout]
    for path in sorted((root / "ct_pin").rglob("*.py")):
        if path.name in EXCLUDED:
            continue
        rel = path.relative_to(root).as_posix()
        src = path.read_text()
        funcs = _functions(ast.parse(src))
        names = {
            name for name, f in funcs.items()
            if any("njit" in ast.unparse(d) for d in f.decorator_list)
        } | set(wanted.get(rel, []))  # fmt: skip
        missing = names - set(funcs)
        if missing:
            raise SystemExit(f"{rel}: no {sorted(missing)} (wrong --layout?)")
        n = sum(_code_lines(src, funcs[name]) for name in names)
        if n:
            per_file[rel] = n
    return per_file


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=str(Path(__file__).resolve().parent.parent))
    ap.add_argument("--layout", choices=sorted(PYTHON_STEP), default="after")
    args = ap.parse_args()
    per_file = count(Path(args.root), args.layout)
    for rel, n in per_file.items():
        print(f"{n:6d}  {rel}")
    print(f"{sum(per_file.values()):6d}  total")
    return 0


if __name__ == "__main__":
    sys.exit(main())
