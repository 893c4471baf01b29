"""Every public function of the kernels documents each of its parameters (numpydoc style)."""
from __future__ import annotations

import inspect
import re

import pytest

from fault_injector_node import expressions, faults, sensors
from ppc_controller_node import backstepping, base, laws, logblf, pid, ppc, smpid, tanblf
from ppc_controller_node import trajectory
from graph_common import compiling, conventions, schema
from graph_common.formats import cdr
from puma_sim_node import messages, model, parameters, plant, visualization

#: every law and every core module (the ROS glue and the harness are documented elsewhere)
MODULES = [model, plant, cdr, compiling, schema, conventions, messages, parameters, base, laws,
           backstepping, pid, smpid, logblf, tanblf, ppc, trajectory, faults, expressions,
           sensors, visualization]


def _public_functions():
    for mod in MODULES:
        for name, obj in vars(mod).items():
            obj = getattr(obj, "py_func", obj)        # a compiled kernel: its Python function
            if (inspect.isfunction(obj) and not name.startswith("_")
                    and obj.__module__ == mod.__name__):
                yield f"{mod.__name__}.{name}", obj


@pytest.mark.parametrize("qualname, fn", list(_public_functions()))
def test_public_function_documents_every_parameter(qualname, fn):
    doc = inspect.getdoc(fn) or ""
    assert doc, f"{qualname} has no docstring"
    params = [p for p in inspect.signature(fn).parameters if p not in ("self", "cls")]
    if "Parameters" in doc:
        section = doc.split("Parameters", 1)[1]
        missing = [p for p in params if f"{p} :" not in section and f"{p}:" not in section]
        assert not missing, f"{qualname}: parameters not documented: {missing}"
    else:   # short docstrings: every parameter named as a word of its own (so a one-letter
        # name such as ``p`` is not found inside another word)
        missing = [p for p in params if not re.search(rf"(?<![\w.]){re.escape(p)}(?!\w)", doc)]
        assert not missing, f"{qualname}: parameters not documented: {missing}"


def test_each_kernel_module_opens_with_a_symbol_table_or_equation():
    for mod in (model, plant, ppc, faults, sensors):
        doc = mod.__doc__ or ""
        assert "symbol" in doc and "=====" in doc, mod.__name__
