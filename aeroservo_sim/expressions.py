"""Safe arithmetic expressions for model files.

Model entries may be numbers or strings such as ``"-K_beta * delta0"`` or ``"radians(2.12)"``.
They are evaluated by walking the syntax tree: only numbers, the model's named parameters,
``+ - * / **``, and a few math functions are allowed; nothing is executed.
"""
import ast
import math

__all__ = ['evaluate']

_FUNCTIONS = {
    'radians': math.radians, 'degrees': math.degrees, 'sqrt': math.sqrt,
    'sin': math.sin, 'cos': math.cos, 'tan': math.tan, 'exp': math.exp, 'abs': abs,
}
_CONSTANTS = {'pi': math.pi}
_BINARY = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b,
}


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

    Raises
    ------
    ValueError
        If the expression uses anything but numbers, known names, arithmetic and the allowed
        functions (radians, degrees, sqrt, sin, cos, tan, exp, abs), or is not a number.
    """
    if isinstance(value, bool):
        raise ValueError(f'expected a number, got {value!r}')
    if isinstance(value, (int, float)):
        return float(value)
    if not isinstance(value, str):
        raise ValueError(f'expected a number or an expression string, got {type(value).__name__}')
    try:
        tree = ast.parse(value.strip(), mode='eval')
    except SyntaxError:
        raise ValueError(f'cannot parse expression {value!r}') from None
    return float(_eval(tree.body, names, value))


def _eval(node, names, text):
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        return node.value
    if isinstance(node, ast.Name):
        if node.id in names:
            return names[node.id]
        if node.id in _CONSTANTS:
            return _CONSTANTS[node.id]
        raise ValueError(f'unknown name {node.id!r} in {text!r}; '
                         f'known parameters: {sorted(names)}')
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        operand = _eval(node.operand, names, text)
        return -operand if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        return _BINARY[type(node.op)](_eval(node.left, names, text),
                                      _eval(node.right, names, text))
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
            and node.func.id in _FUNCTIONS and len(node.args) == 1 and not node.keywords:
        return _FUNCTIONS[node.func.id](_eval(node.args[0], names, text))
    raise ValueError(f'expression {text!r} may only use numbers, parameters, + - * / ** '
                     f'and {sorted(_FUNCTIONS)}')
