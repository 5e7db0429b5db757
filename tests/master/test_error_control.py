"""master/algorithms/error_control.py on mock instances: error-controlled steps with rollback."""
import dataclasses

import pytest

from cosim.errors import CosimError
from cosim.master.algorithms.error_control import ErrorControlled, StepControl, check_rollback
from cosim.master.algorithms.fixed_step import GaussSeidel, Jacobi
from cosim.master.observers import RecordingObserver

from .mock_instance import GAIN, INTEGRATOR, mock_execution, oscillator, oscillator_error


def step_doubling_estimate(p: float, v: float, h: float, rtol: float, atol: float) -> float:
    """The error estimate of one step of ``h`` from (p, v), computed here by hand: Gauss-Seidel on the split
    oscillator steps p first (p += h v), then v with p's new value (v -= h p); one step of h against two of
    h/2, each difference scaled by atol + rtol max(|big|, |small|), the largest taken."""
    def gauss_seidel(p, v, h):
        p = p + h * v
        return p, v - h * p

    big = gauss_seidel(p, v, h)
    small = gauss_seidel(*gauss_seidel(p, v, h / 2), h / 2)
    return max(abs(s - b) / (atol + rtol * max(abs(s), abs(b))) for s, b in zip(small, big))


def test_the_error_controlled_oscillator_stays_within_its_tolerance():
    recorder = RecordingObserver()
    control = StepControl(rtol=1e-4, atol=1e-4, min_step=1e-4, max_step=0.1)
    algorithm = ErrorControlled(GaussSeidel(), control)
    with mock_execution(oscillator(), control.tick, algorithm, stop_time=2.0, observers=[recorder]) as ex:
        ex.run_until(2.0)
    log = algorithm.log
    assert ex.stepping == "python (error-controlled steps are chosen one at a time, each from the last)"
    frame = recorder.to_dataframe()
    steps = log.to_dataframe()
    assert frame["time"].iloc[-1] == pytest.approx(2.0)
    # the estimate the log holds is the step-doubling difference, at each of the first accepted steps
    for k in range(3):
        row, start = steps.iloc[k], frame.iloc[k]
        assert row["error"] == pytest.approx(step_doubling_estimate(start["p.x"], start["v.x"], row["step"],
                                                                    1e-4, 1e-4), rel=1e-9)
    assert (steps.loc[steps["accepted"] & ~steps["at_min_step"], "error"] <= 1.0).all()
    # the tolerance is local: the global error over 2 s is 6.625e-3 (measured); 5 % margin
    assert oscillator_error(frame) < 6.625e-3 * 1.05
    assert log.accepted == len(frame) - 1 and log.accepted < 2.0 / control.min_step / 100
    tighter = RecordingObserver()
    control = dataclasses.replace(control, rtol=1e-6, atol=1e-6)
    with mock_execution(oscillator(), control.tick, ErrorControlled(GaussSeidel(), control), stop_time=2.0,
                        observers=[tighter]) as ex:
        ex.run_until(2.0)
    assert oscillator_error(tighter.to_dataframe()) < oscillator_error(frame) / 10


def test_error_control_refuses_instances_that_cannot_roll_back(monkeypatch):
    with mock_execution(oscillator(), 0.01, Jacobi(), stop_time=1.0) as ex:
        check_rollback(ex, ex.algorithm)                     # the mock restores faithfully
        monkeypatch.setattr(ex.instances["v"], "set_state", lambda state: None)
        ex.advance(3)
        with pytest.raises(CosimError, match="round trip does not reproduce v.x"):
            check_rollback(ex, ex.algorithm)
    stiff = dataclasses.replace(INTEGRATOR, can_roll_back=False)
    with mock_execution(oscillator(), 0.01, Jacobi(), stop_time=1.0, models=[stiff, GAIN]) as ex:
        with pytest.raises(CosimError, match="p, v do\\(es\\) not declare canGetAndSetFMUstate"):
            check_rollback(ex, ex.algorithm)
    with mock_execution(oscillator(v_step=0.02), 0.01, Jacobi(), stop_time=1.0) as ex:
        with pytest.raises(CosimError, match="one communication step for all instances"):
            check_rollback(ex, ex.algorithm)
    # as the algorithm of an execution, it refuses at initialization, before the first communication point
    control = StepControl(rtol=1e-3, atol=1e-3, min_step=0.01, max_step=0.1)
    recorder = RecordingObserver()
    execution = mock_execution(oscillator(), control.tick, ErrorControlled(Jacobi(), control), stop_time=1.0,
                               models=[stiff, GAIN], observers=[recorder])
    with pytest.raises(CosimError, match="not declare canGetAndSetFMUstate"):
        execution.initialize()
    assert recorder.rows == 0 and not execution.instances


def test_step_control_settings_are_checked():
    with pytest.raises(ValueError, match="max_step .* smaller than min_step"):
        StepControl(rtol=1e-3, atol=1e-3, min_step=1e-3, max_step=1e-4)
    with pytest.raises(ValueError, match="safety must be below 1"):
        StepControl(rtol=1e-3, atol=1e-3, min_step=1e-4, max_step=1e-3, safety=1.0)
    with pytest.raises(ValueError, match=r"initial_step 1 must lie in \[min_step, max_step\]"):
        StepControl(rtol=1e-3, atol=1e-3, min_step=1e-4, max_step=1e-3, initial_step=1.0)
