"""Typed, validated parameter sets loaded from ``config/*.yaml`` (MODEL.md §8, §9).

Every physical parameter of the twin has one source of truth: a YAML file such as
``config/fish.yaml``. :func:`load_params` turns it into a frozen :class:`FishParams`; a missing
key, an unknown key, a wrong type or a value outside its physical range raises
:class:`ParameterError` naming the key and the value, and nothing is half-loaded.
All values are SI (m, kg, kg m², Pa, N m, W, kg/m³).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

import yaml

from fish_twin.model.errors import ParameterError
from fish_twin.model.uncertainty import ParameterUncertainty, names_known, uncertainty_from_mapping
from fish_twin.paths import config_file

__all__ = [
    "ChordLength",
    "FishParams",
    "FluidParams",
    "Hydrodynamics",
    "LinkParams",
    "ModelConvention",
    "ModelOptions",
    "MotorParams",
    "ReactiveParams",
    "SpineParams",
    "TransmissionParams",
    "default_params_path",
    "load_params",
    "params_from_mapping",
    "params_to_mapping",
]


class ModelConvention(str, enum.Enum):
    """Transmission convention of MODEL.md §4 (M10–M11)."""

    PAPER = "paper"
    """The paper as printed: c_J = 1, s_J = −1."""
    ENERGY_CONSISTENT = "energy_consistent"
    """c_J = ½ (τJ1 is conjugate to q1 = β/2) and s_J = +1 (a Newtonian reel)."""

    @property
    def joint_torque_factor(self) -> float:
        """c_J in M10 [-]."""
        return 1.0 if self is ModelConvention.PAPER else 0.5

    @property
    def reel_inertia_sign(self) -> float:
        """s_J in M11 [-]."""
        return -1.0 if self is ModelConvention.PAPER else 1.0


class ChordLength(str, enum.Enum):
    """Chord of the AES (M3): constant l1 = l_T1 (the paper's Jacobians) or the arc chord."""

    CONSTANT = "constant"
    ARC = "arc"


class Hydrodynamics(str, enum.Enum):
    """Fin hydrodynamics: the printed Morison model or MODEL.md §9's reactive extension."""

    MORISON = "morison"
    MORISON_REACTIVE = "morison_reactive"


def _p(unit: str, minimum: float | None = None, *, strict: bool = True,
       maximum: float | None = None, doc: str = "") -> Any:
    """Field metadata: unit and admissible range (``strict``: minimum excluded)."""
    return field(metadata={"unit": unit, "min": minimum, "strict": strict,
                           "max": maximum, "doc": doc})


@dataclass(frozen=True)
class ModelOptions:
    """Model options (MODEL.md §3, §4, §9)."""

    model_convention: ModelConvention = field(default=ModelConvention.PAPER)
    chord_length: ChordLength = field(default=ChordLength.CONSTANT)
    hydrodynamics: Hydrodynamics = field(default=Hydrodynamics.MORISON)


@dataclass(frozen=True)
class SpineParams:
    """Spring-steel spines: AES (active, l_T1, w_T1, d_T1) and PES (passive, l_T2, w_T2, d_T2)."""

    youngs_modulus: float = _p("Pa", 0.0)
    aes_length: float = _p("m", 0.0)
    aes_width: float = _p("m", 0.0)
    aes_thickness: float = _p("m", 0.0)
    pes_length: float = _p("m", 0.0)
    pes_width: float = _p("m", 0.0)
    pes_thickness: float = _p("m", 0.0)
    buckling_length_factor: float = _p("-", 0.0)
    stock_thickness_step: float = _p("m", 0.0)
    pes_damping: float = field(default=0.0, metadata={
        "unit": "N m s", "min": 0.0, "strict": False, "max": None, "optional": True,
        "doc": "viscous (Kelvin–Voigt) damping c_s of the PES joint, torque c_s θ̇s (fish_twin extension, "
               "docs/calibration.md); optional, 0 = the paper's model"})


@dataclass(frozen=True)
class TransmissionParams:
    """Eccentric, slide way and reel (M1, M2, M11)."""

    eccentric_ratio: float = _p("-", 0.0, maximum=1.0, doc="a = d1/d2, must be < 1")
    reel_ratio: float = _p("-", 0.0)
    reel_inertia: float = _p("kg m^2", 0.0, strict=False)
    slide_inertia: float = _p("kg m^2", 0.0, strict=False)
    pendulum_inertia: float = _p("kg m^2", 0.0, strict=False)

    @property
    def drive_inertia(self) -> float:
        """J = J_R + J_S + J_P [kg m²] (M11)."""
        return self.reel_inertia + self.slide_inertia + self.pendulum_inertia


@dataclass(frozen=True)
class MotorParams:
    """Motor limits (M17, M20)."""

    torque_max: float = _p("N m", 0.0)
    power_allowable: float = _p("W", 0.0)


@dataclass(frozen=True)
class FluidParams:
    """Surrounding fluid."""

    density: float = _p("kg/m^3", 0.0)


@dataclass(frozen=True)
class LinkParams:
    """A rigid link with Morison added mass and quadratic drag (M4, M6)."""

    mass: float = _p("kg", 0.0)
    added_mass_coefficient: float = _p("-", 0.0, strict=False)
    com_distance: float = _p("m", 0.0)
    inertia: float = _p("kg m^2", 0.0, strict=False)
    normal_drag_area: float = _p("m^2", 0.0, strict=False)
    tangential_drag_area: float = _p("m^2", 0.0, strict=False)

    @property
    def total_mass(self) -> float:
        """M_i = m_i (1 + c_m,i) [kg]: translational mass with added mass (MODEL.md §3)."""
        return self.mass * (1.0 + self.added_mass_coefficient)


@dataclass(frozen=True)
class ReactiveParams:
    """Strip drag and Lighthill reactive force (MODEL.md §9)."""

    gauss_points: int = _p("-", 1.0, strict=False, maximum=64.0)
    fin_length: float = _p("m", 0.0)
    trailing_edge_added_mass: float = _p("kg/m", 0.0, strict=False)


@dataclass(frozen=True)
class FishParams:
    """The whole parameter set of one fish (MODEL.md §8)."""

    model: ModelOptions
    spine: SpineParams
    transmission: TransmissionParams
    motor: MotorParams
    fluid: FluidParams
    aes_link: LinkParams
    fin_link: LinkParams
    reactive: ReactiveParams
    provenance: Mapping[str, str] = field(default_factory=dict)
    source: str = "<mapping>"
    uncertainty: ParameterUncertainty | None = None
    """Posterior covariance of the calibrated parameters (:mod:`fish_twin.model.uncertainty`)."""

    @property
    def aes_stiffness(self) -> float:
        """κ1 = E w_T1 d_T1³ / (12 l_T1) of the installed AES [N m] (MODEL.md §1)."""
        s = self.spine
        return s.youngs_modulus * s.aes_width * s.aes_thickness**3 / (12.0 * s.aes_length)

    @property
    def pes_stiffness(self) -> float:
        """κ2 = E w_T2 d_T2³ / (12 l_T2) of the installed PES [N m] (MODEL.md §1)."""
        s = self.spine
        return s.youngs_modulus * s.pes_width * s.pes_thickness**3 / (12.0 * s.pes_length)

    def replace(self, **changes: Any) -> FishParams:
        """A validated copy with dotted keys changed, e.g. ``replace(**{"spine.aes_thickness": 5e-4})``.

        Raises :class:`ParameterError` if a key is unknown or a value is invalid.
        """
        data = params_to_mapping(self)
        for dotted, value in changes.items():
            section, _, key = dotted.partition(".")
            if section not in data or not isinstance(data[section], dict) or key not in data[section]:
                raise ParameterError(f"{dotted}: unknown parameter")
            data[section][key] = value.value if isinstance(value, enum.Enum) else value
        return params_from_mapping(data, source=self.source)


_SECTIONS: dict[str, type] = {
    "model": ModelOptions,
    "spine": SpineParams,
    "transmission": TransmissionParams,
    "motor": MotorParams,
    "fluid": FluidParams,
    "aes_link": LinkParams,
    "fin_link": LinkParams,
    "reactive": ReactiveParams,
}

T = TypeVar("T")


def _check_number(where: str, value: Any, meta: Mapping[str, Any], integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = " (YAML reads an exponent without a sign or dot as text: write e.g. 1.97e+11)"
            except ValueError:
                pass
        raise ParameterError(f"{where} = {value!r}: must be {kind} ({meta['unit']}){hint}")
    if integer and not isinstance(value, int):
        raise ParameterError(f"{where} = {value!r}: must be an integer")
    if not math.isfinite(value):
        raise ParameterError(f"{where} = {value!r}: must be finite ({meta['unit']})")
    lo, hi = meta["min"], meta["max"]
    if lo is not None:
        if meta["strict"] and not value > lo:
            raise ParameterError(f"{where} = {value!r}: must be > {lo:g} ({meta['unit']})")
        if not meta["strict"] and not value >= lo:
            raise ParameterError(f"{where} = {value!r}: must be >= {lo:g} ({meta['unit']})")
    if hi is not None:
        # ranges with a maximum are open at the top for floats (a < 1), closed for integers.
        bad = value > hi if integer else value >= hi
        if bad:
            raise ParameterError(f"{where} = {value!r}: must be {'<=' if integer else '<'} {hi:g}")
    return int(value) if integer else float(value)


def _build_section(name: str, cls: type[T], raw: Any, source: str) -> T:
    where0 = f"{source}: {name}"
    if not isinstance(raw, Mapping):
        raise ParameterError(f"{where0}: must be a mapping of keys to values, got {raw!r}")
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(map(str, raw)) - names)
    if unknown:
        raise ParameterError(f"{where0}: unknown key(s) {', '.join(unknown)} "
                             f"(known: {', '.join(sorted(names))})")
    optional = {f.name for f in fields(cls) if f.metadata.get("optional")}  # type: ignore[arg-type]
    missing = sorted(names - set(map(str, raw)) - optional)
    if missing:
        raise ParameterError(f"{where0}: missing key(s) {', '.join(missing)}")
    values: dict[str, Any] = {}
    for f in fields(cls):  # type: ignore[arg-type]
        if f.name not in raw:
            values[f.name] = f.default                  # an optional key
            continue
        value = raw[f.name]
        where = f"{source}: {name}.{f.name}"
        if isinstance(f.default, enum.Enum):
            enum_cls = type(f.default)
            allowed = [m.value for m in enum_cls]
            if value not in allowed:
                raise ParameterError(f"{where} = {value!r}: must be one of {', '.join(allowed)}")
            values[f.name] = enum_cls(value)
        else:
            values[f.name] = _check_number(where, value, f.metadata, f.type in ("int", int))
    return cls(**values)


def params_from_mapping(data: Any, *, source: str = "<mapping>") -> FishParams:
    """Validate a parsed parameter document (the structure of ``config/fish.yaml``)."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: the file must hold a mapping of sections, got {data!r}")
    known = set(_SECTIONS) | {"provenance", "uncertainty"}
    unknown = sorted(set(map(str, data)) - known)
    if unknown:
        raise ParameterError(f"{source}: unknown section(s) {', '.join(unknown)} "
                             f"(known: {', '.join(sorted(known))})")
    missing = sorted(set(_SECTIONS) - set(map(str, data)))
    if missing:
        raise ParameterError(f"{source}: missing section(s) {', '.join(missing)}")
    sections: dict[str, Any] = {name: _build_section(name, cls, data[name], source)
                                for name, cls in _SECTIONS.items()}
    provenance = data.get("provenance") or {}
    if not isinstance(provenance, Mapping):
        raise ParameterError(f"{source}: provenance must be a mapping, got {provenance!r}")
    uncertainty = None
    if data.get("uncertainty") is not None:
        uncertainty = uncertainty_from_mapping(data["uncertainty"], source)
        names_known(data, uncertainty, source)
    return FishParams(**sections, provenance={str(k): str(v) for k, v in provenance.items()},
                      source=source, uncertainty=uncertainty)


def params_to_mapping(params: FishParams) -> dict[str, Any]:
    """The plain-data form of ``params`` (enums as strings), loadable by :func:`params_from_mapping`."""
    out: dict[str, Any] = {"provenance": dict(params.provenance)}
    for name in _SECTIONS:
        section = getattr(params, name)
        out[name] = {k: (v.value if isinstance(v, enum.Enum) else v)
                     for k, v in dataclasses.asdict(section).items()}
    if params.uncertainty is not None:
        out["uncertainty"] = params.uncertainty.to_mapping()
    return out


def default_params_path() -> Path:
    """``config/fish.yaml`` of the repository."""
    candidate = config_file("fish.yaml")
    if candidate.is_file():
        return candidate
    raise ParameterError(f"{candidate} not found: pass a parameter file explicitly")


def load_params(path: str | Path | None = None) -> FishParams:
    """Load and validate a parameter file (default ``config/fish.yaml``).

    Raises
    ------
    ParameterError
        If the file cannot be read or parsed, or any key is missing, unknown, mistyped or
        out of range. The message names the file, the key and the value.
    """
    p = Path(path) if path is not None else default_params_path()
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"{p}: cannot read parameter file: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{p}: not valid YAML: {exc}") from None
    return params_from_mapping(data, source=str(p))
