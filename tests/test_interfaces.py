"""The interface packages the wheels lack, built at set-up (graph_common/interfaces/build.py)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from graph_common.interfaces import build

#: The type hash of ROS 2 Jazzy's tf2_msgs/msg/TFMessage (its interface description, RIHS01).
JAZZY_TFMESSAGE = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def test_tf2_msgs_is_built_into_the_environment_as_jazzy_has_it():
    """After set-up, a process with nothing sourced imports tf2_msgs, serializes a TFMessage,
    and the installed type's hash is Jazzy's (so it talks to any Jazzy node's /tf)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "CMAKE_"))}
    code = ("from tf2_msgs.msg import TFMessage; from tf2_msgs.srv import FrameGraph; "
            "from puma_ppc_msgs.msg import ControllerDiagnostics; "
            "from rclpy.serialization import serialize_message; "
            "print(len(serialize_message(TFMessage())))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "8", out.stderr
    desc = json.loads((Path(sys.prefix) / "share/tf2_msgs/msg/TFMessage.json").read_text())
    hashes = {t["type_name"]: t["hash_string"] for t in desc["type_hashes"]}
    assert hashes["tf2_msgs/msg/TFMessage"] == JAZZY_TFMESSAGE


def test_a_second_build_is_a_no_op(capsys):
    assert build.up_to_date(Path(sys.prefix))
    assert build.main([]) == 0
    assert capsys.readouterr().out.startswith("interfaces: tf2_msgs, puma_ppc_msgs up to date in ")


def test_another_source_or_prefix_is_not_up_to_date(tmp_path, monkeypatch):
    assert not build.up_to_date(tmp_path)                          # nothing built there
    stamp = build.stamp_path(tmp_path)
    stamp.parent.mkdir(parents=True)
    stamp.write_text(build.fingerprint() + "\n")
    assert build.up_to_date(tmp_path)
    monkeypatch.setattr(build, "TOOLCHAIN", (*build.TOOLCHAIN, "ros-tf2-msgs-tool-of-tomorrow"))
    assert not build.up_to_date(tmp_path)                         # a toolchain change


def test_a_machine_without_the_build_tools_is_told_what_to_install(tmp_path):
    """No CMake, no C or C++ compiler on PATH: one line naming each and how to install it,
    exit 1, nothing built (the stamp is not written)."""
    bare = tmp_path / "bin"
    bare.mkdir()
    env = {**os.environ, "PATH": str(bare)}
    env.pop("CC", None)
    env.pop("CXX", None)
    out = subprocess.run([sys.executable, "-m", "graph_common.interfaces.build", "--prefix",
                          str(tmp_path / "prefix"), "--force"], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 1 and out.stdout == "", out
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    for need in ("CMake (apt-get install cmake)", "a C compiler (apt-get install gcc)",
                 "a C++ compiler (apt-get install g++)"):
        assert need in lines[0], lines
    assert not build.stamp_path(tmp_path / "prefix").exists()


def test_missing_python_headers_are_named(monkeypatch, tmp_path):
    monkeypatch.setattr(build.sysconfig, "get_paths", lambda: {"include": str(tmp_path)})
    problem = build.missing_tools()
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    assert problem is not None and f"the headers of Python {version}" in problem
    assert f"apt-get install python{version}-dev" in problem
