"""The FMUs against the paper's equations written out here by hand, not through ``cosim/models``.

The co-simulation and the monolithic model share ``cosim/models``, so a wrong
formula there would pass every comparison between them.  These tests write
eq. 1-3, the fuzzy basis (eq. 9-11, section 4's membership functions), the
adaptive law and the PID law again, from the paper, and drive the built FMUs
against them at parameter values other than Table 1's.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.fmu_build import fmu_path
from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.instance import FmuInstance

#: not Table 1: every term of eq. 1-2 matters, and the Stribeck term is not negligible (vs small)
AXIS = {"Kt": 1.3, "J": 4.0e-3, "B": 0.05, "Fc": 0.2, "Fs": 0.35, "vs": 0.8, "Kv": 0.04}


def sgn(v: float) -> float:
    return 1.0 if v > 0 else -1.0 if v < 0 else 0.0


def acceleration(v: float, i_q: float, load: float, Kt, J, B, Fc, Fs, vs, Kv) -> float:
    """theta'' = -(B/J) theta' + (Kt/J) i_q - (T_L + T_f(v))/J, T_f of eq. 2 (paper section 2)."""
    friction = Fc * sgn(v) + (Fs - Fc) * math.exp(-(v / vs) ** 2) * sgn(v) + Kv * v
    return -(B / J) * v + (Kt / J) * i_q - (load + friction) / J


def open_fmu(fmu: Path, name: str, tmp_path: Path, parameters: dict) -> FmuInstance:
    instance = FmuInstance(name, FmuArchive.open(fmu, tmp_path))
    instance.instantiate()
    instance.set_values(parameters)
    instance.setup(0.0, None)
    instance.enter_initialization_mode()
    instance.exit_initialization_mode()
    return instance


def stage_run(stage_fmu, tmp_path, position, velocity, i_q, load, duration, step=1e-3, changes=None):
    """x's position and velocity at each step of the stage FMU, inputs held; ``changes``: {time: {name: value}}."""
    parameters = {**{f"x.{k}": v for k, v in AXIS.items()}, "x.position_start": position,
                  "x.velocity_start": velocity}
    instance = open_fmu(stage_fmu, "stage", tmp_path, parameters)
    try:
        instance.set_values({"x.i_q": i_q, "x.T_L": load})
        out = [(instance.get_value("x.position"), instance.get_value("x.velocity"))]
        for k in range(round(duration / step)):
            for name, value in (changes or {}).get(k, {}).items():
                instance.set_values({name: value})
            instance.do_step(k * step, step)
            out.append((instance.get_value("x.position"), instance.get_value("x.velocity")))
    finally:
        instance.close()
    return np.array(out)


@pytest.mark.parametrize("velocity, i_q, load", [(0.6, 0.5, 0.1), (-0.6, -0.4, -0.05), (0.3, 0.6, -0.1)])
def test_the_stage_follows_eq_1_to_3_written_by_hand_in_both_directions(stage_fmu, tmp_path, velocity, i_q, load):
    """Against scipy's DOP853 on the hand-written right-hand side, while the velocity keeps its sign."""
    run = stage_run(stage_fmu, tmp_path, 0.1, velocity, i_q, load, duration=0.05)
    t = np.arange(len(run)) * 1e-3
    ref = solve_ivp(lambda _, y: (y[1], acceleration(y[1], i_q, load, **AXIS)), (0, t[-1]), [0.1, velocity],
                    method="DOP853", rtol=1e-12, atol=1e-13, t_eval=t)
    assert np.all(np.sign(ref.y[1]) == np.sign(velocity))
    assert run[:, 0] == pytest.approx(ref.y[0], rel=1e-9, abs=1e-12)
    assert run[:, 1] == pytest.approx(ref.y[1], rel=1e-8, abs=1e-11)


def test_a_drive_below_static_friction_sticks(stage_fmu, tmp_path):
    """From rest with |Kt i_q - T_L| = 0.13 < Fs = 0.35: the axis does not move off.  With the sharp sgn the
    fixed-step integration chatters about v = 0, by at most one internal step's worth of acceleration."""
    run = stage_run(stage_fmu, tmp_path, 0.25, 0.0, 0.1, 0.0, duration=0.2)
    h = 1e-4                                            # the default max_internal_step
    bound = h * (1.3 * 0.1 + 0.35) / 4.0e-3             # |dv| <= h (|drive| + Fs) / J in one internal step
    assert np.abs(run[:, 1]).max() <= bound
    assert np.abs(run[:, 0] - 0.25).max() < 0.2 * bound
    free = stage_run(stage_fmu, tmp_path, 0.25, 0.0, 1.0, 0.0, duration=0.2)   # 1.3 > Fs: it moves
    assert free[-1, 0] - 0.25 > 100 * bound


def test_euler_is_explicit_euler_of_eq_1_to_3(stage_fmu, tmp_path):
    """integrator = 1: each internal step is v += h a(v), x += h v, exactly (to round-off)."""
    instance = open_fmu(stage_fmu, "stage", tmp_path, {**{f"x.{k}": v for k, v in AXIS.items()},
                                                       "x.position_start": 0.0, "x.velocity_start": 0.6,
                                                       "integrator": 1, "max_internal_step": 1e-3})
    instance.set_values({"x.i_q": 0.5, "x.T_L": 0.1})
    x, v = 0.0, 0.6
    for k in range(20):
        instance.do_step(k * 1e-3, 1e-3)
        x, v = x + 1e-3 * v, v + 1e-3 * acceleration(v, 0.5, 0.1, **AXIS)
    assert (instance.get_value("x.position"), instance.get_value("x.velocity")) == pytest.approx((x, v), rel=1e-13)
    instance.close()


def test_a_tunable_friction_set_between_steps_acts_from_then_on(stage_fmu, tmp_path):
    """x.Fc raised at 0.1 s gives the trajectory of a run started at 0.1 s with that Fc from that state."""
    changed = stage_run(stage_fmu, tmp_path, 0.0, 0.6, 0.5, 0.1, duration=0.2, changes={100: {"x.Fc": 0.3}})
    AXIS_AT = dict(AXIS, Fc=0.3)
    parameters = {**{f"x.{k}": v for k, v in AXIS_AT.items()}, "x.position_start": changed[100, 0],
                  "x.velocity_start": changed[100, 1]}
    instance = open_fmu(stage_fmu, "fresh", tmp_path, parameters)
    instance.set_values({"x.i_q": 0.5, "x.T_L": 0.1})
    for k in range(100):                           # from its own start: the stage is time-invariant
        instance.do_step(k * 1e-3, 1e-3)
    fresh = (instance.get_value("x.position"), instance.get_value("x.velocity"))
    instance.close()
    assert tuple(changed[-1]) == pytest.approx(fresh, rel=1e-12)
    unchanged = stage_run(stage_fmu, tmp_path, 0.0, 0.6, 0.5, 0.1, duration=0.2)
    assert abs(unchanged[-1, 1] - changed[-1, 1]) > 1e-3          # the change did change the motion


# -- the adaptive fuzzy controller -------------------------------------------------------------------
def memberships(z: float) -> list[float]:
    """Section 4: N3, N2, N1, P1, P2, P3."""
    return [1 / (1 + math.exp(5 * (z + 2))), math.exp(-(z + 1.5) ** 2), math.exp(-(z + 0.5) ** 2),
            math.exp(-(z - 0.5) ** 2), math.exp(-(z - 1.5) ** 2), 1 / (1 + math.exp(-5 * (z - 2)))]


def xi(z1: float, z2: float) -> list[float]:
    """eq. 11: rule l = 6 (l1 - 1) + l2 is set l1 of z1 and set l2 of z2, normalized over all 36 rules."""
    products = [a * b for a in memberships(z1) for b in memberships(z2)]
    total = sum(products)
    return [p / total for p in products]


def test_the_controller_computes_wangs_law_written_by_hand(controller_fmu, tmp_path):
    """k1 = 2, k2 = 3, Q = [[4, 1], [1, 6]], r = 7: P solved here by hand from A^T P + P A = -Q with
    A = [[0, 1], [-k2, -k1]], then u = theta^T xi(x, x') and one step of theta' = r (e^T p_n) xi
    at random inputs and a random theta."""
    k1, k2, q11, q12, q22, r = 2.0, 3.0, 4.0, 1.0, 6.0, 7.0
    # A^T P + P A = -Q for symmetric P = [[a, b], [b, c]] gives three linear equations:
    #   -2 k2 b = -q11;  a - k1 b - k2 c = -q12;  2 b - 2 k1 c = -q22
    b = q11 / (2 * k2)
    c = (q22 + 2 * b) / (2 * k1)
    a = -q12 + k1 * b + k2 * c
    P = np.array([[a, b], [b, c]])
    A = np.array([[0.0, 1.0], [-k2, -k1]])
    assert A.T @ P + P @ A == pytest.approx(-np.array([[q11, q12], [q12, q22]]))
    p_n = P[:, 1]
    rng = np.random.default_rng(7)
    theta = rng.normal(size=36)
    design = {"k1": k1, "k2": k2, "q11": q11, "q12": q12, "q22": q22, "r": r,
              **{f"theta_start[{i + 1}]": float(theta[i]) for i in range(36)}}
    instance = open_fmu(controller_fmu, "c", tmp_path, design)
    for k in range(5):
        ym, dym, x, dx = rng.uniform(-2.5, 2.5, size=4)
        instance.set_values({"reference_position": ym, "reference_velocity": dym, "position": x, "velocity": dx})
        basis = np.array(xi(x, dx))
        assert instance.get_value("i_q") == pytest.approx(float(theta @ basis), rel=1e-12, abs=1e-14)
        e = np.array([ym - x, dym - dx])
        instance.do_step(k * 1e-3, 1e-3)
        theta = theta + 1e-3 * r * float(e @ p_n) * basis
        assert [instance.get_value(f"theta[{i + 1}]") for i in range(36)] == pytest.approx(list(theta), rel=1e-12)
    instance.close()


def test_the_pid_controller_is_its_closed_form(fmu_dir, tmp_path):
    """Inputs held: z = n h e after n steps, and i_q = kp e + ki z + kd e' (e' the velocity error)."""
    kp, ki, kd = 30.0, 12.0, 2.5
    instance = open_fmu(fmu_path("PidController", fmu_dir), "pid", tmp_path, {"kp": kp, "ki": ki, "kd": kd})
    instance.set_values({"reference_position": 1.25, "reference_velocity": -0.5, "position": 0.75, "velocity": 0.25})
    e, de = 0.5, -0.75
    for n in range(1, 11):
        instance.do_step((n - 1) * 0.01, 0.01)
        assert instance.get_value("integral") == pytest.approx(n * 0.01 * e, rel=1e-12)
        assert instance.get_value("i_q") == pytest.approx(kp * e + ki * n * 0.01 * e + kd * de, rel=1e-12)
    instance.close()


@pytest.mark.parametrize("integrator, measured", [(1, 2.405e-3), (2, 3.567e-5), (4, 3.206e-9)])
def test_each_integrator_has_the_error_of_its_order(stage_fmu, tmp_path, integrator, measured):
    """Table 1's X axis, written out here, moving forward (i_q = 0.5, T_L = 0.1) for 0.1 s in internal steps of
    1e-3 s: the velocity's error against DOP853 on the hand-written right-hand side is first, second and fourth
    order (measured values; the window is 0.8x to 1.25x)."""
    table1_x = {"Kt": 0.96, "J": 2.9e-3, "B": 0.1003, "Fc": 0.15, "Fs": 0.09, "vs": 10.0, "Kv": 0.02}
    instance = open_fmu(stage_fmu, "stage", tmp_path, {"x.position_start": 0.2, "x.velocity_start": 0.5,
                                                       "integrator": integrator, "max_internal_step": 1e-3})
    instance.set_values({"x.i_q": 0.5, "x.T_L": 0.1})
    for k in range(10):
        instance.do_step(k * 1e-2, 1e-2)
    velocity = instance.get_value("x.velocity")
    instance.close()
    ref = solve_ivp(lambda _, y: (y[1], acceleration(y[1], 0.5, 0.1, **table1_x)), (0, 0.1), [0.2, 0.5],
                    method="DOP853", rtol=1e-13, atol=1e-13)
    assert 0.8 * measured < abs(velocity - ref.y[1][-1]) < 1.25 * measured
