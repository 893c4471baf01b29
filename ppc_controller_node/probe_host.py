"""The probe process of one plug-in law (:mod:`ppc_controller_node.probe`):
``python -m ppc_controller_node.probe_host NAME LIMIT_S``, started by a command, never by hand
(LIMIT_S: the command's :data:`plugin.START_LIMIT_S`, which the law's start-up is watched with).

It imports the law's module, says what the law is on the pipe named by ``PUMA_PPC_PROBE_FD``,
then makes the law with each request's gains and trajectory read from its standard input, and
ends when that closes. Whatever the law prints goes to the command's standard error."""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import typing

from ppc_controller_node import plugin
from ppc_controller_node.laws import law_code, make_law, plugin_class
from ppc_controller_node.probe import ANSWER_FD, type_spec


def _plain(value: object) -> object:
    return list(value) if isinstance(value, tuple) else value


def describe(name: str) -> dict:
    """What plug-in law ``name`` is (see :mod:`ppc_controller_node.probe`)."""
    try:
        cls = plugin_class(name)
    except ValueError as err:
        return {"error": str(err)}
    gains = getattr(cls, "Gains", None)
    described = None
    if gains is not None:
        hints = typing.get_type_hints(gains)
        fields = []
        for f in dataclasses.fields(gains):
            field = {"name": f.name, "type": type_spec(hints[f.name])}
            if f.default is not dataclasses.MISSING:
                field["default"] = _plain(f.default)
            elif f.default_factory is not dataclasses.MISSING:
                field["default"] = _plain(f.default_factory())
            fields.append(field)
        described = {"name": gains.__name__, "fields": fields}
    return {"label": getattr(cls, "label", "") or cls.__name__,
            "class": f"{cls.__module__}.{cls.__qualname__}", "code": law_code(name),
            "extra": list(getattr(cls, "EXTRA", ())), "gains": described}


def made(name: str, request: dict) -> dict:
    """Whether the law can be made with the request's gains and trajectory."""
    try:
        make_law(name, request["gains"], request["trajectory"])
    except plugin.LawError as err:
        return {"error": str(err), "details": err.details}
    except ValueError as err:                 # gains its Gains refuses
        return {"error": str(err), "details": ""}
    return {"made": True}


def main() -> None:
    name, plugin.START_LIMIT_S = sys.argv[1], float(sys.argv[2])
    answers = os.fdopen(int(os.environ[ANSWER_FD]), "w", encoding="utf-8")

    def say(answer: dict) -> None:
        answers.write(json.dumps(answer) + "\n")
        answers.flush()
    plugin.ON_START_HANG.append(lambda message: say({"error": message, "details": ""}))
    say(describe(name))
    for line in sys.stdin:
        say(made(name, json.loads(line)))


if __name__ == "__main__":
    main()
