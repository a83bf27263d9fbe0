"""`pneumatic-twins antistall analyze`: stability and step quality of the anti-stall twin (options:
``--help``; the ``--json`` keys: docs/model-notes.md (anti-stall), "CLI"). The built-in parameters
are the calibrated set of config/antistall.yaml.

Exit status 0, or 2 with one line on stderr for a user error (bad file, bad parameter, bad --xi).
Plugin entry point (setup.py CLI_PLUGINS): ``antistall_twin.cli:register``.
"""
import argparse
import json
import os
import sys

from twin_runtime.cli_args import add_graph_options, fail_line, nonneg_float

__all__ = ["register", "cmd_analyze", "load_params_yaml", "main"]

NODE_SECTION = "antistall_plant"
# keys of the plant node that are not model parameters (declared by the node itself)
NODE_ONLY_KEYS = {"tick_s", "real_time_factor", "use_sim_time", "rtol", "initial"}


def _xi_value(text):
    """argparse type of --xi: a damping coefficient >= 0 [N s/m]."""
    return nonneg_float(text, unit=" N s/m")


def plant_section(paths, sets=()):
    """``(model keys, ignored)`` of the ``antistall_plant`` node in ROS 2 params files (its own
    section and ``/**``, later files winning) and ``--set``s: the nested keys of the model (the
    node's own keys, ``NODE_ONLY_KEYS``, left out), and the dotted keys left out because only a
    ``/**`` section gives them and the model does not take them (a wildcard section is for every
    node, each using its part: no error, as in ``pneumatic-twins run``). A key of the node's own
    section that the model does not take stays in: ``AntistallParams.from_dict`` refuses it."""
    from twin_runtime.params import ParamSet, ParamSource, unflatten
    from antistall_twin.model.params import AntistallParams
    ps = ParamSet().add_files([os.fspath(x) for x in paths])
    for text in sets:
        ps.add_set(text)
    model_keys = {AntistallParams.key(f) for f in AntistallParams.__dataclass_fields__}
    keep, ignored = {}, []
    for k, (v, src) in ps.for_node(NODE_SECTION).items():
        if k.split(".")[0] in NODE_ONLY_KEYS:
            continue
        if k not in model_keys and isinstance(src, ParamSource) and src.wildcard_only:
            ignored.append(k)
            continue
        keep[k] = v
    return unflatten(keep), ignored


def load_params_yaml(*paths, sets=()):
    """AntistallParams from the antistall_plant section (and ``/**``) of ROS 2 params YAML files
    (later files winning) and ``--set antistall_plant.KEY=VALUE`` overrides (on top of the
    built-in set when no file is given), read by the runtime's own loader (twin_runtime.params),
    as ``pneumatic-twins run`` reads them."""
    from twin_runtime.params import ParameterError, parse_set
    from antistall_twin.model.params import AntistallParams
    for text in sets:
        if parse_set(text)[0] != NODE_SECTION:
            raise ParameterError(f"--set {text!r}: accepted {NODE_SECTION}.KEY=VALUE (analyze "
                                 f"reads the plant's parameters only)")
    where = ", ".join([str(x) for x in paths] + (["--set"] if sets else []))
    model = plant_section(paths, sets)[0]
    if not model:
        raise ParameterError(f"{where}: no '{NODE_SECTION}: ros__parameters:' section")
    try:
        return AntistallParams.from_dict(model)
    except ParameterError as e:
        raise ParameterError(f"{where}: node '{NODE_SECTION}': key '{e.key}' = {e.value!r}: "
                             f"accepted {e.accepted}") from None


def cmd_analyze(args):
    """Handler of `antistall analyze`; returns the exit status."""
    from antistall_twin.model.params import AntistallParams, ParameterError
    from antistall_twin.model.steady import SteadyStateError
    from antistall_twin.model.simplified import NondimError
    try:
        p = (load_params_yaml(*args.params, sets=args.sets) if args.params or args.sets
             else AntistallParams())
        from antistall_twin.analysis.report import analyze, format_text
        result = analyze(p, args.xi or None)
        if args.plots:
            from antistall_twin.analysis.plots import write_all
            try:
                os.makedirs(args.plots, exist_ok=True)
            except OSError as e:
                raise ParameterError(f"--plots {args.plots}: {e.strerror}") from None
            result["plots"] = write_all(p, args.plots, args.xi or None)
    except ParameterError as e:
        print(e.line(), file=sys.stderr)
        return e.exit_code
    except (SteadyStateError, NondimError) as e:
        return fail_line(e)
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        print(format_text(result))
        if args.plots:
            print("plots: " + ", ".join(result["plots"]))
    return 0


def register(subparsers):
    """Add `antistall analyze` to the pneumatic-twins CLI (entry point group pneumatic_twins.cli)."""
    ap = subparsers.add_parser("antistall", help="anti-stall valve twin: analysis",
                               description="Anti-stall valve command system twin (Tudosie & Olteanu).")
    sub = ap.add_subparsers(dest="antistall_command", metavar="COMMAND")
    an = sub.add_parser("analyze", help="stability conditions, transfer functions, step quality",
                        description="Transfer functions H_p (40), H_H (41), poles, stability "
                                    "conditions (44), (47) and step-response quality (fig. 5).")
    add_graph_options(an, params="ROS 2 params YAML with an antistall_plant section (repeatable, "
                                  "later files winning; default: the built-in set)",
                      sets="override one plant parameter (repeatable), e.g. antistall_plant."
                           "operating_point.pH_0=26500.0 for another flight regime; the analysis "
                           "is at operating_point (p2_0, pH_0)")
    an.add_argument("--xi", metavar="VALUE", type=_xi_value, action="append",
                    help="friction coefficient xi [N s/m] of one case (repeatable); default: the "
                         "paper's two cases xi_low and xi_high from the params")
    an.add_argument("--json", action="store_true", help="print one JSON object")
    an.add_argument("--plots", metavar="DIR", help="write fig4a.png, fig4b.png, fig5.png, bode_hp.png")
    an.set_defaults(func=cmd_analyze)

    def _usage(args):
        ap.print_help(sys.stderr)
        return 2
    ap.set_defaults(func=_usage)
    return ap


def main(argv=None):
    """Stand-alone entry (python -m antistall_twin.cli analyze ...)."""
    parser = argparse.ArgumentParser(prog="antistall")
    sub = parser.add_subparsers()
    register(sub)
    args = parser.parse_args(["antistall"] + list(sys.argv[1:] if argv is None else argv))
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
