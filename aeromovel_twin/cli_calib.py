"""``pneumatic-twins calibrate`` (entry point group ``pneumatic_twins.cli``; options: ``--help``).

Exit status 0, or 2 with one line ``error: ...`` (bad parameter, bad --fit KEY, bad --bounds, a run
that does not excite a key, bad field data); 3 with ``--strict`` for a fit that is not trusted
(``fit_ok`` false, said in one ``warning:`` line).
``aeromovel_twin.analysis.calibration`` does the work.
"""
from __future__ import annotations

import json
import sys

from aeromovel_twin.cli_field import alignment_line, csv_target, import_field_csv, \
    import_messages, import_options
from twin_runtime.cli_args import add_graph_options, fail_line as _fail, nonneg_float, nonneg_int, \
    positive_float, positive_int

__all__ = ["register", "cmd_calibrate"]


def register(subparsers) -> None:
    """Add ``calibrate`` to the ``pneumatic-twins`` argument parser (entry point)."""
    c = subparsers.add_parser(
        "calibrate", help="fit twin parameters to a field run (least squares on the replay "
                          "errors, 95 %% intervals, calibrated params YAML)",
        description="Fit chosen parameters of the Aeromovel twin to a field run (a field bag or "
                    "a CSV, imported to DIR/field_bag) by weighted least squares on the replay "
                    "errors: a Sobol design in the search box, then local fits "
                    "(scipy.optimize.least_squares) from the best points, in parallel on the "
                    "sweep engine, stopped at the noise level; weights: the sensor noise, x: "
                    "pulse/sqrt(12) (a repeated reading once), p1al/p2al: the pressure noise. "
                    "The field commands drive the twin; the clock offset is estimated (or "
                    "--start). Reports per signal the residual over the noise and its whiteness, "
                    "fit_ok and one warning line when the data do not support the fit (--strict: "
                    "exit 3), 95 % intervals for correlated residuals. Writes "
                    "DIR/calibrated.yaml (for --params), DIR/calibration.json and before/after "
                    "overlays DIR/calib_<signal>.png. See docs/replay.md 'Calibration'.")
    c.add_argument("field", metavar="FIELD_BAG_OR_CSV", help="field bag directory or CSV file")
    c.add_argument("--fit", metavar="KEY", nargs="+", default=[],
                   help="parameters to fit, written as in --set without the value "
                        "(aeromovel_plant.vehicle.mass_kg aeromovel_plant.valves.vp_k_qm ...; "
                        "a table's element as KEY[i]; the sensors' aeromovel_sensors."
                        "p1al_offset_pa, p2al_offset_pa, encoder_scale, encoder_phase act on "
                        "the readings)")
    c.add_argument("--fit-seal-table", metavar="N", type=positive_int, default=None,
                   help="also fit the seal table along the line: N knots (3-16) evenly spaced "
                        "over the run's measured travel, their factors (--seal-factors) "
                        "smoothed by a second-difference penalty (--seal-smoothing)")
    c.add_argument("--seal-factors", metavar="NAME", nargs="+", choices=("friction", "leak"),
                   default=["friction"],
                   help="with --fit-seal-table: the factors fitted at each knot (default "
                        "friction; leak; both)")
    c.add_argument("--seal-smoothing", metavar="SD", type=positive_float, default=None,
                   help="with --fit-seal-table: the prior standard deviation of a second "
                        "difference of the knot factors (default 0.1)")
    c.add_argument("--out", metavar="DIR", required=True, help="output directory")
    add_graph_options(c, params="extra ROS 2 params YAML for the twin (repeatable); the fit "
                                "starts from the values they give",
                      sets="override one twin parameter (repeatable); a fitted key's --set is its "
                           "start value",
                      duration="simulated seconds per run (default: the field run's length)")
    c.add_argument("--start", metavar="S", type=nonneg_float, default=None,
                   help="field time [s] that is the twin's t = 0 (default: estimated, as replay)")
    c.add_argument("--signals", metavar="NAME", nargs="+", default=None,
                   help="signals in the residuals (default: x p1al p2al)")
    c.add_argument("--workers", metavar="N", type=positive_int, default=2,
                   help="worker processes of the sweep engine's pool running the design points "
                        "and the local fits in parallel (default 2)")
    c.add_argument("--serial", action="store_true",
                   help="every run in this process (the same result, slower)")
    c.add_argument("--diff-step", metavar="H", type=positive_float, default=None,
                   help="relative finite-difference step (default 5e-3)")
    c.add_argument("--max-iterations", metavar="N", type=positive_int, default=30,
                   help="largest number of residual evaluations of each local least-squares fit "
                        "(default 30; a fit stops before once the Gauss-Newton step left is below "
                        "0.1 standard deviations)")
    c.add_argument("--starts", metavar="N", type=nonneg_int, default=None,
                   help="points of the space-filling (Sobol) design in the search box, evaluated "
                        "in parallel before the local fits (default 4 x the number of keys, "
                        "rounded up to a power of 2; 0: a local fit from the start only)")
    c.add_argument("--polish", metavar="N", type=positive_int, default=2,
                   help="local least-squares fits, in parallel, from the N best points of the "
                        "start and the design (default 2); while the best ends above 2 x the "
                        "noise, up to twice N more from the next best points")
    c.add_argument("--bounds", metavar="KEY=LO:HI", nargs="+", default=[],
                   help="the search box of a fitted key (default: its start / 4 .. x 4 inside "
                        "its declared range, --search-factor); must hold the start")
    c.add_argument("--search-factor", metavar="F", type=positive_float, default=4.0,
                   help="default search box: start / F .. start x F (default 4)")
    c.add_argument("--profile", metavar="KEY", default=None,
                   help="also the profile-likelihood 95 %% interval of this fitted key (the "
                        "others refitted on a grid of 6 values, in parallel)")
    c.add_argument("--strict", action="store_true",
                   help="exit status 3 when the fit is not trusted (fit_ok false: residuals "
                        "above 2 x the noise or not white, parameters not identifiable, not "
                        "converged, at the edge of the box)")
    c.add_argument("--engine", choices=("local", "dask", "serial"), default="local",
                   help="the sweep engine running the batches (default local: a process pool "
                        "of --workers; dask: --scheduler ADDRESS or a local cluster)")
    c.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="dask scheduler address (--engine dask)")
    c.add_argument("--seed", metavar="N", type=nonneg_int, default=0,
                   help="seed of the scrambled Sobol design (default 0)")
    c.add_argument("--no-plots", action="store_true", help="no before/after PNGs")
    c.add_argument("--json", action="store_true",
                   help="print one JSON line: estimates {KEY: value, initial, ci95}, cost_before, "
                        "cost_after, runs, wall_time_s, offset_s, correlation")
    import_options(c)
    c.set_defaults(func=cmd_calibrate)


JSON_KEYS = ("estimates", "fit_ok", "warning", "problems", "converged", "message", "nfev",
             "cost_before", "cost_after", "runs", "wall_time_s", "offset_s",
             "correlation", "alignment", "checks", "iterations", "signals_fitted", "calibrated_params",
             "mode", "s2", "signals", "optimizer", "profile", "step_left_sd")


def cmd_calibrate(args) -> int:
    from aeromovel_twin.analysis import calibration, compare
    from twin_runtime.backends.local import CallbackError
    from twin_runtime.field.calibrate import DEFAULT_DIFF_STEP
    from twin_runtime.field.replay import OutputGuard
    if not args.fit and not args.fit_seal_table:
        return _fail("give --fit KEY [KEY ...] and/or --fit-seal-table N")
    field, bag = args.field, csv_target(args.field, args.out)
    progress = sys.stderr if sys.stderr.isatty() and not args.json else None
    try:
        with OutputGuard(args.out):      # a failed calibration leaves nothing it wrote
            if bag:
                import_messages(import_field_csv(compare, field, bag, args), args.field,
                                "aeromovel")
                field = bag
            rep = calibration.calibrate(
                field, args.out, args.fit, args.params, args.sets, start_s=args.start,
                duration_s=args.duration, workers=1 if args.serial else args.workers,
                fit_signals=args.signals or calibration.FIT_SIGNALS,
                diff_step=args.diff_step or DEFAULT_DIFF_STEP, max_iterations=args.max_iterations,
                plots=not args.no_plots, progress=progress, starts=args.starts,
                polish=args.polish, bounds=args.bounds, search_factor=args.search_factor,
                profile=args.profile, seed=args.seed,
                engine="serial" if args.serial else args.engine, scheduler=args.scheduler,
                seal_table=args.fit_seal_table, seal_factors=args.seal_factors,
                seal_smoothing_sd=args.seal_smoothing or calibration.SEAL_SMOOTHING_SD,
                yaml_header=[f"calibrated by: pneumatic-twins calibrate {args.field}"
                             + (f" --fit {' '.join(args.fit)}" if args.fit else "")
                             + (f" --fit-seal-table {args.fit_seal_table}"
                                if args.fit_seal_table else "")])
    except OSError as exc:
        return _fail(exc)
    except CallbackError as exc:
        print(exc.line(), file=sys.stderr)
        return exc.exit_code
    rc = 3 if args.strict and not rep["fit_ok"] else 0
    if rep.get("warning"):
        print(f"warning: {rep['warning']}", file=sys.stderr)
    for c in rep.get("checks", []):
        print(f"warning: {rep['field_bag']}: {c}", file=sys.stderr)
    if args.json:
        sys.stdout.write(json.dumps({k: rep[k] for k in JSON_KEYS if k in rep}, default=str)
                         + "\n")
        return rc
    print(f"calibration of {len(rep['estimates'])} parameter(s) on {rep['field_bag']} "
          f"(mode {rep['mode']}, signals {', '.join(rep['signals_fitted'])})")
    print(alignment_line({**rep["alignment"], "offset_s": rep["offset_s"]}))
    w = max(len(k) for k in rep["estimates"])
    print(f"{'parameter':<{w}}  {'initial':>12}  {'estimate':>12}  {'95 % interval':>27}")
    for k, e in rep["estimates"].items():
        ci = (f"[{e['ci95'][0]:>12.6g}, {e['ci95'][1]:>12.6g}]" if e["ci95"] else
              f"{'(not identifiable)':>28}")
        print(f"{k:<{w}}  {e['initial']:>12.6g}  {e['value']:>12.6g}  {ci} {e['unit']}"
              + ("" if rep["fit_ok"] else " (fit not trusted)"))
        if e.get("ci95_profile"):
            lo, hi = e["ci95_profile"]
            print(f"{'':<{w}}  {'':>12}  {'profile':>12}  [{_g(lo):>12}, {_g(hi):>12}]")
    keys = list(rep["estimates"])
    if len(keys) > 1:
        print("correlation:")
        for i, k in enumerate(keys):
            print(f"  {k:<{w}} " + " ".join(f"{rep['correlation'][k][j]:+.3f}"
                                              if rep['correlation'][k][j] is not None else "   nan"
                                              for j in keys))
    print(f"cost (1/2 sum of squared weighted errors): {rep['cost_before']:.6g} -> "
          f"{rep['cost_after']:.6g} ({rep['residuals']} residuals, s^2 = {rep['s2']:.3g})")
    for n, e in rep["signals"].items():
        b, a = e.get("before") or {}, e.get("after") or {}
        if b.get("rms") is None or a.get("rms") is None:
            continue
        print(f"  {n:<5} RMS error {b['rms']:.4g} -> {a['rms']:.4g} {e['unit']}"
              + (f" (sigma {e['sigma']:.4g})" if e.get("sigma") else "")
              + ("" if e["fitted"] else " (not fitted)"))
    for n, e in rep["signals"].items():
        f = e.get("fit")
        if f:
            print(f"  {n:<5} residual RMS / noise {f['rms_over_sigma']:.3g}, lag-1 "
                  f"autocorrelation {f['lag1_autocorrelation']:+.2f}"
                  + (f", Ljung-Box p {f['ljung_box_p']:.2g}" if f["whiteness_tested"] else
                     " (whiteness not tested: quantised)"))
    opt = rep["optimizer"]
    print(f"{rep['runs']} twin runs ({opt['design_points']} design points, "
          f"{opt['local_fits']} local fits), best fit: {rep['nfev']} evaluations, "
          f"{'converged' if rep['converged'] else 'NOT converged'} ({rep['message']}); "
          f"{rep['wall_time_s']:.1f} s wall")
    print("fit_ok: " + ("true" if rep["fit_ok"] else "false (see the warning)"))
    print(f"params: {rep['calibrated_params']}")
    for p in rep["plots"].values():
        print(f"plot: {p}")
    return rc


def _g(v):
    return "-" if v is None else f"{v:.6g}"
