"""The configuration of the crane, its task and the simulation: loaded in layers, checked once.

The layers are the base file (``config/crane.yaml``), overlay files (scenarios) that change
some of its values, then single ``section.key=value`` overrides. They are merged as plain
mappings, remembering which source set each key; the merge is validated once by the models
(``config_models``, pydantic) and an error is mapped back to the file (or ``--set``) and the
key it came from: ``config/crane.yaml: limits.a_max: must be > 0, got -1.0``. A command loads
it once and hands the nodes the result, serialized by ``dump_config`` and read back by
``parse_config``; the bag keeps the same text.
"""

from dataclasses import dataclass
from functools import cache
import json
import math
from pathlib import Path
import re
from typing import Annotated, Any, get_args, Mapping, Sequence

import annotated_types
from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError
import yaml

from crane_core.config_models import (  # noqa: F401 (the configuration's public names)
    BaselinesConfig, CraneConfig, DisturbanceConfig, EstimatorConfig, FrictionParams, Limits,
    MetricsConfig, MPC_SOLVERS, MpcConfig, PARAMETER_STEP_KEYS, ParameterStep, PlantParams,
    SECTIONS, SensingConfig, Task, Timing)
from crane_core.config_rules import config_value, DISAGREEMENT  # noqa: F401

_LIST_SECTIONS = ('changes',)


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names its source and key."""

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f'{source}: {key}: {reason}')
        self.source = source
        self.key = key
        self.reason = reason


def replace(model: BaseModel, **changes) -> BaseModel:
    """Return a copy of a section or configuration with ``changes``, as dataclasses.replace.

    Not validated again: the copies are derived for one computation (a goal's task, a
    tuning trial's gains, a move cut short), which the loaded configuration's rules do not
    describe (a cut-short T is no whole number of periods).
    """
    return model.model_copy(update=changes)


def config_document(config: CraneConfig) -> dict:
    """Return the configuration as a crane.yaml document (plain mappings and lists)."""
    return config.model_dump(mode='json')


def dump_config(config: CraneConfig) -> str:
    """Return the resolved configuration as JSON text: the nodes' file and the bag's record."""
    return config.model_dump_json(indent=2) + '\n'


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


def _rule_of(field) -> KeyRule:
    options = get_args(field.annotation)
    if options:
        return KeyRule(str, options=options)
    bounds = {}
    for item in field.metadata:
        for name in ('gt', 'ge', 'lt', 'le'):
            if isinstance(item, getattr(annotated_types, name.capitalize())):
                bounds[name] = getattr(item, name)
    return KeyRule(field.annotation, bounds.get('gt', bounds.get('ge', -math.inf)),
                   bounds.get('lt', bounds.get('le', math.inf)), 'gt' in bounds, 'lt' in bounds)


def _field(dotted: str):
    section, _, key = dotted.partition('.')
    return SECTIONS[section].model_fields[key]


def key_rule(dotted: str) -> KeyRule:
    """Return the type and allowed values of the key ``section.key``."""
    return _rule_of(_field(dotted))


@cache
def _adapter(dotted: str) -> TypeAdapter:
    field = _field(dotted)
    typed = Annotated[(field.annotation, *field.metadata)] if field.metadata else field.annotation
    return TypeAdapter(typed, config=ConfigDict(strict=True, allow_inf_nan=False))


def key_problem(dotted: str, value: Any) -> str | None:
    """Say why the key ``section.key`` cannot take ``value`` on its own, or None."""
    try:
        _adapter(dotted).validate_python(value)
    except ValidationError as error:
        return _reason(error.errors()[0], key_rule(dotted))
    return None


_TYPE_REASONS = {'float_type': 'must be a number', 'bool_type': 'must be true or false',
                 'string_type': 'must be a string', 'finite_number': 'must be finite',
                 'tuple_type': 'must be a list of {time: s, <M|m|l>: value}',
                 'step_form': f'must be {{time: s, <one of {PARAMETER_STEP_KEYS}>: value}}'}
_RANGE_ERRORS = ('greater_than', 'greater_than_equal', 'less_than', 'less_than_equal',
                 'literal_error')


def _reason(error: dict, rule: KeyRule | None) -> str:
    """Say in our words why a value failed, with the value: ``must be > 0, got -1.0``."""
    kind, value = error['type'], error['input']
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == 'int_type':
        return f'must be {"a whole number" if number else "a number"}, got {value!r}'
    if kind in _RANGE_ERRORS and rule is not None:
        shown = float(value) if rule.kind is float and number else value
        return f'must be {rule.said()}, got {shown!r}'
    return f'{_TYPE_REASONS.get(kind, error["msg"])}, got {value!r}'


class _Layers:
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
            if section in _LIST_SECTIONS or not isinstance(body, Mapping):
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
        if first['type'] == DISAGREEMENT:
            values, reasons = first['ctx']['values'], first['ctx']['reasons']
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
                           _reason(first, _rule_of(field) if field else None))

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


def validate_document(model: type[BaseModel], layers: _Layers):
    """Validate the merged layers with ``model``; a ConfigError names the source and key."""
    try:
        return model.model_validate(layers.document)
    except ValidationError as error:
        raise layers.error(error, model) from None


def document_config(model: type[BaseModel], document: Any, source: str):
    """Validate one file's ``document`` with ``model`` (config/drive_emulator.yaml's too)."""
    layers = _Layers()
    layers.merge(document, source)
    return validate_document(model, layers)


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``section.key=value`` into the dotted key and the value parsed as YAML."""
    dotted, sep, raw = text.partition('=')
    if not sep or '.' not in dotted and dotted not in _LIST_SECTIONS:
        raise ConfigError('--set', text, 'must have the form section.key=value')
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as error:
        raise ConfigError('--set', dotted, f'value is not valid YAML: {error}') from None
    if isinstance(value, str):
        try:                        # YAML 1.1 reads 1e-5 (no dot) as a string
            value = float(value)
        except ValueError:
            pass
    return dotted.strip(), value


def _yaml(text: str, source: str, loader: type) -> Any:
    try:
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        what = getattr(error, 'problem', None) or ' '.join(str(error).split())
        raise ConfigError(source, '<file>', f'is not valid YAML: {what}{where}') from None


def _text(path: Path) -> str:
    try:
        return path.read_text()
    except OSError as error:
        raise ConfigError(str(path), '<file>', f'cannot be read: {error.strerror}') from None


def read_yaml(path: Path, loader: type = yaml.SafeLoader) -> Any:
    """Return the YAML document of ``path``; a ConfigError in one line if it cannot be read."""
    return _yaml(_text(path), str(path), loader)


def read_config_documents(base: str | Path, overlays: Sequence[str | Path] = ()) -> list:
    """Read the base file and the overlay files: [(document, source)] in layering order."""
    documents = [(read_yaml(Path(base)), str(base))]
    for overlay in overlays:
        document = read_yaml(Path(overlay))
        if document is not None:
            documents.append((document, str(overlay)))
    return documents


def build_config(documents: Sequence[tuple[Any, str]], overrides: Sequence[str] = (),
                 values: Mapping[str, Any] | None = None, values_source: str = '') -> CraneConfig:
    """Build and check the configuration: the documents in order, the overrides, ``values``.

    ``values`` (dotted key -> value) come last, from ``values_source``: a node's ROS
    parameters, checked by the same rules as a file, an error blaming them first.
    """
    layers = _Layers()
    for document, source in documents:
        layers.merge(document, source)
    for text in overrides:
        layers.set(*parse_override(text), '--set')
    for dotted, value in (values or {}).items():
        layers.set(dotted, value, values_source)
    return validate_document(CraneConfig, layers)


def load_config(base: str | Path, overlays: Sequence[str | Path] = (),
                overrides: Sequence[str] = ()) -> CraneConfig:
    """Load the base file, apply overlay files in order, then ``section.key=value`` overrides."""
    return build_config(read_config_documents(base, overlays), overrides)


def parse_config(text: str, source: str) -> CraneConfig:
    """Read back a configuration: dump_config's JSON, or a crane.yaml-layout YAML document.

    The JSON is validated by the model as it stands; YAML (a crane.yaml given to a node by
    hand, or a bag recorded before the JSON) is one layer of load_config's.
    """
    try:
        document = json.loads(text)
    except json.JSONDecodeError:
        return build_config([(_yaml(text, source, yaml.SafeLoader), source)])
    try:
        return CraneConfig.model_validate_json(text)
    except ValidationError as error:
        layers = _Layers()
        layers.merge(document, source)
        raise layers.error(error, CraneConfig) from None


def read_config(path: str | Path) -> CraneConfig:
    """Read the configuration file ``path`` (parse_config's two forms)."""
    return parse_config(_text(Path(path)), str(path))
