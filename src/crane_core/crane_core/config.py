"""The configuration of the crane, its task and the simulation: loaded in layers, checked once.

The layers are the base file (``config/crane.yaml``), overlay files (scenarios) that change
some of its values, then single ``section.key=value`` overrides. They are merged as plain
mappings, remembering which source set each key; the merge is validated once by the models
(``config_models``, pydantic) and an error is mapped back to the file (or ``--set``) and the
key it came from: ``config/crane.yaml: limits.a_max: must be > 0, got -1.0``. A command loads
it once and hands the nodes the result, serialized by ``dump_config`` and read back by
``parse_config``; the bag keeps the same text.
"""

from functools import cache
import json
from pathlib import Path
from typing import Annotated, Any, Mapping, Sequence

from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError
import yaml

from crane_core.config_layers import (ConfigError, KeyRule, Layers, LIST_SECTIONS, reason_of,
                                      rule_of, validate_document)
from crane_core.config_models import (  # noqa: F401 (the configuration's public names)
    BaselinesConfig, CraneConfig, DisturbanceConfig, EstimatorConfig, FrictionParams, Limits,
    MetricsConfig, MPC_SOLVERS, MpcConfig, ParameterStep, PlantParams, SECTIONS, SensingConfig,
    Task, Timing)
from crane_core.config_rules import config_value  # noqa: F401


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


def _field(dotted: str):
    section, _, key = dotted.partition('.')
    return SECTIONS[section].model_fields[key]


def key_rule(dotted: str) -> KeyRule:
    """Return the type and allowed values of the key ``section.key``."""
    return rule_of(_field(dotted))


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
        return reason_of(error.errors()[0], key_rule(dotted))
    return None


def document_config(model: type[BaseModel], document: Any, source: str):
    """Validate one file's ``document`` with ``model`` (config/drive_emulator.yaml's too)."""
    layers = Layers()
    layers.merge(document, source)
    return validate_document(model, layers)


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``section.key=value`` into the dotted key and the value parsed as YAML."""
    dotted, sep, raw = text.partition('=')
    if not sep or '.' not in dotted and dotted not in LIST_SECTIONS:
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
    layers = Layers()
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
        layers = Layers()
        layers.merge(document, source)
        raise layers.error(error, CraneConfig) from None


def read_config(path: str | Path) -> CraneConfig:
    """Read the configuration file ``path`` (parse_config's two forms)."""
    return parse_config(_text(Path(path)), str(path))
