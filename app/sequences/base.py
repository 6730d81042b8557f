"""The test-sequence framework: typed parameters, progress, cooperative cancellation, results.

A sequence is a class with a name, the thesis section it reproduces, a description, a pydantic
`Params` model (the thesis's values as defaults, units in the field names or descriptions,
strict, extra fields forbidden) and `run(station, params, progress) -> Result`. It talks to the
arm and tracker only through a `Station` (app.sequences.station), so the same code runs on the
live console and on a fresh simulated lab offline.

Cancellation is cooperative: the runner hands one `CancelToken` to the progress reporter and to
the station; every progress report and every blocking station call checks it and raises
`Cancelled`. A sequence needs no cancellation code of its own.

A `Result` is what a browser (uPlot) or the CLI (matplotlib) needs to show a run: `summary`
(headline numbers, JSON-safe), `series` (named columns) and `charts` (specs naming the columns).
"""

from __future__ import annotations

import math
import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from sim.errors import InvalidInput


class Cancelled(Exception):
    """The run was cancelled by the operator; raised from progress reports and station calls."""


class CancelToken:
    """A flag set by whoever cancels and checked by the sequence, through progress and the station.

    `check` may be given to read the flag from elsewhere (a multiprocessing Event in a worker).
    """

    def __init__(self, check: Callable[[], bool] | None = None):
        self._event = threading.Event()
        self._check = check

    def cancel(self) -> None:
        self._event.set()

    @property
    def cancelled(self) -> bool:
        return self._event.is_set() or (self._check is not None and self._check())

    def raise_if_cancelled(self) -> None:
        if self.cancelled:
            raise Cancelled("the run was cancelled")


ProgressCallback = Callable[[float, str], None]


class Progress:
    """Progress of a run: a fraction 0-1 and the current step in words.

    `span(start, end)` gives a child whose 0-1 maps onto [start, end] of this one, so a
    sub-routine (the encoder initialization inside another sequence) reports its own 0-1.
    """

    def __init__(self, report: ProgressCallback | None = None, token: CancelToken | None = None,
                 start: float = 0.0, end: float = 1.0, prefix: str = ""):
        self.token = token or CancelToken()
        self._report = report
        self._start, self._end = start, end
        self._prefix = prefix
        self.fraction = start
        self.step = ""

    def __call__(self, fraction: float, step: str | None = None) -> None:
        self.update(fraction, step)

    def update(self, fraction: float, step: str | None = None) -> None:
        self.token.raise_if_cancelled()
        f = min(max(float(fraction), 0.0), 1.0) if math.isfinite(fraction) else 0.0
        self.fraction = self._start + (self._end - self._start) * f
        if step is not None:
            self.step = self._prefix + step
        if self._report is not None:
            self._report(self.fraction, self.step)

    def check(self) -> None:
        self.token.raise_if_cancelled()

    def span(self, start: float, end: float, prefix: str = "") -> "Progress":
        a = self._start + (self._end - self._start) * start
        b = self._start + (self._end - self._start) * end
        return Progress(self._report, self.token, a, b, self._prefix + prefix)


# -- results -----------------------------------------------------------------------------------
ChartKind = Literal["line", "scatter"]


@dataclass(frozen=True)
class ChartSpec:
    """One chart: y columns drawn against one x column (all of the same length).

    Missing values are NaN in Python and null in JSON (uPlot draws them as gaps), so points of
    different groups can share one x column, each group in its own y column.
    """

    title: str
    x: str
    y: tuple[str, ...]
    x_label: str
    y_label: str
    kind: ChartKind = "line"
    y_labels: tuple[str, ...] | None = None  # legend entries, one per y column
    y_scale: Literal["linear", "log"] = "linear"
    equal_axes: bool = False  # x-y position plots: same scale on both axes

    def to_json(self) -> dict:
        return {"title": self.title, "kind": self.kind, "x": self.x, "y": list(self.y),
                "x_label": self.x_label, "y_label": self.y_label,
                "y_labels": list(self.y_labels) if self.y_labels else list(self.y),
                "y_scale": self.y_scale, "equal_axes": self.equal_axes}

    @classmethod
    def from_json(cls, d: dict) -> "ChartSpec":
        return cls(title=d["title"], x=d["x"], y=tuple(d["y"]), x_label=d["x_label"], y_label=d["y_label"],
                   kind=d.get("kind", "line"), y_labels=tuple(d["y_labels"]) if d.get("y_labels") else None,
                   y_scale=d.get("y_scale", "linear"), equal_axes=d.get("equal_axes", False))


def json_safe(value: Any) -> Any:
    """Plain JSON types only: numpy scalars and arrays to Python, NaN and infinities to None."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, BaseModel):
        return json_safe(value.model_dump(mode="json"))
    raise TypeError(f"not JSON-safe: {type(value).__name__}")


@dataclass
class Result:
    summary: dict
    series: dict[str, list] = field(default_factory=dict)
    charts: list[ChartSpec] = field(default_factory=list)

    def __post_init__(self):
        self.summary = json_safe(self.summary)
        # Numeric columns only; None and NaN both become null.
        self.series = {name: json_safe(np.asarray(col, dtype=float).ravel()) for name, col in self.series.items()}
        self.validate()

    def validate(self) -> None:
        """Every chart names existing columns of one length; raises ValueError otherwise."""
        for chart in self.charts:
            if chart.x not in self.series:
                raise ValueError(f"chart {chart.title!r}: no series {chart.x!r}")
            n = len(self.series[chart.x])
            for y in chart.y:
                if y not in self.series:
                    raise ValueError(f"chart {chart.title!r}: no series {y!r}")
                if len(self.series[y]) != n:
                    raise ValueError(f"chart {chart.title!r}: series {y!r} has {len(self.series[y])} "
                                     f"values, {chart.x!r} has {n}")
            if chart.y_labels is not None and len(chart.y_labels) != len(chart.y):
                raise ValueError(f"chart {chart.title!r}: one legend label per y series")

    def to_json(self) -> dict:
        return {"summary": self.summary, "series": self.series, "charts": [c.to_json() for c in self.charts]}

    @classmethod
    def from_json(cls, d: dict) -> "Result":
        return cls(summary=d["summary"], series={k: list(v) for k, v in d.get("series", {}).items()},
                   charts=[ChartSpec.from_json(c) for c in d.get("charts", [])])


def series_csv(series: dict[str, list]) -> str:
    """The series as CSV, one column each; shorter columns end in empty cells, None is empty."""
    import csv
    import io

    names = list(series)
    rows = max((len(v) for v in series.values()), default=0)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(names)
    for i in range(rows):
        row = []
        for name in names:
            col = series[name]
            v = col[i] if i < len(col) else None
            row.append("" if v is None else repr(float(v)) if isinstance(v, float) else v)
        writer.writerow(row)
    return out.getvalue()


# -- parameters and sequences --------------------------------------------------------------------
class SequenceParams(BaseModel):
    """Base of every sequence's parameters: strict types, unknown fields refused, frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class ParamsInvalid(InvalidInput):
    """Bad parameters for a sequence; `field` names the first bad one, `errors` lists them all."""

    def __init__(self, field_name: str, message: str, errors: list[dict] | None = None):
        super().__init__(field_name, message)
        self.errors = errors or [{"field": field_name, "message": message}]


def validate_params(params_model: type[SequenceParams], values: dict | None) -> SequenceParams:
    """Validate JSON-like values (lists for vectors) against a Params model, naming bad fields."""
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ParamsInvalid("params", f"expected an object of parameters, got {type(values).__name__}")
    try:
        # JSON mode: strict about types, but arrays are fine for tuples, as they come from the API.
        import json

        return params_model.model_validate_json(json.dumps(values, allow_nan=False))
    except ValueError as exc:
        if not isinstance(exc, ValidationError):
            raise ParamsInvalid("params", f"parameters must be finite JSON values ({exc})") from None
        errors = []
        for e in exc.errors():
            name = ".".join(str(p) for p in e["loc"]) or "params"
            msg = e["msg"]
            if e["type"] == "extra_forbidden":
                known = ", ".join(params_model.model_fields)
                msg = f"unknown parameter; the parameters are: {known}"
            errors.append({"field": name, "message": msg})
        first = errors[0]
        text = "; ".join(f"{e['field']}: {e['message']}" for e in errors[1:])
        return_msg = first["message"] + (f" (also {text})" if text else "")
        raise ParamsInvalid(first["field"], return_msg, errors) from None


class Sequence(ABC):
    """One lab procedure. Subclasses set the class attributes and implement `run`."""

    name: ClassVar[str]
    title: ClassVar[str]
    thesis_section: ClassVar[str]
    description: ClassVar[str]
    Params: ClassVar[type[SequenceParams]]

    @abstractmethod
    def run(self, station, params: SequenceParams, progress: Progress) -> Result:
        """Run the procedure on `station`; report progress; return the result."""

    @classmethod
    def describe(cls) -> dict:
        """Name, section, description and the JSON schema of the parameters (GET /api/sequences)."""
        return {"name": cls.name, "title": cls.title, "thesis_section": cls.thesis_section,
                "description": cls.description, "params_schema": cls.Params.model_json_schema()}


def execute(sequence: Sequence, station, params: SequenceParams, report: ProgressCallback | None = None,
            token: CancelToken | None = None) -> Result:
    """Run a sequence with one cancel token shared by its progress reporter and its station."""
    progress = Progress(report, token)
    station.bind_cancel(progress.token)
    progress.update(0.0, "starting")
    result = sequence.run(station, params, progress)
    progress.update(1.0, "done")
    return result
