"""Settings of the console service: one model, filled from arguments and WINGBOX_* variables.

A plain pydantic model rather than pydantic-settings (one fewer dependency): `from_env()` reads
the WINGBOX_* variables; `wingbox serve` arguments override them. The API injects it through
`deps.get_settings`, so tests can override it with `app.dependency_overrides`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError

ENV_PREFIX = "WINGBOX_"


class ServiceSettings(BaseModel):
    """Where the service listens, how fast the loop runs, which simulated lab it drives."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    host: str = Field("127.0.0.1", min_length=1, description="Address the API and the 3D viewer bind to")
    port: int = Field(8000, ge=0, le=65535, description="Port of the API and the browser console")
    viewer_port: int = Field(8080, ge=0, le=65535, description="Port of the viser 3D view")
    viewer: bool = Field(True, description="Start the viser 3D view (tests switch it off)")
    rate_hz: float = Field(100.0, ge=10.0, le=1000.0, allow_inf_nan=False,
                           description="Control loop rate, Hz (the controller's loop_rate_hz)")
    seed: int = Field(0, description="Seed of the simulated lab (arm defects, noise, power-on pose)")
    data_dir: Path = Field(Path("data"), description="Directory for results and logs")
    switch_interval_s: float = Field(0.0005, gt=0.0, le=0.1, allow_inf_nan=False,
                                     description="sys.setswitchinterval while serving: how soon the "
                                                 "control thread gets the GIL from the web threads")
    tracker_interval_s: float = Field(0.05, gt=0.0, le=10.0, allow_inf_nan=False,
                                      description="How often the loop measures the tip SMR with the tracker, s")
    auth: bool = Field(True, description="Operator auth: motion and settings commands need the bearer token "
                                         "(off only with --no-auth, on loopback unless --allow-remote-no-auth)")
    token: str | None = Field(None, min_length=8, max_length=256, pattern=r"^[A-Za-z0-9._~+/=-]+$",
                              repr=False, description="The operator token (WINGBOX_TOKEN); generated at start when unset")
    allow_remote_no_auth: bool = Field(False, description="Allow auth off on an address other machines can reach")
    control_timeout_s: float = Field(30.0, gt=0.0, le=86400.0, allow_inf_nan=False,
                                     description="Mastership: control is released after its holder sends no "
                                                 "command for this long, s")
    watchdog_s: float = Field(0.25, gt=0.0, le=10.0, allow_inf_nan=False,
                              description="A control tick whose compute takes longer than this is a protective "
                                          "stop, s (above this machine's scheduling stalls of up to ~150 ms)")

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides) -> "ServiceSettings":
        """WINGBOX_HOST, WINGBOX_PORT, WINGBOX_VIEWER_PORT, WINGBOX_RATE_HZ (or WINGBOX_RATE),
        WINGBOX_SEED, WINGBOX_DATA_DIR, ...; `overrides` (not None) win over the environment."""
        environ = os.environ if environ is None else environ
        values: dict[str, object] = {}
        for name in cls.model_fields:
            key = ENV_PREFIX + name.upper()
            if environ.get(key):  # set and not empty (WINGBOX_TOKEN= means: generate one)
                values[name] = environ[key]
        if "rate_hz" not in values and ENV_PREFIX + "RATE" in environ:
            values["rate_hz"] = environ[ENV_PREFIX + "RATE"]
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls.model_validate(values)


def describe_error(exc: ValidationError) -> str:
    """One line per bad setting, naming the WINGBOX_ variable or option."""
    lines = []
    for err in exc.errors(include_input=False):
        name = ".".join(str(p) for p in err["loc"])
        lines.append(f"{name} (--{name.replace('_', '-')} or {ENV_PREFIX}{name.upper()}): {err['msg']}")
    return "; ".join(lines)
