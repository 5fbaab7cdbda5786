"""Gymnasium environments of dem-cosim; importing this package registers them.

- ``PSMSingleActuationSimple-v0``: one unit, acceleration actions, parcel pushed when behind it (4.4.2-4.4.3).
- ``PSMSingleActuationComplex-v0``: a harder variant with the same spaces (the schedule's complex stage).
- ``PSMSubTask1-v0``, ``PSMSubTask2-v0``: bring unit 1 or 2 in front of the parcel (4.5.1).
- ``PSMMasterSimple-v0``: the master agent's semi-MDP over sub-agents and sub-controls (4.5.1).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

_ENVS = {
    "PSMSingleActuationSimple-v0": "agents.envs.psm_single:PSMSingleActuationSimple",
    "PSMSingleActuationComplex-v0": "agents.envs.psm_single:complex_single_actuation",
    "PSMSubTask1-v0": ("agents.envs.psm_subtask:PSMSubTask", {"unit": 1}),
    "PSMSubTask2-v0": ("agents.envs.psm_subtask:PSMSubTask", {"unit": 2}),
    "PSMMasterSimple-v0": "agents.envs.psm_master:PSMMasterSimple",
}

for _id, _entry in _ENVS.items():
    if _id not in registry:
        point, kwargs = (_entry, {}) if isinstance(_entry, str) else _entry
        register(id=_id, entry_point=point, kwargs=kwargs)
