"""The ``ros2msg`` definition text of a message type as rosbag2 writes it into an MCAP schema:
its installed ``.msg`` file, then each dependency once, depth first.

A type whose package the wheels lack (``tf2_msgs/msg/TFMessage``) is read from the package's
sources the project keeps (:data:`OWN_SHARE`, :mod:`graph_common.interfaces`, laid out as a
``share/``: ``<package>/msg/<Type>.msg``), searched last, so a recording's schema never depends
on whether set-up has built it.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

SEPARATOR = "=" * 80

#: The interface packages the project keeps (their sources), laid out as a ``share/``.
OWN_SHARE = Path(__file__).resolve().parents[1] / "interfaces"

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


def _msg_file(full_type: str) -> Path:
    """The installed .msg file: under $AMENT_PREFIX_PATH, the environment's share/ (wheels),
    or the project's own (:data:`OWN_SHARE`)."""
    pkg, _, name = full_type.split("/")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    shares = [Path(prefix) / "share" for prefix in prefixes + [sys.prefix]] + [OWN_SHARE]
    for share in shares:
        candidate = share / pkg / "msg" / f"{name}.msg"
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no definition of {full_type} under {[str(s) for s in shares]}")


def _dependencies(pkg: str, text: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        base = re.sub(r"\[.*?\]|<=\d+", "", line.split()[0])
        if base in _PRIMITIVES or "=" in line.split()[1:2]:
            continue
        full = base if "/" in base else f"{pkg}/{base}"
        deps.append(full.replace("/", "/msg/", 1) if full.count("/") == 1 else full)
    return deps


def message_definition(full_type: str) -> str:
    """Full ``ros2msg`` text of ``pkg/msg/Type``: its .msg, then each dependency once, depth first."""
    seen: list[str] = []

    def visit(t: str) -> None:
        for d in _dependencies(t.split("/")[0], _msg_file(t).read_text()):
            if d not in seen:
                seen.append(d)
                visit(d)

    visit(full_type)
    parts = [_msg_file(full_type).read_text()]
    for d in seen:
        parts.append(f"{SEPARATOR}\nMSG: {d.replace('/msg/', '/')}\n{_msg_file(d).read_text()}")
    return "\n".join(parts)
