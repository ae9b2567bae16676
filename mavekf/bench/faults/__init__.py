"""``mavekf bench faults``: what the estimator does on a bad day, measured over several seeds.

For each scenario of issue 6 the fake autopilot (``mavekf-sitl``, a separate
process) flies a 400 s version of the paper's mission into a tlog with one
fault switched on in the intended flight phase; the tlog is replayed through
the production reader, decoder, pipeline and estimator (``--estimator``),
and the estimate is compared with the simulator's truth by
:mod:`mavekf.evaluation`, the same comparison ``mavekf replay`` and
``mavekf bench accuracy`` use. Each scenario runs on ``--seeds`` seeds
(3 by default) and passes only when it passes on every one of them.

Pass/fail (issue 6): 60 s GPS outage → horizontal error ≤ 60 m at its end;
GPS glitch → horizontal error ≤ 5 m throughout (during and after);
magnetometer disturbance → yaw error ≤ 3° throughout; recovery ≤ 10 s after
every fault; zero crashes; zero non-finite outputs.

One file per job:

* :mod:`.scenarios`: the scenario table, the targets and thresholds;
* :mod:`.runner`: the simulator process, the replay, one scenario on one seed;
* :mod:`.output_check`: what the daemon would publish, checked for NaN;
* :mod:`.analysis`: windows, recovery time, the pass rule, seeds combined;
* :mod:`.report`: text and Markdown tables;
* :mod:`.cli`: the command line, scenarios × seeds in ``--jobs`` processes.
"""

from .analysis import analyse, combine, flight_errors, recovery_time, value_at, window_stats
from .cli import add_arguments, main, run
from .runner import Flight, fly, replay, run_scenario, run_sitl
from .scenarios import DURATION_S, SCENARIOS, Scenario, Target

__all__ = ["DURATION_S", "SCENARIOS", "Flight", "Scenario", "Target", "add_arguments", "analyse", "combine", "fly",
           "flight_errors", "main", "recovery_time", "replay", "run", "run_scenario", "run_sitl", "value_at",
           "window_stats"]
