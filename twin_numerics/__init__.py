"""Pure numerics shared by the twins' models (numpy, and numba where it is there; no I/O, no ROS).

- :class:`twin_numerics.stepper.ZohStepper`: stiff Rosenbrock-W (ROS34PW2) integrator for inputs held
  constant between controller ticks; keeps its step size and Jacobian across ``advance()`` calls.
  One loop for every model: compiled with the model's rhs inlined (numba, ``compiled=True``) or
  run as Python.
- :mod:`twin_numerics.jit`: compiling with numba where it is there (``jit``, ``jitable``,
  ``compiled``), the cache key derived from the compiled call graph's source files.
- :func:`twin_numerics.regroot.reg_root` (+ ``reg_root_der``, ``reg_root_np``, ``reg_root_der_np``):
  signed square root regularised near zero for orifice laws.
"""
from twin_numerics.regroot import reg_root, reg_root_der, reg_root_der_np, reg_root_np
from twin_numerics.stepper import ZohStepper

__all__ = ["ZohStepper", "reg_root", "reg_root_der", "reg_root_np", "reg_root_der_np"]
