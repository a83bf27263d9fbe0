"""The controllers' model of the line: slope and curvature along x (the same functions the plant
uses, ``model.line.slope_sin_max`` / ``curvature_max`` / ``smooth_box``), for the feedforward and
the mass regression. The plant evaluates them inline in its assembly; the controllers call this."""
from aeromovel_twin.model.line import curvature_max, slope_sin_max, smooth_box

__all__ = ["LineShape"]


class LineShape:
    """sin(phi_z(x)) and 1 / r_cv(x) of a ``LineParams``."""

    def __init__(self, line):
        self.p = line
        self.sin_max = slope_sin_max(line)
        self.kappa_max = curvature_max(line)
        self._ramp = (line.ramp_start_m, line.ramp_end_m, line.transition_m)
        self._curve = (line.curve_start_m, line.curve_end_m, line.transition_m)

    def sin_phi(self, x):
        """sin(phi_z(x)) [-], positive when the line rises towards +x."""
        return self.sin_max * smooth_box(x, *self._ramp)

    def kappa(self, x):
        """1 / r_cv(x) [1/m] (0 on straight track)."""
        return self.kappa_max * smooth_box(x, *self._curve)
