"""What runs on a robot never imports the lab, and no monitor reads the simulator's truth.

Walks every module under team/ and agents/ (imports anywhere in the file, inside functions
too) with `ast`, so that a lazy import cannot hide.
"""

from __future__ import annotations

import ast
from pathlib import Path

from team.config import REPO_ROOT

#: The monitors: they see what a real robot would see, nothing of the simulator (DESIGN §1).
MONITORS = ("wide_view", "local_view", "perception", "relations", "situation")
#: The one module allowed to reach the lab: the CLI's lazy dispatch of train/tune/eval/bench.
DISPATCH = Path("team/cli.py")


def _modules(*roots: str) -> list[Path]:
    return sorted(p for root in roots for p in (REPO_ROOT / root).rglob("*.py"))


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and node.value.startswith("lab.")
            and ":" in node.value
        ):
            names.add(node.value.split(":")[0])  # import_object("lab.x:f") by name
    return names


def _is_lab(name: str) -> bool:
    return name == "lab" or name.startswith("lab.")


def test_nothing_under_team_or_agents_imports_the_lab_but_the_cli() -> None:
    offenders = {
        str(path.relative_to(REPO_ROOT)): sorted(n for n in _imports(path) if _is_lab(n))
        for path in _modules("team", "agents")
        if path.relative_to(REPO_ROOT) != DISPATCH
    }
    assert {k: v for k, v in offenders.items() if v} == {}
    assert any(_is_lab(n) for n in _imports(REPO_ROOT / DISPATCH)), "the CLI dispatches to lab"


def test_no_monitor_imports_the_simulator_or_reads_its_truth() -> None:
    offenders: dict[str, list[str]] = {}
    for path in _modules(*(f"agents/{m}" for m in MONITORS)):
        found = sorted(n for n in _imports(path) if n.startswith("agents.worker_sim"))
        text = path.read_text()
        if "SIM_TRUTH" in text or "sim/truth" in text:
            found.append("P/sim/truth")
        if found:
            offenders[str(path.relative_to(REPO_ROOT))] = found
    assert offenders == {}


def test_the_walk_sees_lazy_imports(tmp_path: Path) -> None:
    # The check must be able to fail: an import inside a function is found.
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from lab.eval import roi\n    import lab.seeds\n")
    assert {"lab.eval", "lab.eval.roi", "lab.seeds"} <= _imports(probe)
