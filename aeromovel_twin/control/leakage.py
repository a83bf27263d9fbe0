"""On-line estimate of the pistons' leak from the chamber pressure sensors (issue 22, item 3).

The controllers' chamber equations (12)/(14) had no leak term. The pistons' leak (S3, between the
chambers through Cd A_leak) and the slot leaks (S4, each chamber to the atmosphere through
Cd esp_seal L) move air (section 3.4, ``model.leakage.orifice_flow``, the same law here). Tripled,
the pistons' leak empties the air brake's cushion in the last metres before Gasômetro (a chamber
of ~5 m³ ahead of the piston, the vacuum of the long chamber behind on the other side of the
leak) below the atmosphere: the braking force reverses and the vehicle overruns.

While braking, the chamber BEHIND the piston is sealed (its atmospheric valve and Vp1 commanded
shut for ``settle_s``, their stroke) and expands; (12)/(14) then read V dp/dt = -k p dV/dt +
R k T m_u with m_u the leaks' inflow only, so from its measured pressure, its known volume and rate

    m_u = (V dp/dt + k p dV/dt) / (R k T)
        = lambda * m_piston,nominal(p_front -> p_rear) + m_slot,nominal(p_atm -> p_rear)

gives the factor lambda of the pistons' leak over the design model's (1 = nominal). The estimate is
the low-pass over ``filter_s`` of the readings where the nominal piston leak is at least
``min_flow_kgps`` (the transmitters' 30 Pa noise differentiated), clamped to [0, ``factor_max``],
held otherwise. ``front_outflow_kgps`` is then the leak out of the chamber ahead that the brake
controller's inverted chamber equation adds. Pure: no ROS.
"""
from __future__ import annotations

from aeromovel_twin.model.leakage import orifice_constants, orifice_flow

__all__ = ["PistonLeakEstimator"]


class PistonLeakEstimator:
    """``update(t_s, p_rear, p_front, v_rear_m3, dvdt_rear_m3ps, l_rear_m, sealed)`` once per tick;
    ``factor`` the pistons' leak over the design model's [-].

    leakage: the design model's ``LeakageParams``; RT [J/kg], k: the gas; p_atm: the ambient [Pa]."""

    def __init__(self, leakage, RT, k, filter_s, settle_s, factor_max, min_flow_kgps=0.2):
        self.a_piston = leakage.discharge_coefficient * leakage.piston_leak_area_m2
        self.gap = leakage.discharge_coefficient * leakage.seal_gap_m
        self.delta = leakage.regularisation
        self.consts = orifice_constants(RT, k, 1.0)     # (they depend on R T only)
        self.RkT, self.k = RT * k, k
        self.filter_s, self.settle_s = float(filter_s), float(settle_s)
        self.factor_max, self.min_flow = float(factor_max), float(min_flow_kgps)
        self.factor = 1.0
        self._prev = None
        self._sealed_since = None

    def _orifice(self, area, pa, pb):
        return orifice_flow(area, pa, pb, *self.consts, self.delta)

    def update(self, t_s, p_rear, p_front, v_rear_m3, dvdt_rear_m3ps, l_rear_m, sealed, p_atm):
        """sealed: the chamber behind has had its atmospheric valve and Vp1 commanded shut."""
        t, p = float(t_s), float(p_rear)
        prev, self._prev = self._prev, (t, p)
        if not sealed:
            self._sealed_since = None
            return self.factor
        if self._sealed_since is None:
            self._sealed_since = t
        if prev is None or t <= prev[0] or t - self._sealed_since < self.settle_s:
            return self.factor
        dt = t - prev[0]
        m_u = (v_rear_m3 * (p - prev[1]) / dt + self.k * p * dvdt_rear_m3ps) / self.RkT
        m_piston = self._orifice(self.a_piston, p_front, p)
        if m_piston < self.min_flow:
            return self.factor
        m_slot = self._orifice(self.gap * l_rear_m, p_atm, p)
        lam = (m_u - m_slot) / m_piston
        kf = min(dt / self.filter_s, 1.0) if self.filter_s > 0.0 else 1.0
        self.factor = min(max(self.factor + kf * (lam - self.factor), 0.0), self.factor_max)
        return self.factor

    def front_outflow_kgps(self, p_front, p_rear, l_front_m, p_atm):
        """The leaks out of the chamber ahead [kg/s]: the pistons' (times ``factor``) into the
        chamber behind and the slots' to the atmosphere (nominal)."""
        return (self.factor * self._orifice(self.a_piston, p_front, p_rear)
                + self._orifice(self.gap * l_front_m, p_front, p_atm))
