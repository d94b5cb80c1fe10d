"""The house's import rules, read from the source: no import circle between modules, and
imports run downhill only, uav_timewindow_env <- baselines <- agents; inside baselines
optimizers and runs (side by side, neither importing the other) <- planning <- paper <- the
package's own modules (its ``__init__`` and the ``planner`` entry point), and inside agents
acting <- training <- measuring <- cli. Every import counts, also those inside a function
(a lazy import that closes a circle is still a circle). Each module imports in a fresh
process, and the env package's modules never import torch, SB3 or matplotlib."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("uav_timewindow_env", "baselines", "agents")
# the floor of each package and of each room in it: a module imports from its own room and
# from rooms on lower floors; two rooms on one floor import nothing from each other
FLOORS = {"uav_timewindow_env": 0,
          "baselines.optimizers": 1, "baselines.runs": 1, "baselines.planning": 2,
          "baselines.paper": 3, "baselines": 4,
          "agents.acting": 5, "agents.training": 6, "agents.measuring": 7, "agents.cli": 8,
          "agents": 8}
# modules whose import needs an optional extra that the main venv may lack
OPTIONAL = {"agents.training.rllib_env": ("ray", "tree"),
            "agents.training.rllib_obs_filter": ("ray", "tree"),
            "agents.training.rllib_batched": ("ray", "tree"),
            "agents.training.rllib_learner_batch": ("ray", "tree"),
            "agents.training.rllib_reward_norm": ("ray", "tree"),
            "agents.training.torchrl_env": ("tensordict", "torchrl"),
            "agents.training.torchrl_obs_norm": ("tensordict", "torchrl"),
            "agents.training.torchrl_return_scaling": ("tensordict", "torchrl"),
            "agents.training.benchmarl_task": ("benchmarl", "tensordict", "torchrl")}


def module_files() -> dict[str, Path]:
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports anywhere in its file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # ``from pkg import sub`` imports the module pkg.sub; ``from pkg import name``
            # reads pkg itself
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod
                       for a in node.names]
        else:
            continue
        for target in targets:
            if target in known and target != name:
                out.add(target)
    return out


def room(name: str) -> str:
    """The longest entry of FLOORS that ``name`` is or lies under."""
    return max((k for k in FLOORS if name == k or name.startswith(k + ".")), key=len)


def floor(name: str) -> int:
    """The floor of ``name``'s room."""
    return FLOORS[room(name)]


def test_floors_of_parts():
    assert floor("uav_timewindow_env.core") == 0
    assert floor("baselines.optimizers.ga_kernels") == floor("baselines.runs.sweep") == 1
    assert room("baselines.optimizers.ga_kernels") != room("baselines.runs.sweep")
    assert floor("baselines.planning.problem") == 2 < floor("baselines.paper.experiment") == 3
    assert floor("baselines.planner") == floor("baselines") == 4
    assert floor("agents.acting.episodes") == 5 < floor("agents.training.ppo") == 6
    assert floor("agents.measuring.evaluate") == 7 < floor("agents.cli") == 8


def graph() -> dict[str, set[str]]:
    files = module_files()
    return {name: imports_of(name, path, set(files)) for name, path in files.items()}


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt):], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_graph_reader_sees_relative_lazy_and_package_imports():
    edges = graph()
    assert "agents.acting.episodes" in edges["agents.measuring.evaluate"]  # relative, top
    assert "agents.acting.ppo_agent" in edges["agents.measuring.evaluate"]  # lazy
    assert "agents.training.ppo_checkpoint" in edges["agents.training.ppo"]  # from . import x
    assert "baselines.paper.experiment" in edges["agents.cli.reproduce"]  # absolute, lazy


def test_cycle_finder_finds_a_planted_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle():
    assert find_cycle(graph()) is None


def not_downhill(edges: dict[str, set[str]]) -> list[str]:
    """Every import ``a -> b`` of ``edges`` that leaves ``a``'s room for a room not on a
    lower floor."""
    return [f"{a} -> {b}" for a, targets in sorted(edges.items()) for b in sorted(targets)
            if room(b) != room(a) and floor(b) >= floor(a)]


def test_the_floor_check_flags_planted_imports():
    planted = {
        "baselines.optimizers.gwo": {"baselines.planning.problem",  # up a floor
                                     "baselines.optimizers.base"},  # own room
        "baselines.runs.sweep": {"baselines.optimizers.minimize"},  # beside, other room
        "baselines.planning.planner": {"baselines"},  # the package's own modules: above
        "baselines.paper.experiment": {"baselines.runs.sweep",  # down
                                       "baselines.planning.planner"},
        "uav_timewindow_env.core": {"baselines.runs.sweep"},
    }
    assert not_downhill(planted) == [
        "baselines.optimizers.gwo -> baselines.planning.problem",
        "baselines.planning.planner -> baselines",
        "baselines.runs.sweep -> baselines.optimizers.minimize",
        "uav_timewindow_env.core -> baselines.runs.sweep",
    ]


def test_imports_run_downhill():
    assert not_downhill(graph()) == []


def test_every_module_imports_and_the_env_stays_light():
    names = sorted(module_files())
    code = (
        "import importlib, json, sys\n"
        f"names = {names!r}\n"
        "failed = {}\n"
        "for n in names:\n"
        "    try:\n"
        "        importlib.import_module(n)\n"
        "    except ModuleNotFoundError as e:\n"
        "        failed[n] = e.name\n"
        "print(json.dumps(failed))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True)
    failed = __import__("json").loads(out.stdout.strip().splitlines()[-1])
    for name, missing in failed.items():
        assert missing.split(".")[0] in OPTIONAL.get(name, ()), (name, missing)
    env_only = [n for n in names if n.startswith("uav_timewindow_env")]
    code = (
        "import importlib, sys\n"
        f"for n in {env_only!r}: importlib.import_module(n)\n"
        "print([m for m in ('torch', 'stable_baselines3', 'matplotlib') if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("name", ["agents", "agents.acting", "agents.training",
                                  "agents.measuring", "agents.cli"])
def test_agents_parts_import_without_torch(name):
    code = (f"import sys, {name}\n"
            "print([m for m in ('torch', 'stable_baselines3', 'ray') if m in sys.modules])\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
