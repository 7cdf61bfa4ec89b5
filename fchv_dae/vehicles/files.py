"""A vehicle from a TOML file: a registered base vehicle, its builder's options and
parameter values with units (``examples/my_vehicle.toml``)::

    [vehicle]
    base = "paper_fchv"          # a registered vehicle (fchv vehicles)
    name = "my_car"              # optional: the name its runs carry
    [options]                    # the base builder's options
    controller = "ecms"
    [parameters]
    "body.mass" = "1500 kg"      # a quantity, converted to the parameter's unit
    "stack.n_cells" = 110        # a number: in the parameter's own unit

The file is validated by pydantic (unknown keys refused) and every error is one
:class:`~fchv_dae.errors.ParameterError` line naming the file and the field. Each
parameter is checked at load time: its path (the vehicle's synonyms accepted), its
unit's dimension, its bounds and integrality, then the components' assertions.

The values become the vehicle's defaults through the core's own mechanism,
:meth:`Component.set_value` on the component that declares the parameter, as if
it had been built with them (``Battery(soc0=0.6)``): the compiled model carries them
(and its cache key, the component tree, tells this vehicle from the base), so
``fd.simulate(v, "NEDC")`` uses them without ``params``, ``params`` still override
them, and ``fchv params --vehicle my_car.toml`` lists them as defaults.

Use it as ``fchv simulate --vehicle my_car.toml``, ``[study] vehicle = "my_car.toml"``
(relative to the study file, else to the current folder) or
``fchv_dae.vehicles.get("my_car.toml")`` / :func:`~fchv_dae.vehicles.from_file`.
"""

from __future__ import annotations

import difflib
import inspect
import tomllib
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..core.quantities import to_unit
from ..errors import ParameterError, validation_message

#: the file suffix that makes a vehicle name a path (``vehicles.get("car.toml")``)
SUFFIX = ".toml"


class _Model(BaseModel):
    # as the study files' models: extra keys refused, TOML types as they are
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class VehicleTable(_Model):
    base: str = Field(min_length=1)
    name: str | None = Field(None, min_length=1, max_length=100)
    description: str = ""


class VehicleFile(_Model):
    vehicle: VehicleTable
    options: dict[str, str | bool | int | float] = {}
    parameters: dict[str, float | int | str] = {}


def is_file_name(name) -> bool:
    """Whether a vehicle name is a file path (it ends in ``.toml``)."""
    return isinstance(name, str | Path) and str(name).lower().endswith(SUFFIX)


def read(path: str | Path) -> VehicleFile:
    """The validated contents of a vehicle file (nothing built)."""
    path = Path(path)
    where = str(path)
    if path.suffix.lower() != SUFFIX:
        raise ParameterError(f"vehicle file {where!r}: not a .toml file")
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ParameterError(f"vehicle file {where!r} not found (a registered vehicle name "
                             "or a .toml vehicle file; see fchv vehicles)") from None
    except OSError as exc:
        raise ParameterError(f"vehicle file {where!r}: cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{where}: not UTF-8 text (byte {exc.start}); save the vehicle "
                             "file as UTF-8") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{where}: TOML syntax error: {exc}; fix the file") from None
    try:
        return VehicleFile.model_validate(data)
    except ValidationError as exc:
        raise ParameterError(f"{where}: {_explain(exc)}") from None


def _explain(exc: ValidationError) -> str:
    """The first errors of a validation, one line, as the study files' (``field: msg``)."""
    return validation_message(exc, {"vehicle", "options", "parameters",
                                    *VehicleTable.model_fields})


def _build(base: str, options: dict, where: str, registry: dict, get):
    if is_file_name(base):
        raise ParameterError(f"{where}: vehicle.base: {base!r} is a file; the base is a "
                             "registered vehicle (fchv vehicles)")
    try:
        build = registry[base.lower()][0]
    except KeyError:
        try:
            get(base)
        except ParameterError as exc:  # the registry's message, with close matches
            raise ParameterError(f"{where}: vehicle.base: {exc}") from None
    try:
        known = [n for n, p in inspect.signature(build).parameters.items()
                 if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        takes_any = any(p.kind == p.VAR_KEYWORD
                        for p in inspect.signature(build).parameters.values())
    except (TypeError, ValueError):
        known, takes_any = [], True
    for key in options:
        if not takes_any and key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ParameterError(f"{where}: options.{key}: not an option of {base}; {hint}"
                                 f"known: {', '.join(known) or '(none)'}")
    try:
        return build(**options)
    except ParameterError as exc:
        raise ParameterError(f"{where}: options: {exc}") from None


def _declaration(vehicle, path: str):
    comp = vehicle
    *parts, leaf = path.split(".")
    for part in parts:
        comp = comp.children[part]
    return comp, leaf, comp.declarations()[leaf]


def _row_of(veh, rows: dict, p: str, field: str, base: str) -> dict:
    """The parameter table's row of ``p``, or a one-line error: a parameter of another
    controller, a misspelt one (the close names), a derived one."""
    row = rows.get(p)
    hint = getattr(veh, "path_hint", lambda _: None)(p) if row is None else None
    if hint:  # (a parameter of another controller)
        raise ParameterError(f"{field}: {hint}")
    if row is None:
        close = difflib.get_close_matches(p, list(rows), n=2, cutoff=0.6)
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else \
            "; see fchv params"
        raise ParameterError(f"{field}: not a parameter of {base}{hint}")
    if row["derived"]:
        raise ParameterError(f"{field}: derived ({p} = {row['derived']}), "
                             "set its sources instead")
    return row


def _checked_value(value, row: dict, decl, field: str) -> float:
    """``value`` (a number or a quantity with a unit) in the parameter's unit, checked:
    finite, whole where the parameter is an integer, inside its bounds."""
    v = to_unit(value, row["unit"], field)
    try:
        v = float(v)
    except (TypeError, ValueError):  # (to_unit returns numbers only)
        raise ParameterError(f"{field}: {value!r} is not a number") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise ParameterError(f"{field}: {value!r} is not finite")
    if getattr(decl, "integer", False) and v != round(v):
        raise ParameterError(f"{field} = {value!r} must be a whole number "
                             f"({row['description']})")
    lo, hi = row["bounds"]
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ParameterError(f"{field} = {value!r} is outside its bounds "
                             f"[{lo if lo is not None else '-inf'}, "
                             f"{hi if hi is not None else 'inf'}] {row['unit']}")
    return v


def load(path: str | Path, registry: dict, get, **options):
    """The vehicle a TOML file declares (module docstring), its base built from
    ``registry`` (name -> (builder, ...); ``get``: the registry's lookup, for its
    message on an unknown name); ``options`` override the file's ``[options]``
    (``controller=`` from ``--controller`` or a study). Public:
    :func:`fchv_dae.vehicles.from_file`."""
    from .parameters import parameter_table

    spec = read(path)
    where = str(path)
    veh = _build(spec.vehicle.base, {**spec.options, **options}, where, registry, get)
    resolve = getattr(veh, "resolve_path", None)
    rows = {r["path"]: r for r in parameter_table(veh)}
    for given, value in spec.parameters.items():
        p = resolve(given) if resolve is not None else given
        field = f'{where}: parameters."{given}"'
        row = _row_of(veh, rows, p, field, spec.vehicle.base)
        comp, leaf, decl = _declaration(veh, p)
        comp.set_value(leaf, _checked_value(value, row, decl, field))
    from ..core.component import check_assertions

    try:
        check_assertions(veh, {r["path"]: r["default"] for r in parameter_table(veh)})
    except ParameterError as exc:
        raise ParameterError(f"{where}: parameters: {exc}") from None
    if spec.vehicle.name:
        object.__setattr__(veh, "_name", spec.vehicle.name)
    # what a saved run says about its vehicle (simulate adds it to the attributes;
    # presentation() reads the base from it). Not the file's path: the tree is the
    # compiled model's cache key, and the same vehicle in another folder is the same
    veh.vehicle_origin = {"vehicle_base": spec.vehicle.base.lower()}
    return veh
