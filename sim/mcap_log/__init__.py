"""MCAP trajectory logs of equilibrium checks, for Foxglove and for `analysis.drift_log`.

``write_log(results, scenario=sc, log_dir=Path("logs"), decimate="auto")`` writes
one MCAP file for every case of a scenario run and returns its path. The file
is chunked, indexed, zstd-compressed, with a summary and CRCs; it is written
as ``.<name>.partial`` and renamed only once complete, so an interrupted run
never leaves a file that looks whole.

Per case (``<case>`` is the case name made topic-safe) and per run (the
analytic torques, and the claimed ones under ``<case>/claimed``; the wrenches
are per case):

=========================  ==========================  ======================================
topic                      schema                      content
=========================  ==========================  ======================================
/<case>/joint_states       foxglove.JointStates        every logged step: name, position,
                                                       velocity, effort
/<case>/drift              eqcheck.Drift               every logged step: q(t) - q0 and the
                                                       running max |q - q0| over every step
/<case>/tf                 foxglove.FrameTransforms    logged steps at most 10 ms apart and the
                                                       last (first and last only for an arm that
                                                       does not visibly move): world -> every
                                                       body, world -> every load
/<case>/wrenches           eqcheck.Wrenches            once per case, at t = 0 (the loads are
                                                       constant): per load body, point, force,
                                                       moment, the xfrc_applied it became
/<case>/scene              foxglove.SceneUpdate        once at t = 0: the arm as lines and the
                                                       load arrows, frame-locked to the tf frames
=========================  ==========================  ======================================

Logged steps (`log_steps`): ``decimate="auto"`` (the default, and ``eqcheck run``'s)
about 25 evenly spaced frames per run plus the first steps at doubling spacing;
an integer N every N-th step (1: every step). Times are simulated time in integer
nanoseconds, t = 0 == 0 ns (the Unix epoch), never the wall clock
(`analysis.drift_log.TIME_EPOCH`). Messages are JSON (floats in orjson's shortest text
that reads back bit for bit, ``0.00001`` for Python's ``1e-05``, the per-step topics'
numbers in one orjson pass; non-finite values as ``null``, left out of Foxglove's
JointState and FrameTransforms, whose numbers may not be null); schemas are JSON
Schema. The file is written through mcap's public ``Writer`` API only. Metadata records ``eqcheck.run`` and ``eqcheck.case`` (JSON
strings) hold everything `analysis.drift_log` needs to redo the linear analysis
without MuJoCo; the scenario and model files are attached. Nothing here compiles
or steps a MuJoCo model: every model fact comes from the `sim.check.CaseResult`.
"""

from .steps import AUTO, AUTO_FRAMES, log_steps
from .write import log_name, write_log

__all__ = ["AUTO", "AUTO_FRAMES", "log_name", "log_steps", "write_log"]
