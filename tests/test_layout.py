"""The package's shape: layers whose imports point one way, a short top level, and old import
paths that say where they went."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "quad_mj"
LAYERS = {"sim": 0, "tasks": 1, "envs": 2, "eval": 3, "rl": 4, "viz": 5, "deploy": 5, "cli": 6}
"""Each subpackage's rank: a module may import its own layer and those below (a lower rank)."""
FACE = {"__init__", "_moved", "suite"}
"""The package's public face (the package itself, its old-path messages and the dm_control
suite's public name), which may import any layer to re-export it."""


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path, module: str) -> set[str]:
    """Every quad_mj module ``path`` imports, at its top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("quad_mj")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:                      # relative: resolve against this module's package
                base = ".".join(module.split(".")[:-node.level] + ([base] if base else []))
            if base.startswith("quad_mj"):
                found |= {f"{base}.{a.name}" if base == "quad_mj" else base for a in node.names}
    return found


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        yield path, ".".join(parts)


def test_imports_point_down_the_layers():
    wrong = []
    for path, module in _modules():
        layer = _layer(module)
        if layer in FACE or module == "quad_mj":
            continue
        for target in _imports(path, module):
            other = _layer(target)
            if other in FACE and target != "quad_mj":
                wrong.append(f"{module} imports {target} (the package's face)")
            elif other in LAYERS and LAYERS[other] > LAYERS[layer]:
                wrong.append(f"{module} ({layer}) imports {target} ({other}), a layer above it")
            elif other in LAYERS and LAYERS[other] == LAYERS[layer] and other != layer:
                wrong.append(f"{module} ({layer}) imports {target} ({other}), a sibling layer")
    assert not wrong, "\n".join(wrong)


def test_every_subpackage_has_a_layer_and_the_top_level_is_short():
    top = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert len(top) <= 8, top
    packages = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    assert set(packages) <= set(LAYERS), f"subpackages without a layer: {set(packages) - set(LAYERS)}"
    assert set(top) <= FACE, top


def test_no_module_outside_the_face_imports_the_package_root():
    """``from quad_mj import X`` from inside a layer would run the whole face (and the gymnasium
    registration) first: layers import each other by full module path."""
    offenders = [module for path, module in _modules() if _layer(module) in LAYERS
                 and any(t.startswith("quad_mj.") and _layer(t) == "__init__" and t.split(".")[1] not in LAYERS
                         for t in _imports(path, module))]
    assert not offenders, offenders


@pytest.mark.parametrize("old, new", [("quad_mj.physics", "quad_mj.sim.physics"),
                                      ("quad_mj.evaluation", "quad_mj.eval.evaluation"),
                                      ("quad_mj.sim2real", "quad_mj.tasks.sim2real"),
                                      ("quad_mj.viz.recording", "quad_mj.eval.recording")])
def test_a_moved_module_names_its_new_path(old, new):
    importlib.import_module("quad_mj")
    with pytest.raises(ImportError, match=new.replace(".", r"\.")) as err:
        importlib.import_module(old)
    assert err.value.name == old
    importlib.import_module(new)           # and the new path works


def test_a_moved_module_as_an_attribute_names_its_new_path():
    import quad_mj
    with pytest.raises(AttributeError, match=r"quad_mj\.sim\.mixer"):
        quad_mj.mixer  # noqa: B018
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        quad_mj.nonsense  # noqa: B018


def test_a_removed_module_says_where_its_code_went():
    with pytest.raises(ImportError, match="benchmarks/reference_learners.py"):
        importlib.import_module("quad_mj.rl.reference")
    with pytest.raises(ImportError, match="tests/reference_ode.py"):
        importlib.import_module("quad_mj.reference_ode")


def test_a_stale_file_of_the_old_layout_is_not_imported(tmp_path):
    """An upgrade over an old install can leave quad_mj/physics.py on disk: the old path still
    gets the message, not the stale module."""
    code = ("import sys, pathlib, quad_mj; stale = pathlib.Path(sys.argv[1]) / 'physics.py'; "
            "stale.write_text('raise SystemExit(3)'); quad_mj.__path__.append(sys.argv[1])\n"
            "try:\n    import quad_mj.physics\nexcept ImportError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "quad_mj.sim.physics" in out.stdout


def test_the_public_names_keep_working():
    import gymnasium as gym

    import quad_mj
    from quad_mj import suite
    assert quad_mj.Simulator.__module__ == "quad_mj.sim.physics"
    assert callable(quad_mj.make_torchrl_env) and callable(suite.load)
    assert quad_mj.suite is suite
    assert {"quad_mj/Hover-v0", "quad_mj/Pitch-v0", "quad_mj/Goal3D-v0"} <= set(gym.registry)
    assert quad_mj.tasks.get_task("pitch") is quad_mj.PITCH
