"""The search words of a parameter's range, shared by a sweep's ``samples`` and a study's
``search`` (pure: no Dask, no Optuna, no ROS).

A term names how one parameter (``node.param``) is drawn:

    contact_emulator.friction: {range: [0.0, 0.6]}                 # a number in [low, high]
    contact_emulator.stiffness: {range: [1.0e3, 1.0e5], log: true}  # ... uniform in log(value)
    contact_emulator.shape: {choice: [half_plane, box]}             # one of the values
    impedance_controller.stiffness: {diagonal: [100.0, 3000.0]}     # each diagonal element in
                                                                    # the range, off-diagonals 0
    impedance_controller.damping: {isotropic: [5.0, 200.0]}         # one number s: s * I
    impedance_controller.damping: {scale: [0.5, 2.0], matrix: [60.0, 10.0, 10.0, 40.0]}  # s * M
    impedance_controller.stiffness: {elements: [[100, 3000], 0.0, 0.0, [100, 3000]]}
                                                                    # element by element: a
                                                                    # range or a fixed number

``log: true`` puts every range of the term on a log scale (its bounds must then be > 0). A
matrix is the parameter's flat row-major list (a 2x2 one: 4 numbers). A term's draws are its
dimensions (:class:`Dimension`), named ``KEY`` for one number, ``KEY[i]`` for a diagonal's
or an element's index ``i`` (of the flat list) and ``KEY*`` for a scale or an isotropic
number; :meth:`Term.value` turns the dimensions' numbers into the parameter's value.

    >>> t = parse_term('search', 'impedance_controller.stiffness', {'diagonal': [100.0, 3000.0]})
    >>> [d.name for d in t.dimensions]
    ['impedance_controller.stiffness[0]', 'impedance_controller.stiffness[3]']
    >>> t.value({'impedance_controller.stiffness[0]': 200.0, 'impedance_controller.stiffness[3]': 400.0})
    [200.0, 0.0, 0.0, 400.0]
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError

__all__ = ['MATRIX_WORDS', 'WORDS', 'Dimension', 'Term', 'bounds', 'corners', 'param_spec', 'parse_term', 'sample']

MATRIX_WORDS = ('diagonal', 'isotropic', 'scale', 'elements')
WORDS = ('range', 'choice') + MATRIX_WORDS


@dataclass(frozen=True)
class Dimension:
    """One number (or choice) drawn: ``low``..``high`` (log scale if ``log``), or one of
    ``choices`` (then low and high are None)."""

    name: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple | None = None


@dataclass(frozen=True)
class Term:
    """How one parameter is drawn: its key, the word, the dimensions, and for a matrix the
    flat template (``scale``: the fixed matrix; ``elements``: the fixed numbers, None where
    a dimension goes)."""

    key: str
    word: str
    dimensions: tuple[Dimension, ...]
    length: int = 0
    template: tuple | None = None

    def value(self, numbers: Mapping[str, Any]) -> Any:
        """The parameter's value from its dimensions' numbers ({dimension name: number})."""
        if self.word in ('range', 'choice'):
            return numbers[self.key]
        if self.word == 'diagonal':
            n = _side(self.length)
            out = [0.0] * self.length
            for i in range(n):
                out[i * n + i] = float(numbers[f'{self.key}[{i * n + i}]'])
            return out
        if self.word == 'elements':
            return [float(numbers[f'{self.key}[{i}]']) if fixed is None else float(fixed)
                    for i, fixed in enumerate(self.template)]
        s = float(numbers[f'{self.key}*'])
        if self.word == 'isotropic':
            n = _side(self.length)
            return [s if i % (n + 1) == 0 else 0.0 for i in range(self.length)]
        if self.word == 'scale':
            return [s * float(m) for m in self.template]
        raise AssertionError(self.word)   # pragma: no cover


def _side(length: int) -> int:
    return math.isqrt(length)


def param_spec(key: str) -> cfg.ParamSpec:
    """The schema's entry of ``node.param`` (Robot2RError naming the key if none)."""
    from robot_2r.sweep.spec import parse_key
    node, name = parse_key(key)
    return next(s for s in cfg.SCHEMA[node] if s.name == name)


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise Robot2RError(f'{where}: expected a number, got {value!r}')
    return float(value)


def bounds(where: str, value: Any, log: bool = False) -> tuple[float, float]:
    """``[low, high]`` checked: two finite numbers, low <= high, low > 0 on a log scale."""
    if not isinstance(value, list) or len(value) != 2:
        raise Robot2RError(f'{where}: expected [low, high], got {value!r}')
    low, high = (_number(where, v) for v in value)
    if not low <= high:
        raise Robot2RError(f'{where}: low must be <= high, got [{low!r}, {high!r}]')
    if log and low <= 0:
        raise Robot2RError(f'{where}: a log scale needs low > 0, got {low!r}')
    return low, high


def parse_term(section: str, key: str, source: Any) -> Term:
    """One parameter's term as a spec gives it (``{word: ..., log: ...}``), checked against
    the parameter's schema entry (a number, a square matrix); Robot2RError naming
    ``section.key`` otherwise. Whether the range's values pass the parameter's own checks
    is :func:`corners`' to give to the config check."""
    where = f'{section}.{key}'
    spec = param_spec(key)
    if not isinstance(source, dict) or not source:
        raise Robot2RError(f'{where}: expected {{WORD: ...}} with WORD one of {", ".join(WORDS)}, got {source!r}')
    words = [w for w in source if w in WORDS]
    extra = [k for k in source if k not in WORDS + ('log', 'matrix')]
    if extra:
        raise Robot2RError(f'{where}.{extra[0]}: unknown key (known: {", ".join(WORDS)}, log, matrix)')
    if len(words) != 1:
        raise Robot2RError(f'{where}: give exactly one of {", ".join(WORDS)}, got {words or "none"}')
    word = words[0]
    log = source.get('log', False)
    if not isinstance(log, bool):
        raise Robot2RError(f'{where}.log: expected true or false, got {log!r}')
    if 'matrix' in source and word != 'scale':
        raise Robot2RError(f'{where}.matrix: only scale takes a matrix')
    if word == 'choice':
        options = source['choice']
        if not isinstance(options, list) or not options:
            raise Robot2RError(f'{where}.choice: expected a non-empty list of values, got {options!r}')
        if log:
            raise Robot2RError(f'{where}.log: a choice has no scale')
        return Term(key, word, (Dimension(key, choices=tuple(options)),))
    if word == 'range':
        if spec.type != 'double':
            raise Robot2RError(f'{where}: range needs a number parameter ({spec.type}); use choice, '
                               f'or {", ".join(MATRIX_WORDS)} for a matrix')
        low, high = bounds(f'{where}.range', source['range'], log)
        return Term(key, word, (Dimension(key, low, high, log),))
    return _matrix_term(where, key, spec, word, source, log)


def _matrix_term(where: str, key: str, spec: cfg.ParamSpec, word: str, source: dict, log: bool) -> Term:
    length = getattr(spec, 'length', None) or 0
    if spec.type != 'double_array' or length < 1 or _side(length) ** 2 != length:
        raise Robot2RError(f'{where}: {word} needs a square matrix parameter (a flat list of n*n numbers); '
                           f'{key} is {spec.type}' + ('' if spec.type != 'double_array' else f' of {length}')
                           + ' (use range or choice)')
    n = _side(length)
    if word == 'diagonal':
        low, high = bounds(f'{where}.diagonal', source['diagonal'], log)
        dims = tuple(Dimension(f'{key}[{i * n + i}]', low, high, log) for i in range(n))
        return Term(key, word, dims, length)
    if word in ('isotropic', 'scale'):
        low, high = bounds(f'{where}.{word}', source[word], log)
        template = None
        if word == 'scale':
            matrix = source.get('matrix')
            if not isinstance(matrix, list) or len(matrix) != length:
                raise Robot2RError(f'{where}.matrix: scale needs the fixed matrix, {length} numbers '
                                   f'(row-major), got {matrix!r}')
            template = tuple(_number(f'{where}.matrix', m) for m in matrix)
        return Term(key, word, (Dimension(f'{key}*', low, high, log),), length, template)
    elements = source['elements']
    if not isinstance(elements, list) or len(elements) != length:
        raise Robot2RError(f'{where}.elements: expected {length} entries (row-major), each [low, high] '
                           f'or a fixed number, got {elements!r}')
    dims, template = [], []
    for i, item in enumerate(elements):
        if isinstance(item, list):
            low, high = bounds(f'{where}.elements[{i}]', item, log)
            dims.append(Dimension(f'{key}[{i}]', low, high, log))
            template.append(None)
        else:
            template.append(_number(f'{where}.elements[{i}]', item))
    if not dims:
        raise Robot2RError(f'{where}.elements: no element has a range; give it as fixed instead')
    return Term(key, word, tuple(dims), length, tuple(template))


def corners(term: Term) -> list[Any]:
    """The values of the term's extremes, for the parameter's own checks before any run:
    every corner of its box (up to 16; else its low and high ends), every choice."""
    import itertools
    if term.word == 'choice':
        return list(term.dimensions[0].choices)
    ends = [(d.low, d.high) for d in term.dimensions]
    combos = itertools.product(*ends) if len(ends) <= 4 else [tuple(e[0] for e in ends), tuple(e[1] for e in ends)]
    out = []
    for combo in combos:
        value = term.value({d.name: v for d, v in zip(term.dimensions, combo)})
        if value not in out:
            out.append(value)
    return out


def sample(term: Term, rng, count: int) -> list[Any]:
    """``count`` values of the term drawn with numpy Generator ``rng``: each dimension in
    turn, uniform in [low, high) (in log space with ``log``), a choice uniform among its
    values; the draws' order is the dimensions' order, so a seed gives the same values."""
    import numpy as np
    columns = {}
    for d in term.dimensions:
        if d.choices is not None:
            columns[d.name] = [d.choices[int(i)] for i in rng.integers(0, len(d.choices), count)]
        elif d.log:
            columns[d.name] = [float(v) for v in np.exp(rng.uniform(math.log(d.low), math.log(d.high), count))]
        else:
            columns[d.name] = [float(v) for v in rng.uniform(d.low, d.high, count)]
    return [term.value({name: col[i] for name, col in columns.items()}) for i in range(count)]
