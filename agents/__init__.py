"""RL agents, environments and training procedures of dem-cosim."""
