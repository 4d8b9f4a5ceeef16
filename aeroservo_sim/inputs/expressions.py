"""Safe arithmetic expressions for model files.

Model entries may be numbers or strings such as ``"-K_beta * delta0"`` or ``"radians(2.12)"``.
They are evaluated by walking the syntax tree: only numbers, the model's named parameters,
``+ - * / **``, and a few math functions are allowed; nothing is executed.

The arithmetic is in floats (IEEE doubles), so a result is always a finite real number or an
error that names the expression: ``9**9**9`` overflows at once instead of computing a
370-million-digit integer, ``(-8)**0.5`` (a complex number) and ``sqrt(-1)`` are refused, and an
integer too large for a double is refused when it is read. An expression has at most
:data:`~aeroservo_sim.inputs.limits.EXPRESSION_CHARS` characters and a syntax tree at most
:data:`~aeroservo_sim.inputs.limits.EXPRESSION_DEPTH` levels deep (checked before it is evaluated,
so 100 000 chained ``+`` or unary ``-`` never reach Python's recursion limit).
"""
import ast
import math

from . import limits

__all__ = ['evaluate']

_FUNCTIONS = {
    'radians': math.radians, 'degrees': math.degrees, 'sqrt': math.sqrt,
    'sin': math.sin, 'cos': math.cos, 'tan': math.tan, 'exp': math.exp, 'abs': abs,
}
_CONSTANTS = {'pi': math.pi}


def _g(x):
    """A number as shown in a message (a negative one in parentheses)."""
    return f'({x:g})' if x < 0 else f'{x:g}'


def _power(a, b):
    if a < 0 and b != math.floor(b):
        raise ValueError(f'{_g(a)} ** {_g(b)} is not a real number (a negative base to a '
                         'fractional power)')
    if a == 0 and b < 0:
        raise ValueError(f'{_g(a)} ** {_g(b)} divides by zero')
    return a ** b


def _divide(a, b):
    if b == 0:
        raise ValueError(f'{_g(a)} / 0 divides by zero')
    return a / b


_BINARY = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
    ast.Div: _divide, ast.Pow: _power,
}
_SYMBOL = {ast.Add: '+', ast.Sub: '-', ast.Mult: '*', ast.Div: '/', ast.Pow: '**'}


def evaluate(value, names):
    """Evaluate a number or an arithmetic expression string.

    Parameters
    ----------
    value : int, float or str
        The entry from the model file.
    names : dict
        Named parameters that the expression may use.

    Returns
    -------
    float
        Finite.

    Raises
    ------
    ValueError
        If the expression uses anything but numbers, known names, arithmetic and the allowed
        functions (radians, degrees, sqrt, sin, cos, tan, exp, abs), is not a number, is too
        long or too deeply nested, or its value (or a step of it) is not a finite real number.
    """
    if isinstance(value, bool):
        raise ValueError(f'expected a number, got {value!r}')
    if isinstance(value, (int, float)):
        return _float(value)
    if not isinstance(value, str):
        raise ValueError(f'expected a number or an expression string, got {type(value).__name__}')
    text = value.strip()
    if len(text) > limits.EXPRESSION_CHARS:
        raise ValueError(f'the expression has {len(text)} characters; at most '
                         f'{limits.EXPRESSION_CHARS} are allowed')
    try:
        tree = ast.parse(text, mode='eval')
    except SyntaxError:
        raise ValueError(f'cannot parse expression {_short(value)!r}') from None
    except (RecursionError, MemoryError, ValueError):
        raise ValueError(f'expression {_short(value)!r} is too deeply nested') from None
    _check_depth(tree.body, value)
    result = _eval(tree.body, names, value)
    if not math.isfinite(result):
        raise ValueError(f'{_short(value)!r} is not finite ({result})')
    return result


def _short(text):
    return text if len(text) <= 60 else text[:57] + '...'


def _float(x):
    try:
        return float(x)
    except OverflowError:
        raise ValueError(f'the number {str(x)[:20]}... is too large (beyond 1.8e308)') from None


def _check_depth(root, text):
    """Refuse a syntax tree deeper than ``EXPRESSION_DEPTH`` (iterative: no recursion)."""
    stack = [(root, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > limits.EXPRESSION_DEPTH:
            raise ValueError(f'expression {_short(text)!r} is nested more than '
                             f'{limits.EXPRESSION_DEPTH} levels deep')
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))


def _eval(node, names, text):
    """Evaluate a checked syntax tree (its depth is bounded, so recursion is safe)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        return _float(node.value)
    if isinstance(node, ast.Name):
        if node.id in names:
            return float(names[node.id])
        if node.id in _CONSTANTS:
            return _CONSTANTS[node.id]
        raise ValueError(f'unknown name {node.id!r} in {_short(text)!r}; '
                         f'known parameters: {sorted(names)}')
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        operand = _eval(node.operand, names, text)
        return -operand if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        a = _eval(node.left, names, text)
        b = _eval(node.right, names, text)
        try:
            result = _BINARY[type(node.op)](a, b)
        except OverflowError:
            result = math.inf
        except ValueError as exc:
            raise ValueError(f'{exc} in {_short(text)!r}') from None
        if isinstance(result, complex) or not math.isfinite(result):
            raise ValueError(f'{_g(a)} {_SYMBOL[type(node.op)]} {_g(b)} in {_short(text)!r} is '
                             'not a finite real number (beyond 1.8e308)')
        return result
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
            and node.func.id in _FUNCTIONS and len(node.args) == 1 and not node.keywords:
        x = _eval(node.args[0], names, text)
        try:
            result = _FUNCTIONS[node.func.id](x)
        except (ValueError, OverflowError):
            result = math.nan
        if not math.isfinite(result):
            raise ValueError(f'{node.func.id}({x:g}) in {_short(text)!r} is not a finite real '
                             'number (outside the domain of the function, or beyond 1.8e308)')
        return float(result)
    raise ValueError(f'expression {_short(text)!r} may only use numbers, parameters, '
                     f'+ - * / ** and {sorted(_FUNCTIONS)}')
