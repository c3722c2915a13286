# SPDX-License-Identifier: BSD-3-Clause
"""The launch file, read with ast.

launch/body_tracker.launch.py, read with ast (launch and launch_ros are not on PyPI here):
it compiles, starts executables the package installs, and sets only parameters the
nodes declare.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "body_tracker.launch.py"


def _calls(tree, name):
    return [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)
    ]


def _kw(call, key):
    for k in call.keywords:
        if k.arg == key:
            return k.value
    return None


def _declared_parameters(node: str) -> set:
    """Names the node declares.

    Parameters.declare / any_value, calibration_from_node's, and (the tracker) every
    setting of the schema, which it declares in a loop.
    """
    names = set()
    if node == "tracker":
        from body_tracker.settings import SETTINGS

        names |= {s.name for s in SETTINGS}
    files = [
        ROOT / "body_tracker" / "nodes" / f"{node}.py",
        ROOT / "body_tracker" / "nodes" / "common.py",
    ]
    for f in files:
        tree = ast.parse(f.read_text())
        for call in _calls(tree, "declare") + _calls(tree, "any_value"):
            if (
                call.args
                and isinstance(call.args[0], ast.Constant)
                and isinstance(call.args[0].value, str)
            ):
                names.add(call.args[0].value)
    return names


def _console_scripts() -> set:
    tree = ast.parse((ROOT / "setup.py").read_text())
    (setup,) = _calls(tree, "setup")
    entry = ast.literal_eval(_kw(setup, "entry_points"))
    return {line.split("=")[0].strip() for line in entry["console_scripts"]}


def test_the_launch_file_compiles_and_names_real_executables_and_parameters():
    text = LAUNCH.read_text()
    compile(text, str(LAUNCH), "exec")
    tree = ast.parse(text)
    assert any(
        isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
        for n in tree.body
    )
    declared_args = {c.args[0].value for c in _calls(tree, "DeclareLaunchArgument")}
    used_args = {c.args[0].value for c in _calls(tree, "LaunchConfiguration")}
    assert used_args <= declared_args, used_args - declared_args
    nodes = _calls(tree, "Node")
    executables = {_kw(n, "executable").value for n in nodes}
    assert executables == {"replay", "synchronizer", "tracker"}
    assert executables <= _console_scripts()
    for n in nodes:
        assert _kw(n, "package").value == "body_tracker"
        exe = _kw(n, "executable").value
        params = _kw(n, "parameters")
        for item in params.elts:
            if isinstance(item, ast.Dict):
                keys = {k.value for k in item.keys}
                unknown = keys - _declared_parameters(exe)
                assert not unknown, f"{exe}: undeclared parameters {unknown}"


def test_setup_installs_the_launch_file():
    tree = ast.parse((ROOT / "setup.py").read_text())
    (setup,) = _calls(tree, "setup")
    files = _kw(setup, "data_files")
    targets = [ast.unparse(t.elts[0]) for t in files.elts]
    sources = [ast.unparse(t.elts[1]) for t in files.elts]
    assert any("share/{PACKAGE}/launch" in t for t in targets), targets
    assert any("launch/*.launch.py" in s for s in sources), sources
