"""mavekf-sitl: a fake ArduPilot flying a 15 kg solar flying wing.

Stands alone on purpose: nothing here imports ``mavekf`` (the simulator and
the estimator must not share a unit or sign mistake). Python API for tests of
the simulator itself::

    from sitl.simulation import Simulation
    from sitl.parameters import SimParams
    sim = Simulation(SimParams(), seed=1)
    while sim.t < 60.0:
        sim.step()          # one physics step; sim.truth has the state
"""

__all__ = ["parameters", "simulation"]
