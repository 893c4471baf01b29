"""Every public function of the kernels documents each of its parameters (numpydoc style)."""
from __future__ import annotations

import inspect

import pytest

from fault_injector_node import faults
from ppc_controller_node import ppc
from puma_sim_node import model, plant

MODULES = [model, plant, ppc, faults]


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
    else:   # one-line plumbing docstrings: every parameter must at least be named
        missing = [p for p in params if p not in doc]
        assert not missing, f"{qualname}: parameters not documented: {missing}"


def test_each_kernel_module_opens_with_a_symbol_table_or_equation():
    for mod in (model, plant, ppc, faults):
        doc = mod.__doc__ or ""
        assert "symbol" in doc and "=====" in doc, mod.__name__
