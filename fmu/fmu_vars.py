"""Variable tables and the FMI binding shared by the FMI 2.0 and FMI 3.0 slaves of dem-cosim.

A slave declares its interface once as a tuple of ``Var``; ``register_fmi2`` and
``register_fmi3`` turn it into pythonfmu / pythonfmu3 variables with the attributes fmpy's
validation wants: outputs ``initial="exact"``, Integer and Boolean outputs and inputs
``variability="discrete"``, parameters ``variability="fixed"``. FMI 2.0 has no units in
pythonfmu, so the unit goes into the description as ``[m]``; it has no arrays either, so a
``Var`` with a ``shape`` is for FMI 3.0 slaves only.

``Fmi2Binding`` and ``Fmi3Binding`` hold everything an FMI 2.0 and an FMI 3.0 slave of ours do
alike (registering the table, initialisation, stepping, pickled FMU state), so a slave script
is its logic mixin, its table and a few class attributes. Both twins of an FMU thus register
the same table and run the same logic.

This module and the tables keyed with it (``CALIBRATION_VARIABLES``, ``SURFACE_VARIABLES``)
shape model descriptions: cosim's script cache and ``fmu.build`` hash it into every FMU's key.
The FMUs import it from the installed dem-cosim as ``fmu.fmu_vars`` (one module for all of
them, package-qualified, so it never clashes with a slave script's top-level module name).
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

Causality = Literal["parameter", "input", "output", "independent"]
VarType = Literal["Real", "Integer", "Boolean", "String"]


@dataclass(frozen=True)
class Var:
    """One FMU variable; the slave holds its value in the attribute of the same name."""

    name: str
    causality: Causality
    type: VarType = "Real"
    unit: str | None = None
    description: str = ""
    shape: tuple[int, ...] = ()
    """Fixed array dimensions (FMI 3.0 only); () for a scalar. The slave holds a numpy array."""

    def text(self) -> str:
        """Description with the unit appended (FMI 2.0 variables carry no unit here)."""
        return f"{self.description} [{self.unit}]" if self.unit else self.description


def register_fmi2(slave: Any, table: tuple[Var, ...]) -> None:
    """Register every variable of ``table`` on a pythonfmu ``Fmi2Slave``."""
    from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Initial

    classes = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
    for var in table:
        if var.shape:
            raise ValueError(f"variable '{var.name}' is an array of shape {var.shape}: FMI 2.0 has no "
                             "arrays; register it on an FMI 3.0 slave only")
        kwargs: dict[str, Any] = {"causality": getattr(Fmi2Causality, var.causality),
                                  "description": var.text() or None}
        if var.causality == "parameter":
            kwargs["variability"] = Fmi2Variability.fixed
        elif var.type in ("Integer", "Boolean", "String"):
            kwargs["variability"] = Fmi2Variability.discrete
        if var.causality == "output":
            kwargs["initial"] = Fmi2Initial.exact
        slave.register_variable(classes[var.type](var.name, **kwargs))


def register_fmi3(slave: Any, table: tuple[Var, ...]) -> None:
    """Register every variable of ``table`` on a pythonfmu3 ``Fmi3Slave``.

    Units stay in the description here too: an FMI 3.0 unit attribute needs a matching
    UnitDefinitions entry, which buys nothing for these few variables.
    """
    from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Variability, Int32, String
    from pythonfmu3.enums import Fmi3Initial
    from pythonfmu3.variables import Dimension

    classes = {"Real": Float64, "Integer": Int32, "Boolean": Boolean, "String": String}
    for var in table:
        kwargs: dict[str, Any] = {"causality": getattr(Fmi3Causality, var.causality),
                                  "description": var.text() or None}
        if var.causality == "parameter":
            kwargs["variability"] = Fmi3Variability.fixed
        elif var.type in ("Integer", "Boolean", "String"):
            kwargs["variability"] = Fmi3Variability.discrete
        else:
            kwargs["variability"] = Fmi3Variability.continuous
        if var.causality == "output":
            kwargs["initial"] = Fmi3Initial.exact
        if var.shape:
            kwargs["dimensions"] = [Dimension(start=str(n)) for n in var.shape]
        slave.register_variable(classes[var.type](var.name, **kwargs))


def names(table: tuple[Var, ...], causality: Causality) -> list[str]:
    """Names of the variables of one causality, in table order."""
    return [v.name for v in table if v.causality == causality]


def check_description(slave: Any, script: str) -> None:
    """Fail clearly if the FMU's modelDescription.xml lists other variables than this code.

    A pythonfmu FMU carries its model description but imports its variable tables from the
    installed dem-cosim at run time; after an update without a rebuild the value references
    would silently point at other variables. Skipped while the FMU is being built.
    """
    import os
    from xml.etree import ElementTree

    resources = getattr(slave, "resources", None)
    path = os.path.join(os.path.dirname(str(resources)), "modelDescription.xml") if resources else ""
    if not path or not os.path.isfile(path):
        return
    built = [v.get("name") for v in ElementTree.parse(path).getroot().iter("ScalarVariable")]
    if not built:  # FMI 3.0 lists typed elements (Float64, Int32, ...) under ModelVariables
        root = ElementTree.parse(path).getroot().find("ModelVariables")
        built = [v.get("name") for v in (root if root is not None else [])]
    now = [v.name for v in slave.vars.values()]
    if built != now:
        raise RuntimeError(
            f"{script}: this FMU was built from another variable table than the installed dem-cosim's "
            f"({len(built)} variables in its modelDescription.xml, {len(now)} now); rebuild it: "
            "`cosim build-fmus`, or delete its copy in ~/.cache/dem-cosim/fmus/")



# --- tables of the DEM FMU beyond fmu.dem_scenes.DEM_VARIABLES --------------------------------

CALIBRATION_VARIABLES: tuple[Var, ...] = (
    Var("material", "parameter", "String", None,
        "calibration scenes' material: proxy, plastic_granulate, wood_pellets, wet_sand (Table 5.1)"),
    Var("material_cof", "parameter", "Real", None, "particle-particle coefficient of friction (Table 5.2)"),
    Var("material_cor", "parameter", "Real", None, "coefficient of restitution (Table 5.2)"),
    Var("material_corf", "parameter", "Real", None, "coefficient of rolling friction (Table 5.2)"),
    Var("material_cohesion", "parameter", "Real", "J/m3", "cohesion energy density (Table 5.2)"),
    Var("material_density", "parameter", "Real", "kg/m3",
        "particle density; 0 = the material's first guess (bulk density / 0.6, 5.2.1)"),
    Var("container_diameter", "parameter", "Real", "m", "cylinder or drum diameter; 0 = the scene's"),
    Var("fill_height", "parameter", "Real", "m", "lifting cylinder: bed height; 0 = the scene's"),
    Var("lift_speed", "parameter", "Real", "m/s", "lifting cylinder: lift speed; 0 = the scene's (12 mm/s)"),
    Var("settle_time", "parameter", "Real", "s",
        "lifting cylinder: longest settling after lifting; 0: scene's"),
    Var("drum_length", "parameter", "Real", "m", "rotating drum: length along its axis; 0 = the scene's"),
    Var("drum_omega", "parameter", "Real", "rad/s", "rotating drum: angular speed; 0 = the scene's (10 rpm)"),
    Var("fill_fraction", "parameter", "Real", None,
        "rotating drum: filled share of the section; 0 = scene's"),
    Var("spin_up_time", "parameter", "Real", "s",
        "rotating drum: turning before the 1st snapshot; 0 = scene's"),
    Var("snapshots", "parameter", "Integer", None, "rotating drum: surface snapshots averaged; 0 = scene's"),
    Var("snapshot_interval", "parameter", "Real", "s", "rotating drum: time between snapshots; 0 = scene's"),
    Var("fill_seed", "parameter", "Integer", None, "seed of the random fill (the fill is cached per seed)"),
    Var("scene_preset", "parameter", "String", None,
        "empty: the scene's defaults; 'live': the live calibration's scene of the material (live_config)"),
    Var("aor_measure", "parameter", "String", None,
        "empty: the preset's; lifting cylinder 'sides' (Fig. 5.12) or 'surface', drum 'faces' or 'surface'"),
    Var("aor_directions", "parameter", "Integer", None,
        "lifting cylinder, 'sides': sides of the heap measured (the reference: 4); 0 = the preset's"),
    Var("aor_heaps", "parameter", "Integer", None,
        "lifting cylinder: heaps averaged (fills of seeds fill_seed, fill_seed + 1, ...); 0: preset's"),
    Var("drum_bed_only", "parameter", "Boolean", None,
        "rotating drum: read the surface as the top of the contiguous bed; false = as the preset"),
    Var("aor_static", "output", "Real", "rad", "static angle of repose (lifting cylinder); 0 until measured"),
    Var("aor_dynamic", "output", "Real", "rad", "dynamic angle of repose (rotating drum); 0 until measured"),
    Var("calibration_phase", "output", "Integer", None,
        "0 lifting / spinning up, 1 settling / taking snapshots, 2 measured (the scene then holds still)"),
    Var("calibration_progress", "output", "Real", None,
        "share of the procedure's longest run done; 1: measured"),
    Var("calibration_valid", "output", "Boolean", None,
        "the angle is a fit to a heap / free surface (false: not yet measured, or no surface to fit)"),
    Var("bulk_density", "output", "Real", "kg/m3", "bulk density of the cylinder's fill (lifting cylinder)"),
)
"""Parameters and outputs of the calibration scenes (reference 5.4.1), ignored by the PSM scene."""

SURFACE_BINS = 64
SURFACE_VARIABLES: tuple[Var, ...] = (
    Var("surface_x", "output", "Real", "m", "bin centres along x of the surface profile",
        shape=(SURFACE_BINS,)),
    Var("surface_z", "output", "Real", "m",
        "highest particle centre per x bin (the film's wave, the heap's or drum bed's outline); "
        "0 in an empty bin", shape=(SURFACE_BINS,)),
)
"""FMI 3.0 array outputs of the DEM FMU: a fixed-size view of the particles (FMI 2.0 has none)."""

# --- the FMI binding both versions share ------------------------------------------------------

TIME = Var("time", "independent", "Real", "s", "simulation time")
"""FMI 3.0 requires the independent variable first; FMI 2.0 slaves have none."""


class SlaveBinding:
    """The FMI side of a dem-cosim slave, common to FMI 2.0 and 3.0.

    A slave class is ``Logic, Fmi2Binding, Fmi2Slave`` (or the 3.0 pair); the logic mixin
    supplies ``_init_values()``, ``_start(start_time_s, instance_name)``, ``_advance(t_s, h_s)``,
    ``_logic_state() -> dict``, ``_restore_logic_state(dict)`` and optionally ``_close()``.
    The class names its table, its script (for error messages) and what the model description
    says about it.
    """

    variables: ClassVar[tuple[Var, ...]] = ()
    script: ClassVar[str] = ""
    fmu_description: ClassVar[str] = ""
    fmu_experiment: ClassVar[tuple[float, float, float]] = (0.0, 1.0, 0.02)
    """Default experiment: start time, stop time, step size (s)."""

    _register: ClassVar[Callable[[Any, tuple[Var, ...]], None]]
    _experiment_class: ClassVar[str]
    time: float

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)  # the pythonfmu(3) slave
        import importlib

        experiment = importlib.import_module(self._experiment_class).DefaultExperiment
        # instance attributes: pythonfmu3 resets them in its __init__ and reads only those
        self.author, self.description = "dem-cosim", self.fmu_description
        start, stop, step = self.fmu_experiment
        self.default_experiment = experiment(start_time=start, stop_time=stop, step_size=step)
        self.time = self._start_time = start
        self._init_values()
        type(self)._register(self, self.registered())
        check_description(self, self.script)

    def registered(self) -> tuple[Var, ...]:
        """The variables in value-reference order."""
        return self.variables

    def setup_experiment(self, start_time: float, *args: Any) -> None:
        self.time = self._start_time = start_time

    def exit_initialization_mode(self) -> None:
        self._start(self._start_time, self.instance_name)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._advance(current_time, step_size)
        self.time = current_time + step_size
        return True

    def terminate(self) -> None:
        self._close()

    def _close(self) -> None:
        """Release what the logic holds (a publisher, ...); nothing by default."""

    def _get_fmu_state(self) -> dict[str, Any]:
        return {"fmi_time": self.time, **self._logic_state()}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.time = state["fmi_time"]
        self._restore_logic_state(state)

    # pickle, not pythonfmu's JSON: the states hold numpy arrays and DEM checkpoint bytes
    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)

    # supplied by the logic mixin
    def _init_values(self) -> None:
        raise NotImplementedError

    def _start(self, start_time: float, instance_name: str) -> None:
        raise NotImplementedError

    def _advance(self, t: float, h: float) -> None:
        raise NotImplementedError

    def _logic_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def _restore_logic_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError


class Fmi2Binding(SlaveBinding):
    """``SlaveBinding`` for a pythonfmu ``Fmi2Slave``."""

    _register = staticmethod(register_fmi2)
    _experiment_class = "pythonfmu.default_experiment"


class Fmi3Binding(SlaveBinding):
    """``SlaveBinding`` for a pythonfmu3 ``Fmi3Slave``: ``time`` comes first in its table."""

    _register = staticmethod(register_fmi3)
    _experiment_class = "pythonfmu3.default_experiment"

    def registered(self) -> tuple[Var, ...]:
        return (TIME, *self.variables)
