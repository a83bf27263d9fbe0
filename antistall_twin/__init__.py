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

    The whole file is read: the keys the model does not take (the plant node's own, such as
    ``tick_s``, and the other nodes' sections: ``antistall_compressor``, ``antistall_valve``) are
    said, with ``warn``, in one UserWarning listing them (``node.key``). Raises ValueError with a
    one-line message for a missing file, a file without an ``antistall_plant`` section or a bad
    value.
    """
    import warnings

    from twin_spec import IgnoredParametersWarning

    from antistall_twin.cli import NODE_ONLY_KEYS, NODE_SECTION, load_params_yaml
    from twin_runtime.params import ParameterError, flatten, node_section, other_node_keys
    if not paths:
        raise ValueError("load_params() needs at least one params file")
    try:
        p = load_params_yaml(*paths)
        plant_all = node_section(paths, NODE_SECTION)
        ignored = [f"{NODE_SECTION}.{k}" for k in sorted(flatten(
            {k: v for k, v in plant_all.items() if k in NODE_ONLY_KEYS}))]
        ignored += other_node_keys(paths, (NODE_SECTION,))
    except ParameterError as e:
        raise ValueError(e.line()) from None
    if warn and ignored:
        warnings.warn(f"load_params({', '.join(map(str, paths))}): ignored {len(ignored)} key(s) "
                      f"the anti-stall model does not take: {', '.join(ignored)}", IgnoredParametersWarning,
                      stacklevel=2)
    return p


__all__ = ["load_params", *_API]
