"""Excitation signals h_i(t) >= 0: the only design freedom of the paper's law.

Each design is a small frozen value object with
- ``value(t)``: the scalar h at integer iteration ``t`` (used by member daemons,
  whose replay must be bit-exact, so this is the one reference formula);
- ``batch(signals)``: a vectorised evaluator for many members of the same class,
  used by the simulator so that a step has no Python loop over members;
- ``to_dict`` / ``from_dict``: the TOML/JSON description ``{kind = "...", ...}``;
- ``is_identically_zero()``: periodic designs that never switch on deserve a
  warning (the paper's agent 6 in Scenario 1 is one).

The square wave is on (value A) iff ``(t mod T) >= (1 - rho) T`` with
``t mod T = t - T floor(t / T)``. The paper prints mod as
``s - max{n : n (T+1) <= s}``, which is garbled (it is not periodic in T);
we use the standard definition, as ../shared/DESIGN.md says.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, asdict, dataclass, fields
from typing import TYPE_CHECKING, Any, ClassVar

from .errors import ParameterError

if TYPE_CHECKING:
    import numpy as np

#: numpy is imported by the batch evaluators only, which the simulator uses: a member daemon never
#: needs it, and importing it was a sixth of a member's start-up (benchmarks/control_commands.py).
BatchEvaluator = Callable[[int], "np.ndarray"]


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"excitation {name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"excitation {name} must be finite, got {value!r}")
    return number


def _non_negative(name: str, value: float) -> None:
    if value < 0:
        raise ParameterError(f"excitation {name} = {value!r} is negative, so h_i(t) < 0 (paper requires h_i >= 0)")


def _check_amplitude_and_period(signal: Any) -> None:
    """The rule every periodic design shares: amplitude >= 0, period > 0, both finite."""
    _non_negative("amplitude", _finite("amplitude", signal.amplitude))
    _positive("period", _finite("period", signal.period))


def _positive(name: str, value: float) -> None:
    if value <= 0:
        raise ParameterError(f"excitation {name} = {value!r} must be > 0")


@dataclass(frozen=True)
class Excitation:
    """Base of all designs; subclasses set ``kind`` and their numeric fields."""

    kind: ClassVar[str] = ""
    periodic: ClassVar[bool] = False
    #: True for designs that read the member's own estimates instead of the clock; only the
    #: vectorised simulator needs to know (it evaluates such designs with ``batch_adaptive``).
    stateful: ClassVar[bool] = False

    def h(self, t: int, x: float, previous: float) -> float:
        """The excitation of a member at iteration ``t`` whose estimate is ``x`` and was ``previous``
        one iteration before: the one way every caller asks a design, whatever it reads."""
        return self.value(t)

    @classmethod
    def batch_adaptive(cls, signals: Sequence[Excitation]) -> Callable[..., np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def value(self, t: int) -> float:  # pragma: no cover - abstract for clock-driven designs
        """A clock-driven design's h(t), the paper's signal."""
        raise NotImplementedError

    @classmethod
    def batch(cls, signals: Sequence[Excitation]) -> BatchEvaluator:  # pragma: no cover - abstract
        raise NotImplementedError

    def is_identically_zero(self) -> bool:
        """True when h is 0 at every iteration (checked over one period)."""
        return False

    def is_constant(self) -> bool:
        return False

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, **asdict(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def to_toml(self) -> str:
        """An inline TOML table, e.g. ``{ kind = "constant", amplitude = 0.001 }``."""
        items = [f'kind = "{self.kind}"'] + [f"{k} = {v!r}" for k, v in asdict(self).items()]
        return "{ " + ", ".join(items) + " }"

    def describe(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in asdict(self).items())
        return f"{self.kind}({params})"


@dataclass(frozen=True)
class Constant(Excitation):
    """h(t) = A. Uniformly exciting when A > 0 (paper Sec. 4.3, design 1)."""

    amplitude: float
    kind: ClassVar[str] = "constant"
    periodic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        _non_negative("amplitude", _finite("amplitude", self.amplitude))

    def value(self, t: int) -> float:
        return float(self.amplitude)

    @classmethod
    def batch(cls, signals: Sequence[Excitation]) -> BatchEvaluator:
        import numpy as np
        values = np.array([s.amplitude for s in signals], dtype=float)  # type: ignore[attr-defined]
        return lambda t: values

    def is_identically_zero(self) -> bool:
        return self.amplitude == 0

    def is_constant(self) -> bool:
        return True


@dataclass(frozen=True)
class RectifiedSine(Excitation):
    """h(t) = A |sin(pi t / T)|, period T (paper design 2a)."""

    amplitude: float
    period: float
    kind: ClassVar[str] = "rectified-sine"
    periodic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        _check_amplitude_and_period(self)

    def value(self, t: int) -> float:
        return self.amplitude * abs(math.sin(math.pi * t / self.period))

    @classmethod
    def batch(cls, signals: Sequence[Excitation]) -> BatchEvaluator:
        import numpy as np
        a = np.array([s.amplitude for s in signals], dtype=float)  # type: ignore[attr-defined]
        p = np.array([s.period for s in signals], dtype=float)  # type: ignore[attr-defined]
        return lambda t: a * np.abs(np.sin(np.pi * t / p))

    def is_identically_zero(self) -> bool:
        return _never_on(self, self.period)


@dataclass(frozen=True)
class HalfWaveSine(Excitation):
    """h(t) = A max(0, sin(2 pi t / T)), period T (paper design 2b)."""

    amplitude: float
    period: float
    kind: ClassVar[str] = "half-wave-sine"
    periodic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        _check_amplitude_and_period(self)

    def value(self, t: int) -> float:
        return self.amplitude * max(0.0, math.sin(2 * math.pi * t / self.period))

    @classmethod
    def batch(cls, signals: Sequence[Excitation]) -> BatchEvaluator:
        import numpy as np
        a = np.array([s.amplitude for s in signals], dtype=float)  # type: ignore[attr-defined]
        p = np.array([s.period for s in signals], dtype=float)  # type: ignore[attr-defined]
        return lambda t: a * np.maximum(0.0, np.sin(2 * np.pi * t / p))

    def is_identically_zero(self) -> bool:
        return _never_on(self, self.period)


@dataclass(frozen=True)
class SquareWave(Excitation):
    """h(t) = A if (t mod T) >= (1 - rho) T else 0 (paper eq. d.square_f, mod fixed)."""

    amplitude: float
    period: float
    duty: float
    kind: ClassVar[str] = "square"
    periodic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        _check_amplitude_and_period(self)
        duty = _finite("duty", self.duty)
        if not 0 < duty <= 1:
            raise ParameterError(f"excitation duty = {duty!r} must be in (0, 1]")

    def value(self, t: int) -> float:
        phase = t - self.period * math.floor(t / self.period)
        return float(self.amplitude) if phase >= (1 - self.duty) * self.period else 0.0

    @classmethod
    def batch(cls, signals: Sequence[Excitation]) -> BatchEvaluator:
        import numpy as np
        a = np.array([s.amplitude for s in signals], dtype=float)  # type: ignore[attr-defined]
        p = np.array([s.period for s in signals], dtype=float)  # type: ignore[attr-defined]
        threshold = np.array([(1 - s.duty) * s.period for s in signals], dtype=float)  # type: ignore[attr-defined]

        def evaluate(t: int) -> np.ndarray:
            phase = t - p * np.floor(t / p)
            return np.where(phase >= threshold, a, 0.0)

        return evaluate

    def is_identically_zero(self) -> bool:
        return _never_on(self, self.period)


@dataclass(frozen=True)
class Harmonic(Excitation):
    """h(t) = a / (1 + t): sufficiently but not uniformly exciting; exact convergence."""

    amplitude: float
    kind: ClassVar[str] = "harmonic"

    def __post_init__(self) -> None:
        _positive("amplitude", _finite("amplitude", self.amplitude))

    def value(self, t: int) -> float:
        return self.amplitude / (1 + t)

    @classmethod
    def batch(cls, signals: Sequence[Excitation]) -> BatchEvaluator:
        import numpy as np
        a = np.array([s.amplitude for s in signals], dtype=float)  # type: ignore[attr-defined]
        return lambda t: a / (1 + t)


@dataclass(frozen=True)
class Momentum(Excitation):
    """Adaptive: an additive push that grows while the member's own estimate keeps rising.

    rise = x - x_prev,   push = base + gain * max(0, rise - deadband * base)   (in IDs per round),
    h = min(ln(1 + push / x), ceiling)

    At rest (x not rising) the push is ``base`` IDs per round whatever the ID level, so the
    settled error no longer grows with M*; while the estimate climbs the push follows its
    own last rise (gain > 1 accelerates the climb geometrically) and falls back to ``base``
    as soon as the rise stops. h is bounded by ``ceiling`` and never below ln(1 + base/M_i)
    > 0, so it keeps exciting from any state (docs/EXCITATION.md). Inputs: the member's own
    current and previous estimate only.

    The deadband: a rise smaller than ``deadband * base`` does not feed the momentum. A
    converged cluster whose profile shifts a little (a member that is not the leader leaves
    or joins) rises by far less than ``base`` per round at any member; without the deadband
    gain > 1 amplified that creep into an overshoot whose slow way back kept every readout
    `electing` for seconds. A climb that matters is never held back: while nothing holds the
    estimates down, their degree-weighted mean rise is at least ``base`` per round, so some
    member always rises by more than ``deadband * base`` (deadband < 1) and its momentum
    carries its neighbours. deadband = 0 is the design without it.
    """

    base: float
    gain: float
    ceiling: float
    deadband: float = 0.0
    kind: ClassVar[str] = "momentum"
    stateful: ClassVar[bool] = True

    def __post_init__(self) -> None:
        _positive("base", _finite("base", self.base))
        _non_negative("gain", _finite("gain", self.gain))
        _positive("ceiling", _finite("ceiling", self.ceiling))
        deadband = _finite("deadband", self.deadband)
        if not 0 <= deadband < 1:
            raise ParameterError(f"excitation deadband = {self.deadband!r} must be in [0, 1) (a fraction of base: "
                                 "at 1 or more a climb at the base speed would never gather momentum)")

    def h(self, t: int, x: float, previous: float) -> float:
        """Reads the member's own estimates only; ``t`` is not used."""
        excess = x - previous - self.deadband * self.base
        push = self.base + self.gain * excess if excess > 0 else self.base
        return min(math.log1p(push / x), self.ceiling)

    @classmethod
    def batch_adaptive(cls, signals: Sequence[Excitation]) -> Callable[..., np.ndarray]:
        import numpy as np
        base = np.array([s.base for s in signals], dtype=float)  # type: ignore[attr-defined]
        gain = np.array([s.gain for s in signals], dtype=float)  # type: ignore[attr-defined]
        ceiling = np.array([s.ceiling for s in signals], dtype=float)  # type: ignore[attr-defined]
        dead = np.array([s.deadband * s.base for s in signals], dtype=float)  # type: ignore[attr-defined]

        def evaluate(x: np.ndarray, previous: np.ndarray) -> np.ndarray:
            push = base + gain * np.maximum(x - previous - dead, 0.0)
            return np.minimum(np.log1p(push / x), ceiling)

        return evaluate


#: The daemons' default (docs/EXCITATION.md: base chosen on the suite's leader-leaves cases, settled
#: error at most 0.17 ID there, 0.32 on the tuner's diameter-16 spine; gain and ceiling set the pace of
#: the climb a failover waits for, chosen on failovers of the real members in virtual time, since the
#: readout of rules 4 and later waits for no overshoot; the deadband keeps benign membership changes
#: from disturbing a converged cluster).
DEFAULT_MOMENTUM = Momentum(base=3e-4, gain=1.3, ceiling=0.08, deadband=0.5)


def _never_on(signal: Excitation, period: float) -> bool:
    """True when h stays at (numerically) zero over whole periods sampled at integer t.

    sin(pi t) is 1e-16, not 0, at integer t in floating point: such a signal does not
    excite either, so anything below 1e-12 of the amplitude counts as off. A period that
    is not an integer never repeats exactly at integer t, so a long span is checked.
    """
    amplitude = signal.amplitude  # type: ignore[attr-defined]
    span = int(period) if period == int(period) else math.ceil(period) * 64
    return amplitude == 0 or all(signal.value(t) <= 1e-12 * amplitude for t in range(span))


DESIGNS: dict[str, type[Excitation]] = {
    cls.kind: cls for cls in (Constant, RectifiedSine, HalfWaveSine, SquareWave, Harmonic, Momentum)
}


def excitation_from_dict(data: Mapping[str, Any]) -> Excitation:
    """Build a design from its TOML/JSON description; errors name the bad field."""
    if not isinstance(data, Mapping):
        example = "{kind = \"constant\", amplitude = 0.001}"
        raise ParameterError(f"excitation must be a table like {example}, not {data!r}")
    kind = data.get("kind")
    if kind not in DESIGNS:
        raise ParameterError(f"unknown excitation kind {kind!r}; known: {', '.join(sorted(DESIGNS))}")
    cls = DESIGNS[kind]
    names = {f.name for f in fields(cls)}
    given = set(data) - {"kind"}
    unknown = given - names
    if unknown:
        raise ParameterError(f"excitation {kind!r} has unknown field(s) {sorted(unknown)}; expected {sorted(names)}")
    required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
    missing = required - given
    if missing:
        raise ParameterError(f"excitation {kind!r} is missing field(s) {sorted(missing)}")
    return cls(**{name: data[name] for name in names & given})


def excitation_from_json(text: str) -> Excitation:
    return excitation_from_dict(json.loads(text))
