"""The firmware's parameter store: typed definitions, bounded set, atomic save (MAVLink PARAM protocol backing).

Values are SI (seconds, radians, m/s, the gains' own units); each definition names
its unit.  REAL32 values are kept rounded to float32, exactly what a PARAM_VALUE
carries, so a value read back over MAVLink compares equal to the stored one and a
bound compares against what the wire can express.  INT32 values are integers.

The file (:mod:`firmware.params_file`) holds only the values that differ from the defaults
(the defaults come from the vehicle and gains files, so a changed gains file reaches every
vehicle that has not overridden that parameter).  A file that is corrupt, names an unknown
parameter or holds a value that does not pass :meth:`ParamStore.set` raises
:class:`ParamStoreError` naming the file, the line and the key: the firmware must not start on
it; nor on a path it could not save to.  Leftover temporary files of killed saves are removed at
start.  :meth:`ParamStore.save` writes atomically (a power loss leaves the old or the new file,
never a mix); :meth:`ParamStore.save_later` hands the values to a writer thread (the 300 Hz loop's
way: the write and its fsyncs stay off the cycle) and :meth:`ParamStore.take_save_error` tells
what failed later; :meth:`ParamStore.close` writes what is pending.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence, Union

import numpy as np
from pymavlink.dialects.v20 import common as _common

from firmware import params_file

MAV_PARAM_TYPE_INT32 = _common.MAV_PARAM_TYPE_INT32
MAV_PARAM_TYPE_REAL32 = _common.MAV_PARAM_TYPE_REAL32

NAME_MAX = 16
"""PARAM_VALUE.param_id is char[16]."""

Value = Union[int, float]


class ParamStoreError(ValueError):
    """An invalid parameter file or definition; the message is for a person."""


def _f32(x: float) -> float:
    return float(np.float32(x))


@dataclass(frozen=True)
class ParamDef:
    """One parameter: name (<= 16 chars), MAV_PARAM_TYPE (REAL32 or INT32), default, bounds, unit, description."""
    name: str
    type: int
    default: Value
    min: Value
    max: Value
    unit: str
    description: str

    def __post_init__(self) -> None:
        if not (0 < len(self.name) <= NAME_MAX and self.name.isascii() and self.name.isprintable()):
            raise ParamStoreError(f"parameter name '{self.name}': must be 1..{NAME_MAX} printable ASCII characters")
        if self.type not in (MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT32):
            raise ParamStoreError(f"{self.name}: type {self.type} is neither REAL32 nor INT32")
        conv = _f32 if self.type == MAV_PARAM_TYPE_REAL32 else int
        for field in ("default", "min", "max"):
            object.__setattr__(self, field, conv(getattr(self, field)))
        if not self.min <= self.default <= self.max:
            raise ParamStoreError(f"{self.name}: default {self.default:g} is outside [{self.min:g}, {self.max:g}]")

    def check(self, value: object) -> tuple[Value | None, str]:
        """(the value as stored, "") if ``value`` is acceptable, else (None, a human reason)."""
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            return None, f"{self.name}: {value!r} is not a number"
        try:
            finite = math.isfinite(value)
        except OverflowError:                 # an int beyond float range
            finite = False
        if not finite:
            return None, f"{self.name}: {value} is not a finite number"
        if self.type == MAV_PARAM_TYPE_INT32:
            if value != int(value):
                return None, f"{self.name} is an integer parameter: {value:g} is not an integer"
            v: Value = int(value)
        else:
            v = _f32(value)
        unit = f" {self.unit}" if self.unit else ""
        if v < self.min:
            return None, f"{self.name}: {v:g}{unit} is below the minimum {self.min:g}{unit}"
        if v > self.max:
            return None, f"{self.name}: {v:g}{unit} is above the maximum {self.max:g}{unit}"
        return v, ""


class ParamStore:
    """Typed, bounded parameter values, persisted (as the diff to the defaults) to a JSON file.

    ``path`` None keeps the store in memory only (``save`` does nothing).
    """

    def __init__(self, defs: Sequence[ParamDef], path: str | Path | None = None):
        self._defs = tuple(defs)
        self._index = {d.name: i for i, d in enumerate(self._defs)}
        if len(self._index) != len(self._defs):
            dup = sorted({d.name for d in self._defs if sum(e.name == d.name for e in self._defs) > 1})
            raise ParamStoreError(f"duplicate parameter definitions: {', '.join(dup)}")
        self._values: dict[str, Value] = {d.name: d.default for d in self._defs}
        self.version = 0
        """Counts the values set: a reader that caches derived values compares it instead of every value."""
        self.path = Path(path) if path is not None else None
        self._writer: params_file.Writer | None = None
        if self.path is not None:
            try:
                params_file.check_writable(self.path)
            except params_file.ParamFileError as exc:
                raise ParamStoreError(str(exc)) from None
            params_file.remove_leftovers(self.path)
            if self.path.exists():
                self._load(self.path)

    # ------------------------------------------------------------------ access
    def __len__(self) -> int:
        return len(self._defs)

    def __iter__(self) -> Iterator[str]:
        return (d.name for d in self._defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> Value:
        return self._values[name]

    def get(self, name: str) -> Value:
        """The current value (KeyError for an unknown name)."""
        return self._values[name]

    def definition(self, key: str | int) -> ParamDef:
        """The definition by name or by index (KeyError / IndexError when there is none)."""
        return self._defs[self._index[key] if isinstance(key, str) else key]

    def index(self, name: str) -> int:
        """The index of ``name`` in definition order (PARAM_VALUE.param_index)."""
        return self._index[name]

    @property
    def definitions(self) -> tuple[ParamDef, ...]:
        return self._defs

    def set(self, name: str, value: object) -> tuple[bool, str]:
        """Set one value in memory: (True, "") or (False, reason); a refused value leaves the old one."""
        if name not in self._index:
            return False, f"unknown parameter '{name}'"
        v, reason = self._defs[self._index[name]].check(value)
        if v is None:
            return False, reason
        self._values[name] = v
        self.version += 1
        return True, ""

    def diff(self) -> dict[str, tuple[Value, Value]]:
        """{name: (default, value)} of every parameter whose value is not its default."""
        return {d.name: (d.default, self._values[d.name]) for d in self._defs if self._values[d.name] != d.default}

    # ------------------------------------------------------------------ file
    def _load(self, path: Path) -> None:
        try:
            values, text = params_file.read_values(path)
        except params_file.ParamFileError as exc:
            raise ParamStoreError(str(exc)) from None
        for name, value in values.items():
            ok, reason = self.set(name, value)
            if not ok:
                raise ParamStoreError(f"{path}:{params_file.line_of(text, name)}: values.{name}: {reason}")

    def _changed(self) -> dict:
        return {d.name: v for d in self._defs if (v := self._values[d.name]) != d.default}

    def save(self) -> None:
        """Write the non-default values now, atomically; raises OSError if the file cannot be written
        (the old file is then left as it was)."""
        if self.path is not None:
            params_file.write_atomic(self.path, params_file.render(self._changed()))

    def save_later(self) -> None:
        """Save the values as they are now, in the writer thread; returns at once."""
        if self.path is None:
            return
        if self._writer is None:
            self._writer = params_file.Writer(self.path)
        self._writer.request(self._changed())

    def take_save_error(self) -> str | None:
        """Why the last save of :meth:`save_later` failed (once; the values stay in use, unsaved), or None."""
        return self._writer.take_error() if self._writer is not None else None

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait for the saves requested so far; False if they did not finish within ``timeout``."""
        return self._writer.flush(timeout) if self._writer is not None else True

    def close(self, timeout: float = 5.0) -> bool:
        """Write what is pending and stop the writer thread."""
        return self._writer.close(timeout) if self._writer is not None else True


# ---------------------------------------------------------------------- the firmware's parameters
LOOP_HZ = 300
"""The firmware's control rate, Hz (firmware/app.py's loop); it bounds the gains below the
discrete-time stability limits."""

_DEG = math.pi / 180.0
_AXES = ("R", "P", "Y")
_VARIANTS = ("full", "disturbance_only")


def attitude_gains(store: ParamStore) -> dict:
    """The attitude ARC's live gains from their parameters: k_eta1, k_eta2 (ATT_KETA1_*, ATT_KETA2_*, roll
    pitch yaw) and eps_eta (ATT_EPS), as :meth:`firmware.control.attitude_arc.AttitudeArc.set_gains` takes them."""
    return {"k_eta1": [float(store.get(f"ATT_KETA1_{a}")) for a in _AXES],
            "k_eta2": [float(store.get(f"ATT_KETA2_{a}")) for a in _AXES],
            "eps_eta": float(store.get("ATT_EPS"))}


def attitude_variant(store: ParamStore) -> str:
    """The attitude ARC variant of ATT_VARIANT ('full' or 'disturbance_only'; it applies at restart)."""
    return _VARIANTS[int(store.get("ATT_VARIANT"))]


def _real(name, default, lo, hi, unit, description) -> ParamDef:
    return ParamDef(name, MAV_PARAM_TYPE_REAL32, default, lo, hi, unit, description)


def _int(name, default, lo, hi, description) -> ParamDef:
    return ParamDef(name, MAV_PARAM_TYPE_INT32, default, lo, hi, "", description)


def firmware_param_defs(vehicle, gains, loop_hz: int = LOOP_HZ) -> list[ParamDef]:
    """The firmware's parameter definitions, defaults from a loaded vehicle and gains file.

    ``vehicle``: params.load_vehicle(...); ``gains``: params.gain_schema.load_gains(...).
    Gain bounds keep the sampled loop stable: k_eta1 dt <= 0.5 (the tracking error
    e_eta decays as exp(-k_eta1 t)), and k_eta2 <= 2 I_axis / dt, the explicit-Euler
    limit of I s_dot = -k_eta2 s at the loop period dt.
    """
    att = gains.attitude
    inertia = (vehicle.inertia.xx, vehicle.inertia.yy, vehicle.inertia.zz)
    defs: list[ParamDef] = []
    for i, axis in enumerate(_AXES):
        defs.append(_real(f"ATT_KETA1_{axis}", att.k_eta1[i], 0.1, 0.5 * loop_hz, "1/s",
                          f"k_eta1 of (4.14), {'roll pitch yaw'.split()[i]}: e_eta decays as exp(-k_eta1 t)"))
    for i, axis in enumerate(_AXES):
        defs.append(_real(f"ATT_KETA2_{axis}", att.k_eta2[i], 1e-3, 2.0 * inertia[i] * loop_hz, "N*m*s/rad",
                          f"k_eta2 of (4.18), {'roll pitch yaw'.split()[i]}: the sliding-variable damping"))
    defs += [
        _real("ATT_EPS", att.eps_eta, 0.1, 1000.0, "W",
              "eps_eta of (4.18): robust gain h_eta^2/(4 eps_eta)"),
        _int("ATT_VARIANT", _VARIANTS.index(att.variant), 0, 1,
             "attitude ARC variant: 0 full Theta_L (4.13)-(4.18), 1 disturbance only (5.4.1) (applies at restart)"),
    ]
    return defs + common_param_defs()


def common_param_defs(telemetry_sys_hz: float = 2.0) -> list[ParamDef]:
    """The parameters of every vehicle family: failsafes, arming, telemetry rates, the system id."""
    return [
        _real("FS_UPLINK_TO", 0.5, 0.05, 5.0, "s",
              "uplink setpoints older than this: level, descend at FS_DESC_RATE, disarm on the ground"),
        _real("FS_ATT_MAX", 75 * _DEG, 10 * _DEG, 89 * _DEG, "rad",
              "roll or pitch beyond this cuts the motors (default 75 deg)"),
        _real("FS_ERR_MAX", 30 * _DEG, 5 * _DEG, 90 * _DEG, "rad",
              "runaway: attitude error beyond this for FS_ERR_TIME cuts the motors (default 30 deg)"),
        _real("FS_ERR_TIME", 0.5, 0.05, 5.0, "s", "how long the attitude error must exceed FS_ERR_MAX"),
        _real("FS_DESC_RATE", 0.5, 0.1, 3.0, "m/s", "descent rate of the uplink-loss failsafe"),
        _int("FS_RESUME", 0, 0, 1, "1: resume the ground's setpoints when the uplink returns; 0: keep descending"),
        _real("ARM_MAX_TILT", 10 * _DEG, 1 * _DEG, 45 * _DEG, "rad",
              "pre-arm: roll and pitch must be within this (default 10 deg)"),
        _real("ARM_AHRS_TO", 0.1, 0.01, 1.0, "s",
              "the AHRS sample must be younger than this to arm; older in flight: motors idle until it is back"),
        _real("TEL_ATT_HZ", 30.0, 0.0, 60.0, "Hz", "ATTITUDE downlink rate (0: off)"),
        _real("TEL_SRV_HZ", 10.0, 0.0, 50.0, "Hz", "SERVO_OUTPUT_RAW downlink rate (0: off)"),
        _real("TEL_SYS_HZ", telemetry_sys_hz, 0.0, 10.0, "Hz", "SYS_STATUS and cycle-timing downlink rate (0: off)"),
        _int("MAV_SYS_ID", 1, 1, 254, "MAVLink system id of the vehicle (applies at restart)"),
    ]

