"""Variable tables shared by the FMI 2.0 and FMI 3.0 slaves of dem-cosim.

A slave declares its interface once as a tuple of ``Var``; ``register_fmi2`` and
``register_fmi3`` turn it into pythonfmu / pythonfmu3 variables with the attributes fmpy's
validation wants: outputs ``initial="exact"``, Integer and Boolean outputs and inputs
``variability="discrete"``, parameters ``variability="fixed"``. FMI 2.0 has no units in
pythonfmu, so the unit goes into the description as ``[m]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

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

    def text(self) -> str:
        """Description with the unit appended (FMI 2.0 variables carry no unit here)."""
        return f"{self.description} [{self.unit}]" if self.unit else self.description


def register_fmi2(slave: Any, table: tuple[Var, ...]) -> None:
    """Register every variable of ``table`` on a pythonfmu ``Fmi2Slave``."""
    from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Initial

    classes = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
    for var in table:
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
