"""How the layers of the configuration are merged, and a validation error mapped to its source.

``Layers`` keeps the merged plain mappings and which source (file, ``--set``, a node's
parameters) set each key; the first error of validating them with a model becomes a
ConfigError naming that source, the key and, in our words, the reason.
"""

from dataclasses import dataclass
import math
import re
from typing import Any, get_args, Mapping, Sequence

from pydantic import BaseModel, ValidationError

from crane_core.config_models import PARAMETER_STEP_KEYS, ParameterStep, StepForm
from crane_core.config_rules import Disagreement

LIST_SECTIONS = ('changes',)


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names its source and key."""

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f'{source}: {key}: {reason}')
        self.source = source
        self.key = key
        self.reason = reason


@dataclass(frozen=True)
class KeyRule:
    """A key's type and allowed values, read from its model field (for ROS descriptors)."""

    kind: type
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    options: tuple[str, ...] = ()

    def said(self) -> str:
        """Say the allowed values: ``> 0``, ``in [0, 1)``, ``one of ('osqp', 'daqp')``."""
        if self.options:
            return f'one of {self.options}'
        if self.high == math.inf:
            return f'{">" if self.low_open else ">="} {_said(self.low)}'
        return (f'in {"(" if self.low_open else "["}{_said(self.low)}, {_said(self.high)}'
                f'{")" if self.high_open else "]"}')


def _said(bound: float) -> str:
    return 'pi/2' if bound == math.pi / 2 else f'{bound:g}'


def rule_of(field) -> KeyRule:
    options = get_args(field.annotation)
    if options:
        return KeyRule(str, options=options)
    bounds = {name: getattr(item, name) for item in field.metadata      # annotated_types'
              for name in ('gt', 'ge', 'lt', 'le') if hasattr(item, name)}
    return KeyRule(field.annotation, bounds.get('gt', bounds.get('ge', -math.inf)),
                   bounds.get('lt', bounds.get('le', math.inf)), 'gt' in bounds, 'lt' in bounds)


_TYPE_REASONS = {'float_type': 'must be a number', 'bool_type': 'must be true or false',
                 'string_type': 'must be a string', 'finite_number': 'must be finite',
                 'tuple_type': 'must be a list of {time: s, <M|m|l>: value}'}
_RANGE_ERRORS = ('greater_than', 'greater_than_equal', 'less_than', 'less_than_equal',
                 'literal_error')


def reason_of(error: dict, rule: KeyRule | None) -> str:
    """Say in our words why a value failed, with the value: ``must be > 0, got -1.0``."""
    kind, value = error['type'], error['input']
    if isinstance(error.get('ctx', {}).get('error'), StepForm):
        return f'must be {{time: s, <one of {PARAMETER_STEP_KEYS}>: value}}, got {value!r}'
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == 'int_type':
        return f'must be {"a whole number" if number else "a number"}, got {value!r}'
    if kind in _RANGE_ERRORS and rule is not None:
        shown = float(value) if rule.kind is float and number else value
        return f'must be {rule.said()}, got {shown!r}'
    return f'{_TYPE_REASONS.get(kind, error["msg"])}, got {value!r}'


class Layers:
    """Merged raw values, the source (file or ``--set``) each key came from, their order.

    The order says which of two keys the user changed last: ``--set`` comes after a scenario
    file, which comes after the base file. An error between keys names that one first.
    """

    def __init__(self):
        self.document: dict[str, Any] = {}
        self.sources: dict[str, str] = {}
        self._order: dict[str, int] = {}      # source -> its place in the layering

    def source_of(self, key: str) -> str:
        section = re.split(r'[.\[]', key, maxsplit=1)[0]
        return self.sources.get(key, self.sources.get(section, next(iter(self._order), '')))

    def last_set(self, keys: Sequence[str]) -> str:
        """Return the key among ``keys`` that the latest layer set (the first one on a tie)."""
        return max(keys, key=lambda key: self._order.get(self.source_of(key), -1))

    def merge(self, document: Any, source: str) -> None:
        if not isinstance(document, Mapping):
            raise ConfigError(source, '<top level>', 'must be a mapping of sections')
        self._order.setdefault(source, len(self._order))
        for section, body in document.items():
            if section in LIST_SECTIONS or not isinstance(body, Mapping):
                self.set(str(section), body, source)
                continue
            self.sources.setdefault(section, source)
            for key, value in body.items():
                self.set(f'{section}.{key}', value, source)

    def set(self, dotted: str, value: Any, source: str) -> None:
        self._order.setdefault(source, len(self._order))
        section, _, key = dotted.partition('.')
        if key:
            body = self.document.get(section)
            self.document[section] = {**(body if isinstance(body, dict) else {}), key: value}
            self.sources.setdefault(section, source)
        else:
            self.document[section] = value
            self.sources[section] = source
        self.sources[dotted] = source

    def error(self, error: ValidationError, model: type[BaseModel]) -> ConfigError:
        """Return the first error of validating the merge as a ConfigError of its source."""
        first = error.errors()[0]
        cause = first.get('ctx', {}).get('error')
        if isinstance(cause, Disagreement):
            values, reasons = cause.values, cause.reasons
            key = self.last_set(list(values))
            others = ', '.join(f'{other} = {value!r} ({self.source_of(other)})'
                               for other, value in values.items() if other != key)
            return ConfigError(self.source_of(key), key,
                               f'{reasons[key].format(others=others)}, got {values[key]!r}')
        key, parent, field = self._located(first['loc'], model)
        if first['type'] == 'missing':
            return ConfigError(self.source_of(key), key, 'missing')
        if first['type'] == 'extra_forbidden':
            what = 'section' if parent is model else 'key'
            return ConfigError(self.source_of(key), key,
                               f'unknown {what} (known: {", ".join(parent.model_fields)})')
        if first['type'] in ('model_type', 'model_attributes_type', 'dict_type'):
            return ConfigError(self.source_of(key), key, 'must be a mapping of keys')
        return ConfigError(self.source_of(key), key,
                           reason_of(first, rule_of(field) if field else None))

    def _located(self, loc: tuple, model: type[BaseModel]):
        """Return the dotted key of a pydantic location, its model and its field (or None)."""
        key, parent, field, raw = '', model, None, self.document
        for part in loc:
            if isinstance(part, int):
                key, raw = f'{key}[{part}]', raw[part] if isinstance(raw, list) else None
                continue
            if part == 'value' and isinstance(raw, Mapping):     # {time: s, <name>: value}
                part = next((name for name in raw if name != 'time'), part)
            key = f'{key}.{part}' if key else part
            field = parent.model_fields.get(part) if parent else None
            if field is None and parent is ParameterStep:
                field = ParameterStep.model_fields['value']
            raw = raw.get(part) if isinstance(raw, Mapping) else None
            inner = field.annotation if field else None
            inner = get_args(inner)[0] if get_args(inner) and inner is not None \
                and not isinstance(get_args(inner)[0], str) else inner
            if isinstance(inner, type) and issubclass(inner, BaseModel):
                parent, field = inner, None
        return key or '<top level>', parent, field


def validate_document(model: type[BaseModel], layers: Layers):
    """Validate the merged layers with ``model``; a ConfigError names the source and key."""
    try:
        return model.model_validate(layers.document)
    except ValidationError as error:
        raise layers.error(error, model) from None
