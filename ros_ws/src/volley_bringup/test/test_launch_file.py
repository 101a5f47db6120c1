"""The cell graph data (cells.py), its parameter files and the launch file stay in step.

`launch` is not installable here, so cell.launch.py is checked with `ast`: it must build its
nodes from cells.cell_nodes() rather than list its own. Every NodeSpec must name an
installed package + executable and existing params files (runs after `make build` with
install/setup.bash sourced). That every yaml key is a parameter the node really declares is
checked against the running nodes in tests/test_cell_bringup.py.
"""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import pytest
import yaml

from volley_bringup import cells
from volley_bringup.orchestration import resolve_executable

pytestmark = pytest.mark.timeout(60)

PACKAGE_DIR = Path(__file__).resolve().parents[1]
LAUNCH_FILE = PACKAGE_DIR / "launch" / "cell.launch.py"
CONFIGS = sorted((PACKAGE_DIR / "config").glob("*.yaml"))
VARIANTS = list(itertools.product(cells.SCENARIOS, cells.SYNC_MODES))


def _names(tree: ast.AST) -> tuple[set[str], set[str], set[str]]:
    imported, called, defined = set(), set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported |= {f"{node.module}.{alias.name}" for alias in node.names}
        elif isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names}
        elif isinstance(node, ast.Call):
            func = node.func
            called.add(func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", ""))
        elif isinstance(node, ast.FunctionDef):
            defined.add(node.name)
    return imported, called, defined


def test_launch_file_builds_its_nodes_from_cells():
    tree = ast.parse(LAUNCH_FILE.read_text(encoding="utf-8"), filename=str(LAUNCH_FILE))
    imported, called, defined = _names(tree)
    assert "volley_bringup.cells" in imported
    assert "cell_nodes" in called
    assert "generate_launch_description" in defined
    assert {"launch_ros.actions.Node", "launch.actions.DeclareLaunchArgument"} <= imported
    # No node of its own: every Node(...) takes its package/executable/name from a spec.
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "Node":
            for kw in node.keywords:
                if kw.arg in ("package", "executable", "name"):
                    assert not isinstance(kw.value, ast.Constant), f"cell.launch.py hard-codes {kw.arg}="


def test_launch_file_is_installed():
    assert (cells.config_dir().parent / "launch" / "cell.launch.py").is_file()


@pytest.mark.parametrize("scenario, sync", VARIANTS)
def test_every_node_is_installed_with_existing_params_files(scenario, sync):
    specs = cells.cell_nodes(scenario, sync)
    assert specs, "a cell without nodes"
    labels = [spec.label for spec in specs]
    assert len(labels) == len(set(labels)), f"duplicate node names: {labels}"
    for spec in specs:
        resolve_executable(spec.package, spec.executable)  # raises naming what is missing
        assert spec.params_files, f"{spec.label}: no params file"
        for path in spec.params_files:
            assert Path(path).is_file(), f"{spec.label}: {path} missing"
            assert _applies_to(_load_params_file(path), spec), f"{path} has no section for {spec.fully_qualified_name}"


@pytest.mark.parametrize("scenario, sync", VARIANTS)
def test_only_the_sim_runs_on_wall_time(scenario, sync):
    common = cells.config_file("cell_common.yaml")
    for spec in cells.cell_nodes(scenario, sync):
        if (spec.package, spec.executable) == ("volley_sim", "air_table_sim"):
            assert common not in spec.params_files and "use_sim_time" not in spec.parameters
            assert spec.required and spec.parameters["sync_mode"] == sync
        else:
            assert spec.params_files[0] == common, f"{spec.label} does not use sim time"


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_config_files_are_ros_params_files(path):
    sections = _load_params_file(path)
    assert sections, f"{path.name} is empty"


def test_cell_common_only_sets_what_every_node_declares():
    sections = _load_params_file(cells.config_file("cell_common.yaml"))
    assert sections == {"/**": {"use_sim_time": True}}  # rclpy declares use_sim_time in every node


def test_installed_configs_are_the_source_ones():
    for path in CONFIGS:
        assert cells.config_file(path.name).read_text() == path.read_text(), f"{path.name}: run make build"


def test_overrides_and_bad_names():
    (sim,) = [
        s for s in cells.cell_nodes(overrides={"air_table_sim": {"max_sim_time": 3.0}}) if s.name == "air_table_sim"
    ]
    assert sim.parameters["max_sim_time"] == 3.0
    assert "max_sim_time" not in cells.cell_nodes()[0].parameters  # overrides do not leak
    with pytest.raises(ValueError, match="no_such_node"):
        cells.cell_nodes(overrides={"no_such_node": {"x": 1}})
    with pytest.raises(ValueError, match="unknown scenario"):
        cells.cell_nodes("no_such_scenario")
    with pytest.raises(ValueError, match="unknown sync mode"):
        cells.cell_nodes(sync="sometimes")


def _load_params_file(path) -> dict[str, dict]:
    """{node pattern: parameters} of a ROS 2 params file; asserts the standard form."""
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    assert isinstance(data, dict), f"{path}: not a mapping"
    sections = {}
    for key, body in data.items():
        assert isinstance(body, dict) and set(body) == {"ros__parameters"}, f"{path}: {key} needs only ros__parameters"
        assert isinstance(body["ros__parameters"], dict), f"{path}: {key}.ros__parameters is not a mapping"
        sections[key] = body["ros__parameters"]
    return sections


def _applies_to(sections: dict, spec) -> bool:
    fqn = spec.fully_qualified_name
    return any(
        key in ("/**", fqn, fqn.lstrip("/")) or (key.startswith("/**/") and fqn.endswith(key[3:])) for key in sections
    )
