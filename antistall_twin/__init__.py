"""Anti-stall valve command system twin (Tudosie & Olteanu, paper 000).

Notebook API, in the style of python-control (functions that take a system and return plain data)::

    import antistall_twin as at
    p = at.load_params("config/antistall.yaml")          # or at.AntistallParams()
    ss = at.steady_state(p)                              # p2*, p_H of the operating point
    lm = at.linearize(p)                                 # lm.A, lm.B, lm.C, lm.D (states p_C, p_A, p_B, y, dy/dt)
    tf = at.transfer_functions(p, xi=p.xi_low)           # tf["H_p"], tf["H_H"], tf["K_D"]
    at.step_metrics(tf["H_p"])                           # overshoot, rise, settling (2 %), aperiodic
    at.stability_map(p, plane="sc_xi", S_C=..., xi=...)  # fig. 4b as arrays
    at.rhs(0.0, ss.x0, ss.u0, p)                         # the non-linear model (1)-(13)

Decisions about the paper (garbled formulas, the sign of the piston term in (40)) are in
docs/model-notes.md.
"""
import importlib

#: public name -> module that defines it (imported on first use, so that the nodes, which import
#: this package, do not pay for python-control and the analysis modules)
_API = {
    "AntistallParams": "antistall_twin.model.params", "ParameterError": "antistall_twin.model.params",
    "rhs": "antistall_twin.model.nonlinear", "outputs": "antistall_twin.model.nonlinear",
    "steady_state": "antistall_twin.model.steady",
    "linearize": "antistall_twin.model.linear", "numeric_jacobian": "antistall_twin.model.linear",
    "nondimensional": "antistall_twin.model.simplified",
    "transfer_functions": "antistall_twin.model.simplified",
    "step_metrics": "antistall_twin.analysis.quality",
    "nonlinear_step": "antistall_twin.analysis.quality",
    "full_linear_step": "antistall_twin.analysis.quality",
    "stability_map": "antistall_twin.analysis.maps", "conditions": "antistall_twin.analysis.conditions",
    "routh": "antistall_twin.analysis.routh",
}


def __getattr__(name):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'antistall_twin' has no attribute {name!r}")


def load_params(*paths, warn: bool = True):
    """AntistallParams from ROS 2 params YAML files, read as ``pneumatic-twins run`` and
    ``antistall analyze --params`` read them (the ``antistall_plant`` section and ``/**``, later
    files winning; the same parameters as the CLI's for the same file).

    Only the ``antistall_plant`` node's parameters are read: the other nodes' sections
    (``antistall_compressor``, ``antistall_valve``) are theirs, and the plant node's own keys
    (``tick_s``, ``real_time_factor``, ``rtol``, ``initial``) are the node's, not the model's:
    neither is said. A key that only a ``/**`` section gives and the model does not take is left
    out and, with ``warn``, named in one ``IgnoredParametersWarning``. Raises ValueError with a
    one-line message for a missing file, a file without an ``antistall_plant`` section, a key of
    that section the model does not know, or a bad value.
    """
    import warnings

    from twin_spec import IgnoredParametersWarning

    from antistall_twin.cli import NODE_SECTION, load_params_yaml, plant_section
    from twin_runtime.params import ParameterError
    if not paths:
        raise ValueError("load_params() needs at least one params file")
    try:
        p = load_params_yaml(*paths)
        ignored = plant_section(paths)[1]
    except ParameterError as e:
        raise ValueError(e.line()) from None
    if warn and ignored:
        warnings.warn(f"load_params({', '.join(map(str, paths))}): ignored {len(ignored)} key(s) "
                      f"of the /** section(s) that the {NODE_SECTION} model does not take: "
                      f"{', '.join(ignored)}", IgnoredParametersWarning, stacklevel=2)
    return p


__all__ = ["load_params", *_API]
