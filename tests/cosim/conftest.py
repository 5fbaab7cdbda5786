"""Fixtures of the co-simulation tests: the msd FMUs built with pythonfmu, scenario writing."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "fmu" / "examples"
TEST_FMUS = Path(__file__).resolve().parent / "fmus"


@pytest.fixture(scope="session", autouse=True)
def fmu_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A private pythonfmu build cache, so the tests build the FMUs themselves."""
    path = tmp_path_factory.mktemp("fmu_cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("COSIM_CACHE_DIR", str(path))
    yield path
    mp.undo()


@pytest.fixture(scope="session")
def msd_fmus(fmu_cache: Path) -> dict[str, Path]:
    """The two halves of the two-mass oscillator as FMI 2.0 FMUs, built by pythonfmu."""
    from cosim.build import build_fmu_from_script

    return {name: build_fmu_from_script(EXAMPLES / f"msd_{name}.py") for name in ("mass1", "mass2")}


@pytest.fixture(scope="session")
def gain3_fmu(fmu_cache: Path) -> Path:
    """A tiny FMI 3.0 FMU built by pythonfmu3."""
    from cosim.build import build_fmu_from_script

    return build_fmu_from_script(TEST_FMUS / "cosim_test_gain3.py")


@pytest.fixture(scope="session")
def wide3_fmu(fmu_cache: Path) -> Path:
    """An FMI 3.0 FMU (pythonfmu3) with Int64 and UInt64 variables."""
    from cosim.build import build_fmu_from_script

    return build_fmu_from_script(TEST_FMUS / "cosim_test_wide3.py")


@pytest.fixture(scope="session")
def lag_fmu_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The compiled first-order-lag FMU of tests/resources (gcc)."""
    from resources.lag_fmu import build_lag_fmu

    return build_lag_fmu(tmp_path_factory.mktemp("lag"))


def _msd_scenario(fmus: dict[str, Path], algorithm: str = "jacobi", step: float = 0.01, stop: float = 2.0,
                  **extra) -> dict:
    data = {
        "name": f"msd_{algorithm}",
        "stop_time": stop,
        "step_size": step,
        "algorithm": algorithm,
        "participants": [
            {"name": "mass1", "kind": "fmu", "source": str(fmus["mass1"]),
             "parameters": {"m1": 1.0, "k1": 10.0, "c1": 0.1}, "start_values": {"x1": 1.0, "v1": 0.0}},
            {"name": "mass2", "kind": "fmu", "source": str(fmus["mass2"]),
             "parameters": {"m2": 1.0, "k2": 10.0, "c2": 0.1, "kc": 20.0, "cc": 0.2},
             "start_values": {"x2": 0.0, "v2": 0.0}},
        ],
        "connections": [
            {"from": "mass1.x1", "to": "mass2.x1"},
            {"from": "mass1.v1", "to": "mass2.v1"},
            {"from": "mass2.F_c", "to": "mass1.F_c"},
        ],
        "recording": {"variables": ["mass1.x1", "mass1.v1", "mass2.x2", "mass2.v2", "mass2.F_c"]},
    }
    data.update(extra)
    return data


@pytest.fixture
def msd_scenario(msd_fmus: dict[str, Path]) -> Callable[..., dict]:
    """``msd_scenario(algorithm, step, stop, **fields) -> dict``: the two-mass oscillator scenario
    (parameters as in scenarios/msd_*.yaml) on the FMUs built for the tests."""
    return lambda *args, **kwargs: _msd_scenario(msd_fmus, *args, **kwargs)


@pytest.fixture
def write_scenario(tmp_path: Path) -> Callable[..., Path]:
    """``write_scenario(dict_or_text, name='s.yaml') -> path`` in a temporary folder."""

    def _write(content: dict | str, name: str = "s.yaml") -> Path:
        path = tmp_path / name
        text = content if isinstance(content, str) else yaml.safe_dump(content, sort_keys=False)
        path.write_text(text, encoding="utf-8")
        return path

    return _write
