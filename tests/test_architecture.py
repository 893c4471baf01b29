"""The import graph and the one parameter contract: properties of the tree, read from its source.

- a node package never imports ``scenarios`` (the harness sits on top of the nodes), and
  ``graph_common`` (what they all share) imports none of them;
- no module imports another package's private name (``pkg._module`` or ``from pkg.m import _x``);
- what the nodes declare is what the orchestrator writes (``schema.check_parameters``);
- the in-process backend and the offline scoring run without rclpy.
"""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from graph_common import schema

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("graph_common", "puma_sim_node", "ppc_controller_node", "fault_injector_node", "scenarios")


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module, imported names) of every import statement of ``path`` (relative ones resolved)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = path.parent.relative_to(ROOT).parts
                base = base[:len(base) - node.level + 1]
                mod = ".".join([*base, mod] if mod else base)
            out.append((mod, [a.name for a in node.names]))
    return out


def _sources() -> list[Path]:
    return [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]


def test_the_tree_is_read():
    assert len(_sources()) >= 40          # the checks below would pass vacuously on nothing


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_cross_package_import_and_no_arrow_up_to_scenarios(path):
    own = path.relative_to(ROOT).parts[0]
    for mod, names in _imports(path):
        top = mod.split(".")[0]
        if top not in PACKAGES:
            continue
        assert not (own != "scenarios" and top == "scenarios"), f"{path}: imports {mod}"
        assert not (own == "graph_common" and top != own), f"{path}: imports {mod}"
        if top == own:
            continue
        private = [p for p in mod.split(".")[1:] if p.startswith("_") and p != "__init__"]
        private += [n for n in names if n.startswith("_")]
        assert not private, f"{path}: imports private {private} of {mod}"


def test_every_built_parameter_is_declared_with_its_type_for_every_shipped_scenario():
    from fault_injector_node.sensors import node_parameter_spec as injector_spec
    from ppc_controller_node.laws import LAWS
    from ppc_controller_node.laws import parameter_spec as controller_spec
    from puma_sim_node.parameters import parameter_spec as plant_spec
    from scenarios import build
    from scenarios.config import SCENARIO_DIR, load_scenario, resolve
    specs = {"puma_sim": plant_spec(), "ppc_controller": controller_spec(),
             "fault_injector": injector_spec()}
    for f in sorted(SCENARIO_DIR.glob("*.yaml")):
        r = resolve(load_scenario(f), controllers=list(LAWS), output_dir="/tmp/unused")
        for law in LAWS:
            for node, params in build.node_parameters(r, law).items():
                for name, value in params.items():
                    default = specs[node][name][0]
                    assert type(value) is type(default), (f.name, node, name)


@pytest.mark.parametrize("values, problem", [
    ({"bogus": 1.0}, r"puma_sim\.bogus: not a parameter of puma_sim"),
    ({"substeps": 1.0}, r"puma_sim\.substeps: expected 1's type, got 1\.0"),
    ({"control_rate_hz": 5000}, r"puma_sim\.control_rate_hz: expected 5000\.0's type"),
    ({"friction": 1}, r"puma_sim\.friction: expected True's type"),
    ({"initial_position": [0.0, 0.0]}, r"puma_sim\.initial_position: expected"),
    ({"initial_position": [0, 0, 0]}, r"puma_sim\.initial_position: expected"),
])
def test_a_parameter_the_node_does_not_declare_so_is_refused(values, problem):
    from puma_sim_node.parameters import parameter_spec
    with pytest.raises(schema.SchemaError, match=problem):
        schema.check_parameters("puma_sim", parameter_spec(), values)


def test_the_builder_refuses_what_a_node_no_longer_declares(monkeypatch):
    """A node that drops or retypes a parameter stops the run before it starts (the builder
    checks against the node's declarations, not against a copy of them)."""
    from puma_sim_node import parameters
    from scenarios import build
    from scenarios.config import SCENARIO_DIR, load_scenario, resolve
    r = resolve(load_scenario(SCENARIO_DIR / "normal.yaml"), output_dir="/tmp/unused")
    spec = parameters.parameter_spec()
    monkeypatch.setattr(parameters, "parameter_spec",
                        lambda: {k: v for k, v in spec.items() if k != "max_speed_rad_s"})
    with pytest.raises(schema.SchemaError, match="puma_sim.max_speed_rad_s: not a parameter"):
        build.node_parameters(r, "ppc")
    monkeypatch.setattr(parameters, "parameter_spec",
                        lambda: {**spec, "substeps": (1.0, "retyped")})
    with pytest.raises(schema.SchemaError, match="puma_sim.substeps: expected"):
        build.node_parameters(r, "ppc")


def test_the_in_process_backend_and_the_scoring_run_without_rclpy(tmp_path):
    code = (
        "import sys\n"
        "from scenarios.config import find_scenario, load_scenario, resolve\n"
        "from scenarios.backends.inprocess import record\n"
        "from scenarios.analysis.scoring import score_file\n"
        f"r = resolve(load_scenario(find_scenario('fault')), controllers=['pid'], duration_s=0.2,"
        f" output_dir={str(tmp_path)!r})\n"
        f"record(r, 'pid', __import__('pathlib').Path({str(tmp_path / 'pid.mcap')!r}))\n"
        f"print(score_file({str(tmp_path / 'pid.mcap')!r})['samples'])\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env={**os.environ})
    assert p.returncode == 0, p.stderr
    samples, modules = p.stdout.strip().splitlines()[-2:]
    assert samples == "1000" and modules == "[]", p.stdout


def test_rclpy_internals_are_used_in_one_module_only():
    """Everything but scenarios/backends/_rclpy_internals.py goes through rclpy's public API: no
    implementation module, no private attributes of rclpy objects, no handles, no reassigned
    publish methods (the patterns are put together so that this file does not match them)."""
    import re
    banned = re.compile("|".join(["rclpy" + r"\.impl", "_time" + "_source", r"\.hand" + r"le\b",
                                  "publish" + "_raw", r"\.publish" + " = "]))
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in ROOT.rglob("*.py") if ".venv" not in p.parts
            for i, line in enumerate(p.read_text().splitlines(), 1) if banned.search(line)]
    assert hits and all(h.startswith("scenarios/backends/_rclpy_internals.py:") for h in hits), hits


def test_no_node_reads_its_clock_so_a_composed_host_may_set_the_clocks_once_per_drain():
    """The composed host sets the sim-time clocks of its nodes once per drain of the in-process
    messages (``delivery.LocalDelivery.latest``), which holds only while no callback of a node
    (the nodes, their laws and stages, the recorder) reads a node's clock: the samples' own
    stamps are their time. Any ``get_clock()``, ``.now()`` or ``Clock``-reading call in those
    packages fails this (``_rclpy_internals`` is the one module that sets the clocks)."""
    import re
    reads = re.compile(r"get_clock\(\)|\.now\(\)|clock\.now|ros_time_is_active")
    trees = [*(ROOT / pkg for pkg in ("puma_sim_node", "ppc_controller_node", "fault_injector_node",
                                      "graph_common")),
             ROOT / "scenarios" / "recording", ROOT / "scenarios" / "backends"]
    hits = [f"{p.relative_to(ROOT)}:{i}" for tree in trees for p in tree.rglob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1) if reads.search(line)]
    assert hits and all(h.startswith("scenarios/backends/_rclpy_internals.py:") for h in hits), hits


def test_status_messages_round_trip_and_a_line_that_is_not_one_is_named():
    from scenarios.backends import status as st
    for msg in (st.Ready(), st.Progress(5_000_000, 7), st.Done(),
                st.Ended("ppc_controller", "protocol", "sample t=0 not answered")):
        assert st.decode(st.encode(msg)) == msg
    for line, why in (("READY", "not JSON"), ('{"status": "go"}', "no known status"),
                      ('{"status": "progress", "t_ns": "x", "samples": 1}', "t_ns"),
                      ('{"status": "progress", "t_ns": 1}', "samples"),
                      ('{"status": "ended", "node": "a", "reason": "b", "extra": 1}', "extra"),
                      ("[1, 2]", "no known status")):
        with pytest.raises(ValueError, match=why):
            st.decode(line)


#: The commands: modules a user runs; no module of the tree imports one of them.
COMMANDS = ("scenarios.run", "scenarios.score", "scenarios.paper", "scenarios.sweep",
            "scenarios.tune", "scenarios.bench", "scenarios.bench_plant",
            "scenarios.analysis.experiments")


def _module_of(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """module -> the project's modules it imports, at its top or inside a function (each
    ``from package import module`` counted as the module)."""
    modules = {_module_of(p): p for p in _sources()}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for mod, names in _imports(path):
            deps |= {m for m in (mod, *(f"{mod}.{n}" for n in names)) if m in modules}
        graph[name] = deps - {name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (a list of modules, the first again at the end), or None."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return path[path.index(d):] + [d]
            if d not in state and (found := visit(d)):
                return found
        state[m] = 2
        path.pop()
        return None
    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_cycle_finder_finds_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_import_circle_counting_imports_inside_functions():
    """Libraries under commands, no module importing back up: a circle hidden by a function's
    local import is a circle too."""
    graph = _import_graph()
    assert len(graph) >= 40 and graph["scenarios.run"], graph.get("scenarios.run")
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_no_module_imports_a_command():
    """A command is run (``python scenarios/X.py``, a subprocess of another command), never
    imported: what two commands share is a library."""
    graph = _import_graph()
    assert set(COMMANDS) <= set(graph)
    for name, deps in graph.items():
        assert not deps & set(COMMANDS), f"{name} imports the command(s) {deps & set(COMMANDS)}"


def _compiles_a_kernel(path: Path) -> bool:
    """``path`` decorates a function with one of compiling's jit decorators (read by AST)."""
    jits = {"jit", "jit_numpy_errors", "jit_nogil", "jit_shared"}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.Call)):
            for d in (node.decorator_list if isinstance(node, ast.FunctionDef) else [node.func]):
                name = d.attr if isinstance(d, ast.Attribute) else getattr(d, "id", None)
                if name in jits:
                    return True
    return False


def test_the_kernel_cache_digest_covers_every_module_a_kernel_reaches_and_no_other():
    """The digest's files (found by text) hold every module that compiles a kernel and every
    module those import, directly or not (found here by AST, imports in functions included);
    the formats but the CDR kernels, the process helpers and the harness are not among them."""
    from graph_common.compiling import kernel_sources
    covered = {p.resolve() for p in kernel_sources()}
    graph = _import_graph()
    files = {_module_of(p): p.resolve() for p in _sources()}
    roots = [m for m, p in files.items() if _compiles_a_kernel(p) and m != "graph_common.compiling"]
    assert {"puma_sim_node.model", "puma_sim_node.plant", "ppc_controller_node.ppc",
            "fault_injector_node.faults", "scenarios.backends._loop"} <= set(roots)
    reached, todo = set(roots), list(roots)
    while todo:
        for d in graph[todo.pop()] - reached:
            reached.add(d)
            todo.append(d)
    missing = {m for m in reached if files[m] not in covered}
    assert not missing, f"kernels reach modules the digest misses: {sorted(missing)}"
    for m in ("graph_common.formats.mcap_writer", "graph_common.formats.mcap_reader",
              "graph_common.formats.mcap_recover", "graph_common.process",
              "graph_common.ros_common", "scenarios.run", "scenarios.config"):
        assert files[m] not in covered, m


def test_an_edit_of_a_formats_file_keeps_the_kernel_cache_and_an_edit_of_a_core_file_does_not(
        tmp_path):
    """The cache folder is named by the digest: an edit that keeps it loads every kernel from
    the cache (compiles nothing); one that changes it compiles afresh."""
    import shutil

    from graph_common.compiling import source_digest
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, tmp_path / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "*.yaml", "*.json"))
    before = source_digest(tmp_path)
    assert before == source_digest(ROOT)
    for kept in ("graph_common/formats/mcap_writer.py", "graph_common/process.py",
                 "scenarios/run.py", "scenarios/backends/inprocess.py"):
        with open(tmp_path / kept, "a") as f:
            f.write("\n# an edit\n")
        assert source_digest(tmp_path) == before, kept
    for changed in ("puma_sim_node/model.py", "graph_common/conventions.py",
                    "ppc_controller_node/ppc.py", "scenarios/backends/_loop.py"):
        with open(tmp_path / changed, "a") as f:
            f.write("\n# an edit\n")
        assert source_digest(tmp_path) != before, changed
        before = source_digest(tmp_path)


#: Modules with a vocabulary of their own that shares a word with Outcome: the studies' cell
#: outcomes (kept, lost, diverged) and the report's prose built from them.
_OWN_VOCABULARY = ("scenarios/analysis/studies.py", "scenarios/analysis/sections.py")


def test_how_a_run_ended_is_spelled_in_one_place():
    """Every status word (completed, diverged, failed, interrupted, incomplete) is written once,
    in conventions.Outcome; elsewhere the code names a member, so no two modules can disagree
    on a spelling or a mapping."""
    from graph_common.conventions import Outcome
    words = {o.value for o in Outcome}
    found = []
    for path in _sources():
        rel = str(path.relative_to(ROOT))
        if rel == "graph_common/conventions.py" or rel in _OWN_VOCABULARY:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and node.value in words:
                found.append(f"{rel}:{node.lineno} {node.value!r}")
    assert not found, found


def test_the_outcome_of_an_exit_code_and_of_several_runs():
    from graph_common.conventions import ExitCode, Outcome
    assert Outcome.of_exit(ExitCode.OK) is Outcome.COMPLETED
    assert Outcome.of_exit(ExitCode.DIVERGED) is Outcome.DIVERGED
    assert {Outcome.of_exit(c) for c in ExitCode if c not in (ExitCode.OK, ExitCode.DIVERGED)} \
        == {Outcome.FAILED}
    assert Outcome.of_exit(-9) is Outcome.FAILED and Outcome.of_exit(1) is Outcome.FAILED
    assert [o for o in Outcome if o.ended_by_itself] == [Outcome.COMPLETED, Outcome.DIVERGED]
    assert Outcome.overall(["completed", "diverged"]) is Outcome.COMPLETED
    assert Outcome.overall(["completed", "incomplete", "interrupted"]) is Outcome.INTERRUPTED
    assert Outcome.overall(["interrupted", "failed"]) is Outcome.FAILED
    assert f"{Outcome.FAILED}" == "failed" and json.dumps(Outcome.FAILED) == '"failed"'
    for code in ExitCode:
        assert ExitCode.of_reason(code.reason) is code
    assert ExitCode.reason_of(-15) == "-15" and ExitCode.of_reason("nope") is None


def test_the_robot_is_described_in_one_module():
    """The arm's lengths, pedestal and torque limits are numbers of puma_sim_node/robot.py
    only: the model, the inertials, the URDF, the markers and /tf import them."""
    from puma_sim_node import robot
    numbers = {abs(x) for x in (robot.A2, robot.D2, robot.D3, robot.A3, robot.D4,
                                robot.PEDESTAL_M, *robot.TORQUE_LIMITS_NM)}
    found = []
    for path in _sources():
        if path.name == "robot.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, float) \
                    and abs(node.value) in numbers:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.value}")
    assert not found, found


#: The modules that host a run or start one: each function short enough to read at once.
RUN_HOSTS = ("scenarios/run.py", "scenarios/jobs.py", "scenarios/backends/host.py",
             "scenarios/backends/composed.py", "scenarios/backends/inprocess.py",
             "scenarios/recording/recorder.py")


@pytest.mark.parametrize("rel", RUN_HOSTS)
def test_no_function_of_a_run_host_is_over_80_lines(rel):
    long = [f"{node.name} ({node.end_lineno - node.lineno + 1} lines)"
            for node in ast.walk(ast.parse((ROOT / rel).read_text()))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > 80]
    assert not long, f"{rel}: {long}"


@pytest.mark.parametrize("law", ["pid", "smpid", "logblf", "tanblf", "ppc", "ppc_deadzone",
                                 "ppc_limited", "ppc_shaped", "ppc_no_feedforward", "ctc"])
def test_a_gain_reaches_the_kernel_unchanged_by_the_graph_and_by_the_in_process_path(
        tmp_path, law):
    """A gain has four forms from the scenario file to the kernel: the YAML number, the gains
    dataclass's field, the ROS parameter ``<law>.<field>`` (the graph's path, through its
    params file) and the kernel constants' field of the same name. Every float gain, set to
    an odd value in a scenario file, arrives in the kernel's constants bit for bit and under
    its own name on both paths."""
    import dataclasses

    import yaml

    from ppc_controller_node.laws import gain_overrides, gains_class, make_gains, make_law
    from scenarios import build
    from scenarios.config import load_scenario, resolve
    defaults = gains_class(law)()

    def odd_of(name, v):   # a positive float (or tuple of them) moved to a value of many
        for s in (1.0123456789, 0.987654321):         # digits that its range allows
            if type(v) is float and v > 0:
                w = v * s
            elif type(v) is tuple and v and all(type(x) is float and x > 0 for x in v):
                w = tuple(x * s for x in v)
            else:
                return None
            try:
                make_gains(law, {name: w})
                return w
            except ValueError:
                continue
        return None
    odd = {f.name: odd_of(f.name, getattr(defaults, f.name)) for f in dataclasses.fields(defaults)}
    odd = {k: v for k, v in odd.items() if v is not None}
    assert odd, law
    scenario = tmp_path / "odd.yaml"
    scenario.write_text(yaml.safe_dump({"name": "odd", "duration_s": 0.1, "controllers": [law],
                                        "gains": {law: {k: list(v) if isinstance(v, tuple)
                                                        else v for k, v in odd.items()}}}))
    r = resolve(load_scenario(scenario), output_dir=str(tmp_path))
    in_process = make_law(law, r.gains[law]).constants
    text = build.params_file_text("ppc_controller",
                                  build.node_parameters(r, law)["ppc_controller"])
    params = yaml.safe_load(text)["ppc_controller"]["ros__parameters"]
    graph = make_law(law, make_gains(law, gain_overrides(law, params), law)).constants
    assert graph == in_process
    named = [k for k in odd if k in in_process._fields]
    assert named, f"{law}: no gain is a kernel constant of its own name"
    for k in named:
        assert getattr(in_process, k) == odd[k], k


def _local_imports_without_a_reason() -> list[str]:
    """Every import inside a function whose block of imports has no comment saying why."""
    out = []
    for path in _sources():
        src = path.read_text().splitlines()
        for fn in ast.walk(ast.parse("\n".join(src))):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if not isinstance(node, (ast.Import, ast.ImportFrom)):
                    continue
                first = node.lineno              # the block of imports it stands in
                while first > 1 and src[first - 2].strip().startswith(("import ", "from ")):
                    first -= 1
                block = src[first - 1:node.end_lineno]
                said = first > 1 and src[first - 2].strip().startswith("#")
                if not said and not any("#" in line for line in block):
                    out.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return sorted(set(out))


def test_an_import_inside_a_function_says_why_it_is_not_at_the_top():
    """Imports are at a module's top unless there is a reason (a library loaded only when it
    is used: matplotlib for a figure, optuna for a study, the live server for a live run),
    said in a comment."""
    assert _local_imports_without_a_reason() == []
