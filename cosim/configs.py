"""The other YAML files under ``scenarios/``: training, RL-PLC and calibration configs.

``scenarios/`` holds co-simulation scenarios (``cosim run``) next to configs of other
commands, each validated by its own model: ``train_*.yaml`` (``cosim train``, model
``agents.config.TrainConfig``), ``kind: plc_grid`` files (``cosim train`` of the RL-PLC
pipeline, ``agents.plc_training.PlcGridTrainConfig``) and ``calibrate_*.yaml``
(``cosim calibrate``, ``agents.calibration_cli.CalibrationConfig``). `cosim validate`
tells them apart by a top-level key (:func:`document_kind`) and reports the problems of
each the way it reports a scenario's: a ``ScenarioError`` of Problems naming the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cosim.errors import ScenarioError
from cosim.scenario import SourceMap, problems_from, read_yaml

KINDS = ("scenario", "train", "plc_grid", "calibration")
COMMANDS = {"scenario": "cosim run", "train": "cosim train", "plc_grid": "cosim train",
            "calibration": "cosim calibrate"}


def document_kind(data: Any) -> str:
    """Which kind of file a parsed YAML document is, by its top-level keys.

    ``kind: plc_grid`` -> plc_grid; ``participants`` -> scenario; ``algo`` -> train;
    ``material`` -> calibration; anything else is taken for a scenario, whose loader then
    names what is missing.
    """
    if not isinstance(data, dict):
        return "scenario"
    if data.get("kind") == "plc_grid":
        return "plc_grid"
    if "participants" in data:
        return "scenario"
    if "algo" in data:
        return "train"
    if "material" in data:
        return "calibration"
    return "scenario"


def file_kind(path: Path) -> str:
    """:func:`document_kind` of a file; a file that is not YAML counts as a scenario (its loader says why)."""
    try:
        data, _ = read_yaml(Path(path))
    except ScenarioError:
        return "scenario"
    return document_kind(data)


def validate_config(path: Path, kind: str) -> str:
    """Validate a non-scenario config with its own model; return a one-line summary.

    Raises ``ScenarioError`` with every problem found.
    """
    path = Path(path)
    if kind == "train":
        from agents.config import load_train_config

        cfg = load_train_config(path)
        return f"a training config, {cfg.algo} on {cfg.env}; run it with `cosim train {path}`"
    if kind == "plc_grid":
        from agents.plc_training import load_plc_grid_config

        cfg = load_plc_grid_config(path)
        return (f"an RL-PLC training config, PLC program {cfg.plc} over {cfg.protocol}; run it with "
                f"`cosim train {path}`")
    if kind == "calibration":
        return _validate_calibration(path)
    raise ValueError(f"unknown config kind '{kind}' (kinds: {', '.join(KINDS)})")


def _validate_calibration(path: Path) -> str:
    """A calibration config: its model, its material (Table 5.1) and its scene overrides."""
    import typer
    from pydantic import ValidationError

    from agents.calibration_cli import CalibrationConfig, scene_configs
    from dem.calibration_materials import TABLE_5_1

    data, source = read_yaml(path)
    try:
        cfg = CalibrationConfig.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(problems_from(exc, source)) from None
    problems = []
    if cfg.material not in TABLE_5_1:
        problems.append(source.problem(("material",), f"'{cfg.material}' is not a material of Table 5.1; "
                                       f"choose one of {', '.join(sorted(TABLE_5_1))}"))
    else:
        try:
            scene_configs(cfg, cfg.material)
        except typer.BadParameter as exc:
            problems.append(source.problem(("scenes",), str(exc.message)))
    if cfg.pretrain_table and not Path(cfg.pretrain_table).is_file():
        problems.append(_missing(source, "pretrain_table", cfg.pretrain_table))
    if problems:
        raise ScenarioError(problems)
    return f"a calibration config of {cfg.material}; run it with `cosim calibrate {path}`"


def _missing(source: SourceMap, field: str, value: str):
    return source.problem((field,), f"no such file '{value}' (relative to the working directory); "
                          "run from the repository root or give an absolute path")
