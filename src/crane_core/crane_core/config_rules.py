"""The checks between keys of the configuration, run once its sections are valid.

A failed check names every key it involves with its value (``disagreement``); the loader
(``config``) blames the one the user set last and names the others with their sources, so
that ``--set task.T=0.5`` is told that task.T must be at least metrics.residual_window.
"""

import math
from typing import Any


def config_value(config, dotted: str) -> Any:
    """Return the value of the key ``section.key`` of ``config``."""
    section, _, key = dotted.partition('.')
    return getattr(getattr(config, section), key)


class Disagreement(ValueError):
    """Keys that disagree: ``values`` by key, and what each must do (``reasons`` by key).

    A reason says it of its key, with ``{others}`` where the other keys are to be named.
    Raised in a model validator, it reaches the loader in the pydantic error's ``ctx``.
    """

    def __init__(self, values: dict[str, Any], reasons: dict[str, str]):
        super().__init__('keys disagree')
        self.values, self.reasons = values, reasons


def disagreement(values: dict[str, Any], reasons: dict[str, str]) -> Disagreement:
    """Return the error of keys that disagree (``Disagreement``)."""
    return Disagreement(values, reasons)


def _whole_multiple(numerator: float, denominator: float) -> bool:
    ratio = numerator / denominator
    return abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) and round(ratio) >= 1


_MULTIPLE = ('must be a whole multiple of {others}',
             'must divide {others} a whole number of times')
# Pairs of keys that must agree: (first, second), whether (first value, second value) agree,
# and what each must do, said of it. When both came from the same layer, the first is blamed.
_PAIRED_RULES = (
    (('timing.t_c', 'timing.t_0'), _whole_multiple, _MULTIPLE),
    (('task.T', 'timing.t_c'), _whole_multiple, _MULTIPLE),
    (('sensing.period', 'timing.t_0'), _whole_multiple, _MULTIPLE),
    (('sensing.period', 'timing.t_c'), lambda period, t_c: _whole_multiple(t_c, period),
     _MULTIPLE[::-1]),
    (('sensing.delay', 'sensing.period'),
     lambda delay, period: delay == 0.0 or _whole_multiple(delay, period), _MULTIPLE),
    (('disturbance.window_end', 'disturbance.window_start'), lambda end, start: end > start,
     ('must be after {others}', 'must be before {others}')),
    (('metrics.residual_window', 'task.T'), lambda window, duration: window <= duration,
     ('must not exceed {others}', 'must be at least {others}')),
)


def check_pairs(config) -> None:
    """Raise the disagreement of the first pair of keys that do not agree."""
    for keys, agree, reasons in _PAIRED_RULES:
        values = {key: config_value(config, key) for key in keys}
        if not agree(*values.values()):
            raise disagreement(values, dict(zip(keys, reasons)))


# The periods at which a controller samples the crane [s].
CONTROL_PERIODS = ('timing.t_c', 'baselines.energy_period', 'baselines.lqr_period',
                   'baselines.shaping_period')
RK4_STABILITY = 2.0 * math.sqrt(2.0)     # classical RK4 is stable for w t below this
# Physical scales of the model, each finite and above zero for any crane: (what it is, the
# symbols it needs, its value from them). One that overflows (or vanishes) makes every
# computation with it meaningless: --set plant.l=1e300 gives an infinite m l^2.
_SCALES = (
    ("the swing's natural frequency squared g / l", ('g', 'l'),
     lambda q: q['g'] / q['l']),
    ("the payload's moment of inertia m l^2", ('m', 'l'), lambda q: q['m'] * q['l'] * q['l']),
    ("the payload's potential energy m g l", ('m', 'g', 'l'),
     lambda q: q['m'] * q['g'] * q['l']),
    ('the force of full acceleration (M + m) a_max', ('M', 'm', 'a_max'),
     lambda q: (q['M'] + q['m']) * q['a_max']),
    ('the kinetic energy at full speed (M + m) v_max^2 / 2', ('M', 'm', 'v_max'),
     lambda q: 0.5 * (q['M'] + q['m']) * q['v_max'] * q['v_max']),
    ('the swing that full acceleration holds, a_max / g', ('a_max', 'g'),
     lambda q: q['a_max'] / q['g']),
)


def _statement(values: dict[str, Any], statement: str) -> Disagreement:
    """Return the disagreement of keys that together make ``statement`` true."""
    return disagreement(values, {key: f'{statement} (with {{others}})' for key in values})


def _plant_variants(config) -> list[dict[str, tuple[str, float]]]:
    """Return the crane as the run meets it: symbol -> (key, value), nominal then each step."""
    symbols = {name: (f'plant.{name}', getattr(config.plant, name)) for name in 'Mmlg'}
    symbols.update({name: (f'limits.{name}', getattr(config.limits, name))
                    for name in ('a_max', 'v_max')})
    variants = [symbols]
    for index, step in enumerate(config.changes):
        variants.append({**variants[-1],
                         step.name: (f'changes[{index}].{step.name}', step.value)})
    return variants


def check_model(config) -> None:
    """Reject values that leave the model meaningless, for the crane before and after each step.

    Its scales must be finite; every control period must be under half a swing period (the
    Nyquist limit: slower, a controller sees the swing aliased and cannot damp it); the plant's
    RK4 step t_0 must stay inside the method's stability bound for the swing.
    """
    for symbols in _plant_variants(config):
        for what, needed, scale in _SCALES:
            value = scale({name: symbols[name][1] for name in needed})
            if not (math.isfinite(value) and value > 0.0):
                raise _statement(dict(symbols[name] for name in needed),
                                 f'{what} {"overflows" if value else "vanishes"}')
        (l_key, rope), (g_key, gravity) = symbols['l'], symbols['g']
        frequency = math.sqrt(gravity / rope)
        for period_key in CONTROL_PERIODS:
            period = config_value(config, period_key)
            if frequency * period >= math.pi:
                raise _statement(
                    {l_key: rope, g_key: gravity, period_key: period},
                    f'a swing, 2 pi sqrt(l / g) = {2.0 * math.pi / frequency:.3g} s, must last '
                    f'more than two periods of {period_key}, or the controller cannot see it')
        if frequency * config.timing.t_0 >= RK4_STABILITY:
            raise _statement(
                {l_key: rope, g_key: gravity, 'timing.t_0': config.timing.t_0},
                f'the plant integrates the swing unstably: sqrt(g / l) t_0 = '
                f'{frequency * config.timing.t_0:.3g} must be below {RK4_STABILITY:.3g} (RK4)')
