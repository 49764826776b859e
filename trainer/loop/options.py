"""An experiment's settings as every surface sees them: the command line, the REST schema and the web form are
built from one list (``ExperimentConfig``'s fields with their ``option`` metadata), and one function checks a
value for all of them, so a setting has one default, one range and one error text wherever it is set."""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, get_type_hints

BASIC = "basic"
ADVANCED = "advanced"
RUN = "run"
RECORDED = "recorded"
"""Groups: what most experiments set, the method's hyper-parameters, how one run uses the machine it runs on
(threads, polling), which the worker decides for the experiments it serves, so the REST API and the form do not
offer them, and what dapper records itself (where a resolved value came from), which nothing offers."""


@dataclass(frozen=True)
class Option:
    """One setting of ``ExperimentConfig``: its type, default, help and allowed values."""

    name: str
    kind: str
    """"int", "float", "bool", "str", "threshold" (a named level or a number) or "targets" (feature -> f*)."""
    default: Any
    help: str
    nullable: bool = False
    """None is allowed and means what ``none_means`` says."""
    none_means: str = ""
    choices: tuple[str, ...] = ()
    open_choices: bool = False
    """The choices are suggestions and other values may be valid (a task of one's own): checked elsewhere."""
    minimum: float | None = None
    maximum: float | None = None
    group: str = ADVANCED

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    def check(self, value: Any) -> None:
        """A ValueError naming the setting if ``value`` is not allowed (thresholds are parsed elsewhere)."""
        if value is None:
            if not self.nullable:
                raise ValueError(f"{self.name} must be set")
            return
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"{self.name} must be true or false, got {value!r}")
            return
        if self.kind in ("int", "float"):
            wanted, what = (int, "an integer") if self.kind == "int" else (int | float, "a number")
            if isinstance(value, bool) or not isinstance(value, wanted):
                raise ValueError(f"{self.name} must be {what}, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{self.name} must be a finite number, got {value!r}")
            self._check_range(value)
        if self.kind == "targets":
            return  # a task's targets are checked with the task (``custom_task``)
        if self.choices and not self.open_choices and value not in self.choices:
            raise ValueError(f"unknown {self.name} {value!r}; choose one of: {', '.join(self.choices)}")

    def _check_range(self, value: float) -> None:
        low, high = self.minimum, self.maximum
        if (low is not None and value < low) or (high is not None and value > high):
            if high is None:
                raise ValueError(f"{self.name} must be at least {_number(low)}, got {value}")
            if low is None:
                raise ValueError(f"{self.name} must be at most {_number(high)}, got {value}")
            raise ValueError(f"{self.name} must be in [{_number(low)}, {_number(high)}], got {value}")


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def option(
    default: Any,
    help: str,
    *,
    none_means: str = "",
    choices: tuple[str, ...] = (),
    open_choices: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
    group: str = ADVANCED,
    kind: str | None = None,
):
    """A dataclass field with its ``Option`` metadata (the name, type and nullability come from the field)."""
    meta = {
        "help": help,
        "none_means": none_means,
        "choices": tuple(choices),
        "open_choices": open_choices,
        "minimum": minimum,
        "maximum": maximum,
        "group": group,
        "kind": kind,
    }
    return field(default=default, metadata={"option": meta})


def options_of(cls: type) -> tuple[Option, ...]:
    """The ``Option`` of every field of a dataclass whose fields were declared with ``option``."""
    hints = get_type_hints(cls)
    out = []
    for f in fields(cls):
        meta = f.metadata.get("option")
        if meta is None:
            raise TypeError(f"{cls.__name__}.{f.name} was declared without option()")
        hint = hints[f.name]
        nullable = type(None) in getattr(hint, "__args__", ())
        base = next(a for a in getattr(hint, "__args__", (hint,)) if a is not type(None))
        kind = meta["kind"] or {int: "int", float: "float", bool: "bool", str: "str"}[base]
        default = None if f.default is MISSING else f.default
        settings = {k: v for k, v in meta.items() if k != "kind"}
        out.append(Option(f.name, kind, default, nullable=nullable, **settings))
    return tuple(out)


def parse_targets(text: str) -> dict[str, float]:
    """``"body_height=50, body_incline=2"`` as {feature: f*}, how the command line and the form write targets."""
    targets = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, _, value = item.partition("=")
        try:
            targets[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"targets: {item!r} is not feature=value (e.g. body_height=50, body_incline=2)") from None
    return targets
