"""Safe arithmetic expressions for the additive bias: parsed once into a whitelisted program.

Grammar: numbers, the variables ``t, q1..q3, qd1..qd3, u1..u3`` and the constant ``pi``; the
operators ``+ - * / ** %`` and unary ``+ -``; calls of ``sin cos tan exp log sqrt tanh abs min
max`` with positional arguments. Anything else (attribute access, subscripts, comprehensions,
lambdas, strings, keywords, comparisons, unknown names or functions) is refused with an error
that says what and at which column. Nothing is ever passed to eval or exec: the syntax tree is
turned into a postfix program (:attr:`Expression.program`, :attr:`Expression.constants`) that
the compiled stack machine :func:`evaluate` runs, in the fault injector's kernel as in
:meth:`Expression.__call__`. A math error (log of a negative number, x / 0, overflow) never
raises inside the kernel: it gives a non-finite value, which the caller reports.
"""
from __future__ import annotations

import ast
import math

import numpy as np

from graph_common.compiling import jit_numpy_errors

VARIABLES: tuple[str, ...] = ("t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "u1", "u2", "u3")
CONSTANTS: dict[str, float] = {"pi": math.pi}
FUNCTIONS: dict[str, int | None] = {   # name -> arity (None: 2 or more)
    "sin": 1, "cos": 1, "tan": 1, "exp": 1, "log": 1, "sqrt": 1, "tanh": 1, "abs": 1,
    "min": None, "max": None,
}
# Opcodes of the postfix program: (opcode, argument) rows.
CONST, VAR, ADD, SUB, MUL, DIV, POW, MOD, NEG, POS = range(10)
_CALL = {name: 10 + i for i, name in enumerate(FUNCTIONS)}     # SIN = 10 ... MAX = 19
_BINARY = {ast.Add: ADD, ast.Sub: SUB, ast.Mult: MUL, ast.Div: DIV, ast.Pow: POW, ast.Mod: MOD}
_UNARY = {ast.USub: NEG, ast.UAdd: POS}

Env = dict[str, float]

#: Longest expression accepted [characters] and deepest nesting of its syntax tree: a bias is
#: a formula, not a program; this also bounds the parser's recursion and the program's size.
MAX_LENGTH = 1000
MAX_DEPTH = 100


@jit_numpy_errors
def evaluate(program: np.ndarray, constants: np.ndarray, x: tuple) -> float:
    """Run a postfix ``program`` ((n, 2) int64: opcode, argument) on the variables ``x`` (the
    :data:`VARIABLES` in order) with its numeric constants; the value, non-finite on a math
    error."""
    stack = np.empty(program.shape[0] + 1)
    top = 0
    for i in range(program.shape[0]):
        op, arg = program[i, 0], program[i, 1]
        if op == CONST:
            stack[top] = constants[arg]
            top += 1
        elif op == VAR:
            stack[top] = x[arg]
            top += 1
        elif op <= MOD:
            b = stack[top - 1]
            a = stack[top - 2]
            top -= 1
            if op == ADD:
                r = a + b
            elif op == SUB:
                r = a - b
            elif op == MUL:
                r = a * b
            elif op == DIV:
                r = a / b
            elif op == POW:
                r = a ** b
            else:
                r = a % b
            stack[top - 1] = r
        elif op == NEG:
            stack[top - 1] = -stack[top - 1]
        elif op == POS:
            pass
        elif op < 18:
            a = stack[top - 1]
            if op == 10:
                r = math.sin(a)
            elif op == 11:
                r = math.cos(a)
            elif op == 12:
                r = math.tan(a)
            elif op == 13:
                r = math.exp(a)
            elif op == 14:
                r = math.log(a) if a > 0.0 else (-math.inf if a == 0.0 else math.nan)
            elif op == 15:
                r = math.sqrt(a) if a >= 0.0 else math.nan
            elif op == 16:
                r = math.tanh(a)
            else:
                r = abs(a)
            stack[top - 1] = r
        else:                              # min / max of the top ``arg`` values, first wins ties
            base = top - arg
            r = stack[base]
            for j in range(base + 1, top):
                if (op == 18 and stack[j] < r) or (op == 19 and stack[j] > r):
                    r = stack[j]
            top = base + 1
            stack[base] = r
    return stack[0]


class ExpressionError(ValueError):
    """A refused expression; the message names the problem and its column."""


def _where(text: str, node: ast.AST) -> str:
    col = getattr(node, "col_offset", 0)
    return f"at column {col + 1} (…{text[col:col + 20]!r})"


def _emit(node: ast.AST, text: str, code: list[tuple[int, int]], consts: list[float],
          depth: int = 0) -> None:
    """Append the postfix code of ``node`` (refusing anything outside the grammar)."""
    if depth > MAX_DEPTH:
        raise ExpressionError(f"expression is nested too deeply (more than {MAX_DEPTH} levels)")
    if isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ExpressionError(f"only numbers are allowed as literals, got {v!r} "
                                  f"{_where(text, node)}")
        try:
            value = float(v)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            raise ExpressionError(f"the literal {text[node.col_offset:node.end_col_offset][:24]}"
                                  f"{'…' if node.end_col_offset - node.col_offset > 24 else ''} "
                                  f"is beyond the range of a double (about 1.8e308) "
                                  f"{_where(text, node)}")
        consts.append(value)
        code.append((CONST, len(consts) - 1))
    elif isinstance(node, ast.Name):
        name = node.id
        if name in CONSTANTS:
            consts.append(CONSTANTS[name])
            code.append((CONST, len(consts) - 1))
        elif name in VARIABLES:
            code.append((VAR, VARIABLES.index(name)))
        else:
            raise ExpressionError(f"unknown name {name!r} {_where(text, node)}; allowed: "
                                  f"{', '.join(VARIABLES + tuple(CONSTANTS))}")
    elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        _emit(node.left, text, code, consts, depth + 1)
        _emit(node.right, text, code, consts, depth + 1)
        code.append((_BINARY[type(node.op)], 0))
    elif isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        _emit(node.operand, text, code, consts, depth + 1)
        code.append((_UNARY[type(node.op)], 0))
    elif isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            shown = node.func.id if isinstance(node.func, ast.Name) else type(node.func).__name__
            raise ExpressionError(f"call of {shown!r} is not allowed {_where(text, node)}; "
                                  f"allowed functions: {', '.join(FUNCTIONS)}")
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise ExpressionError(f"{node.func.id}() takes positional arguments only "
                                  f"{_where(text, node)}")
        arity = FUNCTIONS[node.func.id]
        n = len(node.args)
        if (arity is not None and n != arity) or (arity is None and n < 2):
            want = arity if arity is not None else "at least 2"
            raise ExpressionError(f"{node.func.id}() takes {want} argument(s), got {n} "
                                  f"{_where(text, node)}")
        for a in node.args:
            _emit(a, text, code, consts, depth + 1)
        code.append((_CALL[node.func.id], n))
    else:
        raise ExpressionError(f"{type(node).__name__} is not allowed {_where(text, node)}")




class Expression:
    """A parsed bias expression; call it with a dict of the :data:`VARIABLES`."""

    def __init__(self, text: str) -> None:
        if not isinstance(text, str) or not text.strip():
            raise ExpressionError("empty expression")
        if len(text) > MAX_LENGTH:
            raise ExpressionError(f"expression is {len(text)} characters long; at most "
                                  f"{MAX_LENGTH} are accepted")
        try:
            tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as err:
            raise ExpressionError(f"syntax error at column {err.offset}: {err.msg}") from None
        except (RecursionError, MemoryError):
            raise ExpressionError("expression is nested too deeply") from None
        self.text = text
        code: list[tuple[int, int]] = []
        consts: list[float] = []
        try:
            _emit(tree.body, text.strip(), code, consts)
        except RecursionError:
            raise ExpressionError("expression is nested too deeply") from None
        self.program = np.array(code, dtype=np.int64).reshape(-1, 2)
        self.constants = np.array(consts + [0.0])

    def __call__(self, env: Env) -> float:
        """Value of the expression for the variables in ``env`` (a missing one is NaN);
        ValueError (naming the expression) when the value is not finite."""
        x = tuple(float(env.get(name, math.nan)) for name in VARIABLES)
        value = float(evaluate(self.program, self.constants, x))
        if not math.isfinite(value):
            raise ValueError(f"expression {self.text!r} failed: value {value} at "
                             f"{dict(zip(VARIABLES, x))}")
        return value

    def __repr__(self) -> str:
        return f"Expression({self.text!r})"
