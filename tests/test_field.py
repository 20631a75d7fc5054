"""The potential fields against the values worked out by hand in the readings doc."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tunnelbench.geometry import FieldParams, obstacle_field, tunnel_field

PAPER = FieldParams(eta_road1=10, eta_road2=20, psi=1, t=0.8, rate=2, U_f=55)


def test_wall_value_is_5953():
    # 10 * (exp(2 * 0.8) + 1) at either wall of the 6 m tunnel.
    u = tunnel_field(np.array([-3.0, 3.0]), 6.0, PAPER)
    assert u == pytest.approx([10 * (math.exp(1.6) + 1)] * 2)
    assert u[0] == pytest.approx(59.53, abs=0.005)


def test_twenty_at_zone_edge_and_zero_on_centre_line():
    u = tunnel_field(np.array([-2.2, 2.2, 0.0]), 6.0, PAPER)
    assert u[:2] == pytest.approx([20.0, 20.0])
    assert u[2] == pytest.approx(0.0, abs=1e-12)


def test_pu_reaches_one_48mm_from_a_wall():
    d = 0.048
    p = tunnel_field(np.array([-3 + d, 3 - d]), 6.0, PAPER) / PAPER.U_f
    assert p == pytest.approx([1.0, 1.0], abs=2e-3)
    # and the crossing itself, solved from Eq. 3: exp(1.6 - 2 d) = 4.5
    d_star = (1.6 - math.log(4.5)) / 2
    assert d_star == pytest.approx(0.048, abs=5e-4)
    assert tunnel_field(np.array([-3 + d_star]), 6.0, PAPER)[0] == pytest.approx(55.0)


def test_paper_psi_values_are_recovered():
    # psi1 = 1 / (W - 2t), psi2 = 1 - t / (W - 2t): 5/22 and 9/11 at W = 6, t = 0.8.
    assert 1 / (6 - 1.6) == pytest.approx(5 / 22)
    assert 1 - 0.8 / (6 - 1.6) == pytest.approx(9 / 11)
    x = np.linspace(0.8, 5.2, 50)  # middle piece, x from the left wall
    expected = 20 * (np.sin(math.pi * (5 / 22 * x + 9 / 11)) + 1)
    assert tunnel_field(x - 3, 6.0, PAPER) == pytest.approx(expected)


@pytest.mark.parametrize("width", [0.6, 3.9, 6.0, 9.0])
def test_field_is_continuous_and_symmetric(width):
    p = dataclasses.replace(PAPER, t=0.8 * width / 6, rate=2 * 6 / width)
    eps = 1e-9
    for edge in (-width / 2 + p.t, width / 2 - p.t):
        a, b = tunnel_field(np.array([edge - eps, edge + eps]), width, p)
        assert a == pytest.approx(b, rel=1e-6)
    x = np.linspace(-width / 2, width / 2, 101)
    assert tunnel_field(x, width, p) == pytest.approx(tunnel_field(-x, width, p))


def test_field_keeps_rising_past_a_wall():
    x = np.array([-3.0, -3.1, -4.0, 3.0, 3.1, 4.0])
    for beyond in ("extend", "clamp"):
        u = tunnel_field(x, 6.0, dataclasses.replace(PAPER, beyond_wall=beyond))
        assert (u > PAPER.U_f).all()
    ext = tunnel_field(x, 6.0, PAPER)
    assert ext[0] < ext[1] < ext[2] and ext[3] < ext[4] < ext[5]
    clamp = tunnel_field(x, 6.0, dataclasses.replace(PAPER, beyond_wall="clamp"))
    assert clamp == pytest.approx([ext[0]] * 6)


def test_as_printed_left_piece_falls_towards_the_wall():
    p = dataclasses.replace(PAPER, left_piece="as-printed")
    u = tunnel_field(np.array([-3.0, -2.2]), 6.0, p)
    assert u[0] == pytest.approx(10 * (math.exp(-1.6) + 1))  # 12.0, below U_f
    assert u[1] == pytest.approx(20.0)
    assert tunnel_field(np.array([-3.05]), 6.0, p)[0] > p.U_f  # still a collision past it


def test_obstacle_field_eq4():
    p = dataclasses.replace(PAPER, U_in=60.0, s=2.0, R_de=0.5)
    r = np.array([0.0, 0.2, 0.3, 0.55, 0.8, 0.81, 5.0])
    u = obstacle_field(r, 0.3, p)
    assert u[:3] == pytest.approx([60.0] * 3)
    assert u[3] == pytest.approx(60 * math.exp(-2 * (0.25 / 0.5) ** 2))
    assert u[4] == pytest.approx(60 * math.exp(-2.0))
    assert u[5:] == pytest.approx([0.0, 0.0])
