"""Command line: a thin dispatcher over the library. Every bad input ends with a one-line
message naming the file or parameter and a non-zero exit, never a traceback."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from cellwet import CellwetError, __version__

# the presets of cellwet.sim.params.PRESETS, named here so that --help imports no numerics
# (a test keeps the two lists equal)
PRESET_NAMES = ("paper", "standard", "accurate", "draft")
# cellwet.analysis.contact.FOOTPRINT_EDGES, the default first (not imported: the CLI starts light)
FOOTPRINT_EDGES = ("fit", "ridge", "threshold")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """--help with every option's default: "(default: X)" appended to a help text that does not
    already say its default (an option without a default, a flag, says nothing). Epilogs keep their
    lines (the config keys of ``analyze --help``)."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if ("default" in text or d is None or d is False or d is argparse.SUPPRESS or action.nargs == 0
                or isinstance(d, list) or not action.option_strings):
            return text
        shown = f"{d:g}" if isinstance(d, float) else f"{d:,}" if isinstance(d, int) and d >= 10_000 else str(d)
        return f"{text} (default: {shown})" if text else f"default: {shown}"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``cellwet CMD: error: ...`` and exit 2 (no usage dump); every
    command's --help shows each option's default (:class:`_HelpFormatter`)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(convert, ok, expected: str):
    """An argparse type: ``convert(text)`` (float or int), finite and ``ok``, else a one-line
    'expected ..., got ...'."""
    def parse(text: str):
        try:
            v = convert(text)
        except ValueError:
            v = None
        if v is None or not (math.isfinite(v) and ok(v)):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return v

    return parse


_positive = _number(float, lambda v: v > 0, "a finite positive number")
_non_negative = _number(float, lambda v: v >= 0, "a finite number >= 0")
_index = _number(int, lambda v: v >= 0, "an integer >= 0")
_at_least_one = _number(int, lambda v: v >= 1, "an integer >= 1")
_finite = _number(float, lambda v: True, "a finite number")


def _cmd_scenes(args) -> int:
    from cellwet.sim.scene import build_scene, builtin_scene_names

    for name in builtin_scene_names():
        sc = build_scene(name)
        print(f"{name:18s} {sc.description}\n{'':18s} reproduces: {sc.reproduces}")
    return 0


def _cmd_simulate(args) -> int:
    from cellwet.sim.scene import build_scene, parse_sets
    from cellwet.workflows.simulate import StoredSummary, simulate_scene

    scene = build_scene(args.scene, preset_name=args.preset, sets=parse_sets(args.set))
    s = simulate_scene(scene, args.out, force=args.force, resume=args.resume,
                       progress=not args.quiet, checkpoint_every_s=args.checkpoint_every_s)
    print(f"{scene.name}: speed {_num(s['speed_um_per_s'], '.4g')} um/s "
          f"({_num(s['speed_um_per_min'], '.3g')} um/min), "
          f"H_eff {_num(s['effective_height_um'], '.3g')} um, length {_num(s['cell_length_um'], '.3g')} um, "
          f"steady={s['steady']} after {s['sim_time_s']:.1f} s ({s['wall_s']:.1f} s wall); "
          f"{s['stop_reason']}")
    if s["contact_angle_deg"] is not None:
        print(f"contact angle {s['contact_angle_deg']:.1f} deg")
    if s["cell_pieces"] != 1:
        print(f"warning: the cell ends in {s['cell_pieces']} pieces; speed and H_eff describe no "
              "single cell")
    if isinstance(s, StoredSummary):
        print(f"finished earlier: {args.out}/summary.json (nothing rerun)")
    else:
        print(f"wrote {args.out}/summary.json, timeseries.csv, fields.npz, shape.png")
    return 0


def _num(v, fmt: str) -> str:
    """A number for a message; a missing or non-finite one as 'undefined'."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return "undefined"
    return format(f, fmt) if math.isfinite(f) else "undefined"


def _cmd_reproduce(args) -> int:
    from cellwet.paper.reproduce import reproduce, steadiness_note
    from cellwet.sim.scene import parse_sets

    if args.matrix is not None:
        from cellwet.paper.readings import reproduce_matrix

        if args.set:
            raise CellwetError("--set with --matrix: put the overrides in the matrix file's readings "
                               "(each reading's sets = {...})")
        res = reproduce_matrix(args.figure, matrix=args.matrix, out=args.out, preset=args.preset,
                               jobs=args.jobs, force=args.force, scheduler=args.scheduler,
                               continuation=args.continuation)
        wide = res["matrix"]
        for name in res["readings"]:
            print(f"{name}: {int((wide[name] == 'holds').sum())} of {len(wide)} claims hold "
                  f"({', '.join(f'{k}={v}' for k, v in res['readings'][name]['sets'].items())})")
        if res["removed_readings"]:
            gone = res["removed_readings"]
            print(f"removed {len(gone)} reading folder(s) an earlier run wrote for readings not in this matrix: "
                  + ", ".join(f"{args.out}/readings/{n}" for n in gone))
        for n in res["kept_readings"]:
            print(f"kept {args.out}/readings/{n} (a reading not in this matrix): files were added there during "
                  "the run that cellwet did not write; move it away yourself")
        print(f"wrote {args.out}/claims_matrix.csv, claims_matrix.md, claims_matrix.png and readings/NAME/")
        return 0
    res = reproduce(args.figure, out=args.out, preset=args.preset, jobs=args.jobs, force=args.force,
                    scheduler=args.scheduler, sets=parse_sets(args.set), continuation=args.continuation)
    for c in res["claims"]:
        print(f"[{'holds' if c['holds'] else 'FAILS'}] {c['id']}: {c['claim']} -- {c['evidence'][:160]}"
              + steadiness_note(c))
    print(f"wrote {args.out}/claims.json and per-figure CSV and PNG")
    return 0


_chamber_h = _number(float, lambda v: 2.0 <= v <= 20.0, "a chamber height from 2 to 20 um")


def _cmd_branches(args) -> int:
    from cellwet.paper.branches import write_branches
    from cellwet.paper.readings import builtin_readings_path, read_readings

    if args.preset not in PRESET_NAMES:
        raise CellwetError(f"--preset {args.preset}: not a preset ({', '.join(PRESET_NAMES)})")
    if args.preset == "paper":
        raise CellwetError("--preset paper: its lab frame has no travelling-wave map; use standard or accurate")
    heights = sorted(set(args.h_um or [4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]))
    if len(heights) < 2:
        raise CellwetError(f"--h-um {heights[0]:g}: give at least two distinct heights")
    shipped = read_readings(builtin_readings_path())
    names = args.reading or ["unit", "printed"]
    unknown = [n for n in names if n not in shipped]
    if unknown:
        raise CellwetError(f"--reading {unknown[0]}: not a shipped reading ({', '.join(shipped)})")
    from cellwet.sim.scene import parse_sets

    extra = parse_sets(args.set)
    fixed = {"chamber_height_um", "chamber_start", "domain_y_um", "ny", "substrate_thickness_um", "grid", "domain_um",
             "face_sweep_period_s", "face_refinement", "repulsion_refinement"} & set(extra)
    if fixed:
        raise CellwetError(f"--set {sorted(fixed)[0]}: branches sets the chamber height, its box and its rows "
                           "itself (unswept, mirror-symmetric)")
    readings = {n: {**shipped[n]["sets"], **extra} for n in names}
    if args.ds is not None and not args.arclength:
        raise CellwetError(f"--ds {args.ds:g}: the step of --arclength; without it the heights are solved "
                           "one by one (--h-um)")
    df = write_branches(readings, out=args.out, preset=args.preset, h_values_um=heights, arclength=args.arclength,
                        ds=0.4 if args.ds is None else args.ds, jobs=args.jobs,
                        locate_tol_um=args.locate_tol_um, force=args.force,
                        verbosity=min(args.log_verbose, 2))
    for (reading, branch), g in df.groupby(["reading", "branch"], sort=False):
        unchecked = g[g.verified == False]  # noqa: E712  (None: not checkable, a pair spanning no plane)
        verdicts = ", ".join(f"{h:g} {'stable' if st else 'unstable'}" for h, st in zip(g.h_um, g.stable))
        print(f"{reading} {branch}: {len(g)} states (h um: {verdicts})"
              + (f"; not confirmed on the map at h = {', '.join(f'{h:g}' for h in unchecked.h_um)}"
                 if len(unchecked) else ""))
    if df.empty:
        _say(f"cellwet branches: no steady state found at any height (why: {args.out}/branches.md); "
             "try --preset standard or other heights")
        return 1
    import pandas as pd

    bif = pd.read_csv(Path(args.out) / "bifurcations.csv")
    for b in bif.itertuples():
        print(f"{b.reading}: {b.kind} ({b.mode} mode) at h = {b.h_um:.3f} um, within [{b.h_low_um:.3f}, "
              f"{b.h_high_um:.3f}] um{'' if b.located else ' (not located: ' + str(b.message) + ')'}")
    print(f"wrote {args.out}/branches.csv, bifurcations.csv, branches.md, branches.png")
    return 0


# validate's options: the ranges of cellwet.paper.validation (not imported: the CLI starts light;
# a test keeps them equal)
_eps_um = _number(float, lambda v: 0.5 <= v <= 4.0, "an interface width from 0.5 to 4 um")
_young_adhesion = _number(float, lambda v: 0.0 < v < 40.0,
                          "an adhesion above 0 and below 40 pN (Young's law needs 0 < A < 2 gamma)")
_grid_nx = _number(int, lambda v: 16 <= v <= 1024, "a grid size from 16 to 1024")
_even_grid_nx = _number(int, lambda v: 16 <= v <= 1024 and v % 2 == 0, "an even grid size from 16 to 1024")
_validate_time_s = _number(float, lambda v: 2.0 <= v <= 1e4, "a time limit from 2 to 10000 s")
# the validate options that only some studies read: naming one for a study not run is refused
_VALIDATE_OPTION_STUDIES = {"eps": ("young",), "young_adhesion": ("young",), "finest_nx": ("convergence",),
                            "convergence_nx": ("convergence",), "max_time_s": ("fig2", "convergence")}


def _cmd_validate(args) -> int:
    from cellwet.paper.validation import run_validation

    studies = tuple(dict.fromkeys(args.study)) if args.study else ("young", "fig2", "convergence")
    for opt, needs in _VALIDATE_OPTION_STUDIES.items():
        if getattr(args, opt) is not None and not set(needs) & set(studies):
            raise CellwetError(f"--{opt.replace('_', '-')}: only for --study {' or '.join(needs)}, which "
                               f"is not run (--study {' '.join(studies)})")
    res = run_validation(args.out, studies=studies, jobs=args.jobs, quick=args.quick, force=args.force,
                         eps_list=args.eps, young_adhesions=args.young_adhesion,
                         finest_nx=args.finest_nx, max_time_s=args.max_time_s,
                         convergence_nx=args.convergence_nx)
    print(res["table"])
    print(f"wrote {args.out}/validation.md and CSV tables ({res['n_runs']} runs)")
    return 0


def _dic_options(args) -> dict:
    """--dic-method and --shear-angle-deg as keywords, refused with another modality or segmenter
    (an option that would do nothing must not pass silently)."""
    from cellwet.analysis.segment import dic_option_conflict

    given = {k: v for k, v in (("dic_method", args.dic_method), ("shear_angle_deg", args.shear_angle_deg))
             if v is not None}
    flag = {"dic_method": "--dic-method", "shear_angle_deg": "--shear-angle-deg"}
    conflict = dic_option_conflict(given, modality=args.modality, segmenter=args.segmenter,
                                   masks=bool(getattr(args, "masks", None)), dic_method=given.get("dic_method"))
    if conflict is not None:
        k, why = conflict
        raise CellwetError(flag[k] + ": " + {
            "masks": "an option of the segmentation, which --masks replaces",
            "modality": f"an option of --modality dic, not {args.modality}",
            "segmenter": f"an option of the classical segmenter, not --segmenter {args.segmenter}",
            "texture": "an option of --dic-method reconstruct (texture has no shear angle)"}[why])
    return given


def _cmd_track(args) -> int:
    from cellwet.analysis.pipeline import track_stack

    res = track_stack(args.stack, out=args.out, modality=args.modality,
                      pixel_size_um=args.pixel_size_um, frame_interval_s=args.frame_interval_s,
                      cell_diameter_um=args.cell_diameter_um, lag_s=args.lag_s, force=args.force,
                      channel=args.channel, series=args.series, masks=args.masks,
                      linker=args.linker, segmenter=args.segmenter, cellpose_model=args.cellpose_model,
                      z=args.z, z_project=args.z_project, **_dic_options(args))
    print(f"tracked {res['n_tracks']} cells over {res['n_frames']} frames; wrote {args.out}/tracks.csv, "
          "labels.tif, tracks.xml")
    return 0


def _cmd_segment(args) -> int:
    from cellwet.analysis.pipeline import segment_stack

    res = segment_stack(args.stack, out=args.out, modality=args.modality, pixel_size_um=args.pixel_size_um,
                        cell_diameter_um=args.cell_diameter_um, force=args.force, channel=args.channel,
                        series=args.series, segmenter=args.segmenter, cellpose_model=args.cellpose_model,
                        z=args.z, z_project=args.z_project, **_dic_options(args))
    print(f"segmented {res['n_objects']} objects in {res['n_frames']} frames; wrote {args.out}/labels.tif, "
          "objects.csv")
    return 0


def _z_args(sp) -> None:
    """--z and --z-project of track and segment: the plane of each time point of a T x Z x Y x X stack."""
    sp.add_argument("--z", type=_index, default=None, metavar="INDEX",
                    help="a stack with z slices (T x Z x Y x X: an ImageJ hyperstack, an OME-TIFF, or a plain "
                    "4D array, then read as T x Z): segment z slice INDEX of each time point, from 0 (default: "
                    "none; such a stack needs --z or --z-project, a stack without z slices takes neither)")
    sp.add_argument("--z-project", choices=("max", "mean"), default=None,
                    help="a stack with z slices: segment the maximum or mean projection of each time point's "
                    "z slices instead of one slice (default: none)")


def _cmd_contact(args) -> int:
    from cellwet.analysis.pipeline import contact_pair

    res = contact_pair(args.top, args.bottom, out=args.out, pixel_size_um=args.pixel_size_um,
                       force=args.force, channel=args.channel, footprint_edge=args.footprint_edge)
    print(f"matched {res['n_cells']} cells; wrote {args.out}/contact.csv")
    return 0


def _cmd_analyze(args) -> int:
    from cellwet.workflows.analyze import analyze_manifest

    res = analyze_manifest(args.manifest, out=args.out, force=args.force, jobs=args.jobs, config=args.config,
                           linker=args.linker, scheduler=args.scheduler)
    print(f"analysed {res['n_cells']} cells in {res['n_conditions']} conditions; "
          f"report: {res['report']}")
    return 0


# train-segmenter --samples's default (cellwet.analysis.trainable.DEFAULT_SAMPLES; not imported here:
# --help stays fast)
_TRAIN_SAMPLES = 100_000
_train_samples = _number(int, lambda v: v >= 3, "an integer >= 3 (one pixel per class at least)")


def _cmd_train_segmenter(args) -> int:
    import json
    import time

    from cellwet.analysis import trainable
    from cellwet.analysis.pipeline import train_segmenter

    pixel_size_um = trainable.pixel_size_of(args.images, args.pixel_size_um)
    t0 = time.perf_counter()
    res = train_segmenter(args.images, args.masks, pixel_size_um=pixel_size_um, out=args.out,
                          force=args.force, seed=args.seed, smooth_px=args.smooth_px, samples=args.samples,
                          jobs=args.jobs)
    meta = json.loads((Path(args.out) / trainable.MODEL_JSON).read_text(encoding="utf-8"))
    print(f"trained on {res['n_images']} frame(s), {res['n_objects']} cells at {pixel_size_um:g} um/px "
          f"({'--pixel-size-um' if args.pixel_size_um is not None else 'from the file metadata'}): "
          f"{res['n_pixels']} sampled pixels from {meta.get('n_training_frames', res['n_images'])} frame(s) "
          f"(budget --samples {args.samples}, split across frames and the 3 classes), {args.jobs} job(s), "
          f"{time.perf_counter() - t0:.1f} s; wrote {args.out}/model.joblib, model.json")
    return 0


def _cmd_synth(args) -> int:
    # an option another one makes void is refused, not ignored
    void = [(o, "--from-run", "it renders one run, not the model table's experiment")
            for o, given in (("--small", args.small), ("--cache", args.cache), ("--preset", args.preset),
                             ("--jobs", args.jobs)) if given and args.from_run]
    void += [(o, "--cache", "it only applies to the model stage, which runs with --cache")
             for o, given in (("--preset", args.preset), ("--jobs", args.jobs)) if given and not args.cache
             and not args.from_run]
    if void:
        o, other, why = void[0]
        raise CellwetError(f"{o} with{'' if other == '--from-run' else 'out'} {other}: {o} would be ignored "
                           f"({why}); drop {o}")
    if args.from_run:
        from cellwet.synth.from_run import write_from_run

        res = write_from_run(args.from_run, args.out, seed=args.seed, force=args.force)
        print(f"wrote {', '.join(res['files'])} and a manifest to {args.out} ({res['note']})")
        return 0
    from cellwet.synth.experiment import SynthConfig, write_experiment
    from cellwet.synth.model_stage import BUNDLED_TABLE, read_table, run_model_stage, table_differences

    cfg = SynthConfig.small() if args.small else SynthConfig()
    model = None
    if args.cache:
        print(f"model stage: one {args.preset or 'standard'} chamber simulation per height and coating "
              f"(cache {args.cache}) ...", flush=True)
        model, _ = run_model_stage(cfg.heights_um, cfg.coatings, preset=args.preset or "standard",
                                   cache_dir=args.cache, jobs=args.jobs or 1)
        diff = table_differences(model, read_table(BUNDLED_TABLE))
        print("model stage: " + ("reproduces the committed model table" if not diff else
                                 "differs from the committed model table: " + "; ".join(diff)), flush=True)
    print("rendering ...", flush=True)
    res = write_experiment(args.out, cfg, seed=args.seed, model=model, force=args.force)
    print(f"wrote {res['n_files']} image files and a manifest to {args.out} "
          f"(ground truth in {args.out}/truth)")
    return 0


def _cmd_compare(args) -> int:
    from cellwet.report.compare import compare

    res = compare(args.experiment, args.model, out=args.out, force=args.force)
    a = res["agreement"]
    if not a["n_conditions"]:
        print("no condition (chamber height, bottom coating) of the experiment has a positive model speed at "
              "the same height: the plot shows both, the agreement is not computed")
    print(f"agreement over {a['n_conditions']} condition(s): experiment / model speed {a['slope_exp_over_model']:.3f} "
          f"(slope through the origin; per condition {a['min_exp_over_model']:.3f}-{a['max_exp_over_model']:.3f}), "
          f"Pearson r {a['pearson_r']:.3f}")
    print(f"wrote {res['figure']}, compare.csv, agreement.json")
    return 0


def _cmd_fit(args) -> int:
    from cellwet.workflows.fit import fit_command

    res = fit_command(args.analysis_dir, config=args.config, out=args.out, force=args.force, cache=args.cache,
                      jobs=args.jobs, scheduler=args.scheduler, progress=not args.log_quiet)
    r = res["result"]
    for _, row in r.summary.iterrows():
        print(f"{row['parameter']}: {row['median']:.4g} (95% {row['q2_5']:.4g} - {row['q97_5']:.4g}), "
              f"{row['identification']}")
    d = r.info["diagnostics"]
    print(f"{r.info['design']['n_runs']} runs ({r.info['design']['n_runs_excluded']} excluded), acceptance "
          f"{d['acceptance_fraction_mean']:.2f}, autocorrelation time {max(d['autocorr_time_steps']):.1f} steps")
    print(f"wrote {args.out}/fit.md, fit.json, posterior.csv, corner.png, predictive.png")
    return 0


def _cmd_demo(args) -> int:
    from cellwet.workflows.demo import run_demo

    res = run_demo(args.out, force=args.force)
    print(f"demo finished in {res['wall_s']:.0f} s; report: {res['report']}")
    return 0


def _positive_int(text: str) -> int:
    """argparse type of --jobs: an integer >= 1 (and not absurdly many processes)."""
    v = _at_least_one(text)
    cap = max(64, 4 * (os.cpu_count() or 1))
    if v > cap:
        raise argparse.ArgumentTypeError(f"expected at most {cap} processes on this machine, got {v}")
    return v


def _cmd_theory(args) -> int:
    if args.theory == "point":
        from cellwet.theory.rectangle import point_stress_speed

        v = point_stress_speed(band_width_um=args.band_width_um, stress_pN_per_um=args.stress_pN_per_um,
                               viscosity_pN_s_per_um=args.viscosity_pN_s_per_um, height_um=args.height_um)
        print(f"v_c = lambda beta / (4 nu H) = {v:.5g} um/s ({60 * v:.4g} um/min)")
    elif args.theory == "two-rect":
        from cellwet.theory.two_rectangles import two_rectangle_speeds

        v = two_rectangle_speeds(h1_um=args.h1_um, h2_um=args.h2_um, beta=args.beta, length_um=args.length_um,
                                 band_width_um=args.band_width_um, stress_pN_per_um=args.stress_pN_per_um,
                                 viscosity_pN_s_per_um=args.viscosity_pN_s_per_um,
                                 friction_Pa_s_per_um=args.friction_Pa_s_per_um)
        print(f"two rectangles H1={args.h1_um:g}, H2={args.h2_um:g} um, beta={args.beta:g}: "
              f"v_c = {v['s14_corrected_um_per_s']:.5g} um/s (S14 corrected), "
              f"{v['s14_as_printed_um_per_s']:.5g} (S14 as printed), "
              f"{v['s15_large_alpha_um_per_s']:.5g} (S15 large-alpha)")
    elif args.theory == "check":
        from cellwet.paper.check2d import write_check

        df = write_check(args.out, dx_um=args.dx_um, force=args.force)
        print(df[["case", "height_um", "v_2d_um_per_s", "v_theory_um_per_s", "ratio_2d_over_theory"]]
              .to_string(index=False))
    elif args.theory == "predict":
        from cellwet.paper.check2d import predict_from_run

        r = predict_from_run(args.run)
        print(", ".join(f"{k} = {_num(v, '.4g')}" for k, v in r.items()))
    return 0


# the bench options that only some suites read: naming one for another suite is refused, not ignored
_BENCH_OPTION_SUITES = {"presets": ("placement", "rows"), "window_s": ("sim",), "large": ("analysis",),
                        "jobs": ("placement", "rows", "map", "matrix", "train", "fit", "stokes"),
                        "quick": ("sim", "placement", "analysis", "profile", "speed", "map", "matrix", "train",
                                  "fit", "stokes")}


def _preset_list(text: str | None) -> tuple[str, ...] | None:
    """bench --presets: comma-separated names, none empty, none twice (None: not given)."""
    if text is None:
        return None
    names = tuple(x.strip() for x in text.split(","))
    if not any(names):
        raise CellwetError(f"--presets: expected at least one preset or variant (comma-separated names), "
                           f"got {text!r}")
    if any(not n for n in names):
        raise CellwetError(f"--presets: expected comma-separated preset or variant names, got an empty "
                           f"name in {text!r}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise CellwetError(f"--presets: expected each preset once, got {twice[0]!r} twice in {text!r}")
    return names


_bench_window_s = _number(float, lambda v: 2.0 <= v <= 3600.0, "a window from 2 to 3600 s of model time")


def _cmd_bench(args) -> int:
    for opt, suites in _BENCH_OPTION_SUITES.items():
        if getattr(args, opt) not in (None, False) and args.suite not in suites:
            raise CellwetError(f"--{opt.replace('_', '-')}: only for --suite {' or '.join(suites)}, "
                               f"not {args.suite}")
    if args.scene != "single" and args.suite == "rows":
        raise CellwetError("--scene: the rows study is of the one-substrate scene only")
    if args.scene != "single" and args.suite != "placement":
        raise CellwetError(f"--scene {args.scene}: only for --suite placement, not {args.suite}")
    if args.suite == "analysis":
        from cellwet.bench.analysis import run_analysis_bench

        res = run_analysis_bench(args.out, quick=args.quick, large=args.large, force=args.force)
        print(res["table"])
        return 0
    if args.suite == "train":
        from cellwet.bench.analysis import run_train_bench

        res = run_train_bench(args.out, quick=args.quick, jobs=args.jobs, force=args.force)
        print(res["table"])
        return 0
    if args.suite in ("profile", "speed"):
        from cellwet.bench.speed import run_profile_bench, run_speed_bench

        if args.suite == "profile":
            res = run_profile_bench(args.out, quick=args.quick, force=args.force)
        else:
            from cellwet.paper.figures import fig2_specs

            res = run_speed_bench(args.out, quick=args.quick, force=args.force,
                                  sweep_specs=fig2_specs("draft" if args.quick else "standard"))
        print(res["table"])
        print("\n".join(res.get("targets", [])))
        return 0
    if args.suite == "map":
        from cellwet.bench.speed import run_map_bench
        from cellwet.paper.figures import fig4a_map_specs

        specs = fig4a_map_specs("draft", 3) if args.quick else fig4a_map_specs("standard", 8)
        res = run_map_bench(args.out, specs, quick=args.quick, force=args.force,
                            jobs=2 if args.jobs is None else args.jobs)
        print("\n".join(res["targets"]))
        return 0
    if args.suite == "matrix":
        from cellwet.bench.speed import MATRIX_READINGS, run_matrix_bench
        from cellwet.paper.readings import builtin_readings_path, read_readings, reproduce_matrix, write_readings

        shipped = read_readings(builtin_readings_path())
        chosen = {n: shipped[n] for n in MATRIX_READINGS}

        def run_matrix(out_dir, jobs):  # --quick: Fig. S3's two static caps at draft, that the suite runs
            path = write_readings(chosen, out_dir.parent / "readings.toml")
            res = reproduce_matrix(["s3"] if args.quick else ["all"], matrix=path, out=out_dir,
                                   preset="draft" if args.quick else "standard", jobs=jobs)
            return res["matrix"], res["distinct_runs"]

        res = run_matrix_bench(args.out, run_matrix, quick=args.quick, force=args.force,
                               jobs=2 if args.jobs is None else args.jobs)
        print("\n".join(res["targets"]))
        return 0
    if args.suite == "stokes":
        from cellwet.bench.stokes_lag import run_stokes_bench

        res = run_stokes_bench(args.out, quick=args.quick, force=args.force,
                               jobs=2 if args.jobs is None else args.jobs)
        print(res["table"])
        print("\n".join(res["targets"]))
        return 0
    if args.suite == "fit":
        from cellwet.bench.fit import run_fit_bench

        res = run_fit_bench(args.out, quick=args.quick, jobs=2 if args.jobs is None else args.jobs,
                            force=args.force)
        print(res["table"])
        print("\n".join(res["targets"]))
        return 0
    if args.suite == "continuation":
        from cellwet.bench.simulator import run_continuation_study

        res = run_continuation_study(args.out, force=args.force)
        print(res["table"])
        print("\n".join(res.get("targets", [])))
        return 0
    presets = _preset_list(args.presets)
    jobs = 2 if args.jobs is None else args.jobs
    if args.suite == "placement":
        from cellwet.bench.simulator import run_placement_study

        if presets is None:
            presets = ("draft", "standard") if args.quick else ("draft", "standard", "accurate")
        res = run_placement_study(args.out, force=args.force, jobs=jobs, scene=args.scene,
                                  presets=presets)
        print(res["text"])
        return 0
    if args.suite == "rows":
        from cellwet.bench.simulator import ROWS_STUDY, run_placement_study

        res = run_placement_study(args.out, force=args.force, jobs=jobs, scene="single",
                                  presets=ROWS_STUDY if presets is None else presets, offsets=1,
                                  title="rows", paper_window_s=5.0)
        print(res["text"])
        return 0
    if args.suite == "extremes":
        from cellwet.bench.extremes import run_extremes

        res = run_extremes(args.out, force=args.force)
        print(res["table"])
        return 0
    from cellwet.bench.simulator import run_sim_bench

    res = run_sim_bench(args.out, quick=args.quick, window_s=args.window_s, force=args.force)
    print(res["table"])
    print("\n".join(res["targets"]))
    return 0


# analyze --help's epilog: the config keys (cellwet.analysis.config; not imported: --help stays fast;
# a test keeps the two equal)
_ANALYZE_EPILOG = """\
--config FILE.toml: one table per kind of time-lapse in the manifest ([dic], [phase], [fluorescence]);
every key optional, a missing one keeps the paper's protocol, an unknown one is refused:

  [dic]
  modality = "dic"              # dic | phase | fluorescence
  segmenter = "classical"       # or a train-segmenter model folder, or "cellpose" with cellpose_model
  cellpose_model = "FILE"       # segmenter = "cellpose": the weights file
  cell_diameter_um = 10.0       # um
  dic_method = "reconstruct"    # modality dic: reconstruct | texture
  shear_angle_deg = 45.0        # degrees from the image's +x axis towards +y
  lag_s = 45.0                  # s between the positions that give V_x
  [dic.linking]
  linker = "trackpy"            # trackpy | laptrack
  search_range_um = 8.0         # um a cell may move between frames
  memory_frames = 2             # frames a cell may be missed and still linked
  [dic.filters]
  encounter_distance_um = 12.0  # um: track pieces nearer another cell are cut
  min_frames = 5                # keep pieces longer than this many frames
  end_margin_um = 30.0          # um from a chamber end

Full description: docs/analysis.md ("Configuring an experiment") and the command reference
docs/commands.md, in the cellwet repository.
"""


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cellwet", description="cellwet: phase-field model of crawling "
                                "cells and analysis of confined-migration experiments")
    p.add_argument("--version", action="version", version=f"cellwet {__version__}")
    p.add_argument("-v", "--verbose", dest="log_verbose", action="count", default=0,
                   help="more messages (-vv: debug)")
    p.add_argument("-q", "--quiet", dest="log_quiet", action="count", default=0,
                   help="errors only, no progress bars")
    sub = p.add_subparsers(dest="command", required=True)

    def verbosity_args(sp):
        # the same flags after the command name (cellwet track ... -q); SUPPRESS keeps the top-level value
        sp.add_argument("-v", "--verbose", dest="log_verbose", action="count", default=argparse.SUPPRESS,
                        help="more messages (-vv: debug)")
        sp.add_argument("-q", dest="log_quiet", action="count", default=argparse.SUPPRESS,
                        help="errors only, no progress bars")

    def segmenter_arg(sp):
        sp.add_argument("--segmenter", metavar="MODEL_DIR", default="classical",
                        help="classical (default), a model folder written by cellwet train-segmenter, or "
                        "cellpose (with --cellpose-model; the optional extra cellwet[cellpose])")
        sp.add_argument("--cellpose-model", metavar="PATH", default=None,
                        help="--segmenter cellpose: the Cellpose weights file (none is downloaded)")
        sp.add_argument("--dic-method", choices=("reconstruct", "texture"), default=None,
                        help="--modality dic, classical segmenter: reconstruct (default: integrate the "
                        "shear relief back to a thickness) or texture (local contrast)")
        sp.add_argument("--shear-angle-deg", type=_finite, default=None,
                        help="--dic-method reconstruct: the microscope's shear direction, degrees from "
                        "the image's +x axis towards +y (the row index); default 45")

    def modality_and_pixel_args(sp):
        sp.add_argument("--modality", choices=("dic", "phase", "fluorescence"), default="dic",
                        help="how the frames are segmented: dic (thickness reconstruction), phase (local texture) "
                        "or fluorescence (the paper's threshold)")
        sp.add_argument("--pixel-size-um", type=_positive, default=None,
                        help="pixel size in um (default: the file's metadata; refused when both are absent, or "
                        "given and the metadata disagree)")

    def out_arg(sp, required=True):
        sp.add_argument("--out", required=required, help="output folder (refused if not empty)")
        sp.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")

    sp = sub.add_parser("scenes", help="list built-in scenes")
    sp.set_defaults(func=_cmd_scenes)

    sp = sub.add_parser("simulate", help="run one scene to steady state")
    sp.add_argument("scene", help="built-in scene name or a .toml file")
    sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a physical or numerical key (repeatable)")
    sp.add_argument("--preset", default="standard",
                    help="numerics preset: " + ", ".join(PRESET_NAMES) + " (docs/performance.md)")
    sp.add_argument("--resume", action="store_true",
                    help="continue an interrupted or killed run from its newest checkpoint (DIR/checkpoint.npz "
                    "or a killed run's staging folder beside DIR); a finished DIR is not rerun")
    sp.add_argument("--checkpoint-every-s", type=_positive, default=20.0, metavar="S",
                    help="write the checkpoint every S seconds of model time (default 20)")
    sp.add_argument("--quiet", action="store_true", help="no progress lines")
    out_arg(sp)
    sp.set_defaults(func=_cmd_simulate)

    sp = sub.add_parser("reproduce", help="reproduce the paper's simulation figures with checked claims")
    sp.add_argument("figure", nargs="+", help="fig2 fig3 fig4 s2 s3 s4 s6 s7 s8 s12, or all")
    sp.add_argument("--preset", default="standard",
                    help="numerics preset: " + ", ".join(PRESET_NAMES) + " (docs/performance.md)")
    sp.add_argument("--jobs", type=_positive_int, default=1, help="runs in parallel (processes)")
    sp.add_argument("--scheduler", help="run the sweep on a Dask distributed cluster (tcp://HOST:PORT)")
    sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a physical or numerical key in every run of every figure (repeatable; "
                    "recorded in claims.json); a key a figure sweeps or fixes itself is refused")
    sp.add_argument("--matrix", metavar="FILE.toml",
                    help="reproduce under each reading of FILE.toml (named sets of overrides; 'builtin': the "
                    "shipped readings) with one shared run cache; writes claims_matrix.csv/.md/.png")
    sp.add_argument("--out", required=True, help="output folder; an existing one is resumed from its cache")
    sp.add_argument("--continuation", action="store_true",
                    help="start each run from the steady state of its nearest finished neighbour (one numeric "
                    "key apart) instead of the initial shape; off by default (docs/continuation.md); local "
                    "processes only")
    sp.add_argument("--force", action="store_true", help="replace what cellwet wrote in a non-empty --out")
    verbosity_args(sp)
    sp.set_defaults(func=_cmd_reproduce)

    sp = sub.add_parser("branches", help="the 30/30 pN chamber's symmetric and lopsided steady states against h, "
                        "with their stability (pseudo-arclength continuation)")
    sp.add_argument("--reading", action="append", metavar="NAME",
                    help="a shipped reading (cellwet/paper/readings.toml; repeatable; default: unit and printed)")
    sp.add_argument("--preset", default="standard", help="numerics preset: " + ", ".join(PRESET_NAMES))
    sp.add_argument("--h-um", type=_chamber_h, action="append", metavar="H",
                    help="a chamber height in um, 2 to 20 (repeatable; default 4, 5, ..., 10)")
    sp.add_argument("--arclength", action="store_true",
                    help="follow the symmetric branch by pseudo-arclength continuation from the lowest height "
                    "instead of solving at each height")
    sp.add_argument("--ds", type=_positive, default=None,
                    help="with --arclength: the step (RMS change of phi plus the change of h in um; default 0.4)")
    sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a physical or numerical key of every reading (repeatable, each key once; e.g. "
                    "nx=256; both faces' adhesion: adhesion_pN=20 and adhesion_top_pN=20)")
    sp.add_argument("--locate-tol-um", type=float, default=0.05, metavar="TOL",
                    help="locate each change of the symmetric state's stability between two heights to TOL um "
                    "(regula falsi on the crossing mode's growth rate; 0: the brackets only; default 0.05)")
    sp.add_argument("--jobs", type=_positive_int, default=1, help="readings in parallel (processes)")
    out_arg(sp)
    verbosity_args(sp)
    sp.set_defaults(func=_cmd_branches)

    sp = sub.add_parser("validate", help="the simulator's validation study (Young's law, Fig. 2, convergence)")
    sp.add_argument("--study", action="append", choices=("young", "fig2", "convergence"),
                    help="the studies to run (repeatable; default: all three)")
    sp.add_argument("--jobs", type=_positive_int, default=2, help="runs in parallel (processes)")
    sp.add_argument("--quick", action="store_true", help="eps = 2 only, two grids, short runs")
    sp.add_argument("--eps", type=_eps_um, action="append",
                    help="Young study: interface width(s) in um, 0.5 to 4 (the grid is refined with it; repeatable; "
                    "default: 2, 1.5 and 1 um, --quick 2 um)")
    sp.add_argument("--young-adhesion", type=_young_adhesion, action="append",
                    help="Young study: A in pN, above 0 and below 40 (2 gamma) (repeatable; default: 10, 20 and 30 pN)")
    sp.add_argument("--finest-nx", type=_grid_nx, help="convergence: the finest grid (nx, points) to run, 16 to 1024 "
                    "(default: the whole ladder)")
    sp.add_argument("--convergence-nx", type=_even_grid_nx, action="append",
                    help="convergence: run only these nx (grid points, even, 16 to 1024; repeatable; default: the "
                    "whole ladder, --quick 64 and 128)")
    sp.add_argument("--max-time-s", type=_validate_time_s,
                    help="time limit of the crawling runs in s of model time, 2 to 10000 (default: 400 s, "
                    "--quick 100 s)")
    out_arg(sp)
    sp.set_defaults(func=_cmd_validate)

    sp = sub.add_parser("theory", help="analytical model (Eqs. 5-6, S9-S15) and its checks")
    tsub = sp.add_subparsers(dest="theory", required=True)
    tp = tsub.add_parser("point", help="Eq. 6: v = lambda beta / (4 nu H)")
    tp.add_argument("--height-um", type=float, required=True, help="the cell's height H (um)")
    tp.add_argument("--band-width-um", type=float, default=2.0, help="the protrusion band's width lambda (um)")
    tp.add_argument("--stress-pN-per-um", type=float, default=250.0,
                    help="the active stress at the front beta (pN/um)")
    tp.add_argument("--viscosity-pN-s-per-um", type=float, default=100.0, help="the viscosity nu (pN s/um)")
    tp = tsub.add_parser("two-rect", help="two-rectangle cell (S14, S15)")
    tp.add_argument("--h1-um", type=float, required=True, help="the first rectangle's height (um)")
    tp.add_argument("--h2-um", type=float, required=True, help="the second rectangle's height (um)")
    tp.add_argument("--length-um", type=float, default=10.0, help="each rectangle's length (um)")
    tp.add_argument("--beta", type=float, default=1.0, help="the assumed ratio of the two rectangles' integrated "
                    "stresses at their junction, (du1/dx)/(du2/dx) at x = 0 (S14, S15; dimensionless, > 0; 1 "
                    "when H1 = H2)")
    tp.add_argument("--band-width-um", type=float, default=1.0, help="the protrusion band's width (um)")
    tp.add_argument("--stress-pN-per-um", type=float, default=250.0, help="the active stress at the front (pN/um)")
    tp.add_argument("--viscosity-pN-s-per-um", type=float, default=100.0, help="the viscosity nu (pN s/um)")
    tp.add_argument("--friction-Pa-s-per-um", type=float, default=5.0,
                    help="the substrate friction xi_s (Pa s/um)")
    tp = tsub.add_parser("check", help="rectangle theory vs the 2D Stokes solver, H = 4-12 um")
    tp.add_argument("--dx-um", type=float, default=0.25,
                    help="the 2D solver's grid spacing (um; at most half the 1 um interface width)")
    out_arg(tp)
    tp = tsub.add_parser("predict", help="predict a simulation's speed from its H_eff and front stress")
    tp.add_argument("run", help="a cellwet simulate output folder")
    sp.set_defaults(func=_cmd_theory)

    sp = sub.add_parser("track", help="segment and track cells in a time-lapse stack")
    sp.add_argument("stack", help="TIFF/OME-TIFF stack or a folder of per-frame TIFFs")
    modality_and_pixel_args(sp)
    sp.add_argument("--frame-interval-s", type=_positive, default=None,
                    help="time between frames in s (default: the file's metadata; as --pixel-size-um)")
    sp.add_argument("--channel", type=_index, default=None,
                    help="channel (or colour sample) to read, from 0 (needed when the file has several; default: the "
                    "only one)")
    sp.add_argument("--series", type=_index, default=None,
                    help="series (position) of a multi-series file to read, from 0 (default: the only one)")
    sp.add_argument("--masks", metavar="LABELS", default=None,
                    help="track these objects instead of segmenting: a label TIFF (T x Y x X, 0 = "
                    "background, the stack's shape) or a folder of per-frame label TIFFs")
    sp.add_argument("--linker", choices=("trackpy", "laptrack"), default="trackpy",
                    help="trackpy (default) or laptrack (global LAP linker; the optional extra "
                    "cellwet[laptrack])")
    segmenter_arg(sp)
    sp.add_argument("--cell-diameter-um", type=_positive, default=10.0,
                    help="the cells' diameter in um: the segmentation's scale; the linking search range is 0.8 "
                    "of it per frame (at least 8 um), the encounter distance 1.2 of it (at least 12 um)")
    sp.add_argument("--lag-s", type=_positive, default=45.0,
                    help="time in s between the positions that give V_x (the paper's: 45 s)")
    _z_args(sp)
    out_arg(sp)
    verbosity_args(sp)
    sp.set_defaults(func=_cmd_track)

    sp = sub.add_parser("segment", help="segment the cells of an image or stack (labels.tif)")
    sp.add_argument("stack", help="TIFF/OME-TIFF image or stack, or a folder of per-frame TIFFs")
    modality_and_pixel_args(sp)
    sp.add_argument("--channel", type=_index, default=None, help="channel to read, from 0 (default: the only one)")
    sp.add_argument("--series", type=_index, default=None,
                    help="series of a multi-series file, from 0 (default: the only one)")
    segmenter_arg(sp)
    sp.add_argument("--cell-diameter-um", type=_positive, default=10.0,
                    help="the cells' diameter in um: the segmentation's scale")
    _z_args(sp)
    out_arg(sp)
    verbosity_args(sp)
    sp.set_defaults(func=_cmd_segment)

    sp = sub.add_parser("train-segmenter", help="train a pixel-classifier segmenter on annotated frames")
    sp.add_argument("--images", nargs="+", required=True, metavar="IMG",
                    help="2D images or T x Y x X stacks (TIFF, PNG)")
    sp.add_argument("--masks", nargs="+", required=True, metavar="MASK",
                    help="their instance masks, in the same order (0 = background, one id per cell; "
                    "lossless: TIFF or PNG, not JPEG)")
    sp.add_argument("--pixel-size-um", type=_positive, default=None,
                    help="pixel size in um (default: the images' file metadata; refused when absent, or when "
                    "given and the metadata disagree)")
    sp.add_argument("--samples", type=_train_samples, default=_TRAIN_SAMPLES, metavar="N",
                    help="the total number of training pixels, split evenly across the 3 classes "
                    "(background, interior, boundary) and across all frames (default "
                    f"{_TRAIN_SAMPLES:,}); the forest's fitting time grows with it, not with the frames")
    sp.add_argument("--jobs", type=_positive_int, default=1,
                    help="threads for the features and the forest (default 1; the model does not depend on it)")
    sp.add_argument("--seed", type=_index, default=0,
                    help="seed of the pixel sampling and the forest, an integer >= 0 (default 0)")
    sp.add_argument("--smooth-px", type=_non_negative, default=None,
                    help="smooth the class probabilities by a Gaussian of this many (working) pixels before "
                    "the watershed: fewer fragments on noisy images, but thin boundaries between small "
                    "touching cells may vanish (default 1.5, chosen by cross-validation; 0 turns it off)")
    out_arg(sp)
    verbosity_args(sp)
    sp.set_defaults(func=_cmd_train_segmenter)

    sp = sub.add_parser("contact", help="top/bottom contact areas from confocal images")
    sp.add_argument("top", help="the top confocal slice: a 2D image or a T x Y x X stack (TIFF/OME-TIFF)")
    sp.add_argument("bottom", help="the bottom confocal slice, of the top's size and time points")
    sp.add_argument("--pixel-size-um", type=_positive, default=None,
                    help="pixel size in um (default: the files' metadata)")
    sp.add_argument("--channel", type=_index, default=None, help="channel to read, from 0 (default: the only one)")
    sp.add_argument("--footprint-edge", choices=FOOTPRINT_EDGES, default=FOOTPRINT_EDGES[0],
                    help="fit (default: each footprint's edge at its membrane, by a fit of the edge's "
                    "intensity profile), ridge (at its membrane rim's ridge, a little inward) or threshold "
                    "(the paper's: where the intensity falls to 30%% of the cell's maximum)")
    out_arg(sp)
    sp.set_defaults(func=_cmd_contact)

    sp = sub.add_parser("analyze", help="analyse a whole experiment from its manifest",
                        epilog=_ANALYZE_EPILOG)
    sp.add_argument("manifest", help="the manifest CSV: one row per image file (path, kind, day, "
                    "chamber_height_um, bottom_coating, ...; optional columns include masks, segmenter, and z "
                    "or z_project, a tracked row's plane of a T x Z stack as track's --z / --z-project; "
                    "docs/outputs.md, 'The manifest')")
    sp.add_argument("--config", metavar="FILE.toml", help="the analysis settings per kind (modality, "
                    "segmenter, cell diameter, linking, filters, lag): the keys below (default: the paper's "
                    "protocol)")
    sp.add_argument("--linker", choices=("trackpy", "laptrack"), default=None,
                    help="replace every kind's linker (default: the config's, else trackpy)")
    sp.add_argument("--jobs", type=_positive_int, default=1,
                    help="local processes for the per-file work (stacks and confocal pairs)")
    sp.add_argument("--scheduler", help="run the per-stack work on a Dask distributed cluster (tcp://HOST:PORT)")
    out_arg(sp)
    verbosity_args(sp)
    sp.set_defaults(func=_cmd_analyze)

    sp = sub.add_parser("synth", help="render a synthetic experiment with ground truth")
    sp.add_argument("--seed", type=int, default=0, help="the seed of the rendering (the bundle's: 2019)")
    sp.add_argument("--small", action="store_true", help="the small bundled-size experiment")
    sp.add_argument("--cache", help="run the model stage (or read it from this sweep cache) instead of "
                    "rendering from the committed model table")
    sp.add_argument("--preset", help="the model stage's preset (with --cache; default standard)")
    sp.add_argument("--jobs", type=_positive_int, help="model-stage processes (with --cache; default 1)")
    sp.add_argument("--from-run", metavar="RUN_DIR", help="render one `cellwet simulate` output folder")
    out_arg(sp)
    sp.set_defaults(func=_cmd_synth)

    sp = sub.add_parser("compare", help="model-vs-experiment plots")
    sp.add_argument("--experiment", required=True, help="an analysed experiment folder")
    sp.add_argument("--model", required=True, help="a model predictions folder or CSV")
    out_arg(sp)
    sp.set_defaults(func=_cmd_compare)

    sp = sub.add_parser("fit", help="fit the chamber model's free parameters to an analysed experiment")
    sp.add_argument("analysis_dir", metavar="ANALYSIS_DIR", help="a `cellwet analyze` output folder")
    sp.add_argument("--config", required=True, metavar="FIT.toml",
                    help="free parameters (bounds, priors), fixed ones, preset, observables: docs/fit.md")
    sp.add_argument("--cache", metavar="DIR", help="the chamber runs' sweep cache (default OUT/runs)")
    sp.add_argument("--jobs", type=_positive_int, default=1, help="runs in parallel (processes)")
    sp.add_argument("--scheduler", help="run the chamber runs on a Dask distributed cluster (tcp://HOST:PORT)")
    out_arg(sp)
    verbosity_args(sp)
    sp.set_defaults(func=_cmd_fit)

    sp = sub.add_parser("demo", help="the whole chain on the bundled synthetic experiment")
    out_arg(sp)
    sp.set_defaults(func=_cmd_demo)

    sp = sub.add_parser("bench", help="benchmarks: the simulator (sim) or the analysis")
    sp.add_argument("--suite", choices=("sim", "placement", "rows", "extremes", "continuation", "analysis",
                                         "profile", "speed", "map", "matrix", "train", "fit", "stokes"),
                    default="sim", help="sim: speed for accuracy; profile: where a step's time goes; "
                    "fit: the demo-sized cellwet fit cold and warm against its 5 min / 30 s targets; "
                    "speed: the speed targets with their verdicts, the paper preset timed beside; "
                    "map: Fig. 4a's 8 x 8 map on --jobs processes against its 15 min target; "
                    "matrix: every figure under the five readings of the readings issue on --jobs processes "
                    "against its 20 min target; "
                    "placement: steady values as the substrate face moves between grid rows; "
                    "rows: steady values against a reference on rows refined at the faces; "
                    "extremes: stability at extreme parameters; "
                    "continuation: sweep points started from a neighbour's steady state; "
                    "stokes: the Stokes stopping rule's error on the swept orbit at six figure points; "
                    "analysis: segmentation and linking throughput; train: train-segmenter on two 41-frame "
                    "synthetic DIC stacks against a 2 min target, its held-out F1 beside the classical one")
    sp.add_argument("--jobs", type=_positive_int, help="placement, rows, map, matrix, fit, stokes: processes; train: "
                    "train-segmenter --jobs (default 2)")
    sp.add_argument("--scene", choices=("single", "chamber"), default="single",
                    help="placement: one substrate (A = 20 pN) or a 6 um chamber (30/30 pN)")
    sp.add_argument("--presets", help="placement, rows: comma-separated presets or steady-state "
                    "variants (cellwet/bench/variants.toml, e.g. rows8-ny192); the last is "
                    "the reference (rows: default the whole study)")
    sp.add_argument("--quick", action="store_true", help="a shorter version of the suite")
    sp.add_argument("--window-s", type=_bench_window_s,
                    help="sim: simulated window per case, 2 to 3600 s (default 30, quick 10)")
    sp.add_argument("--large", action="store_true", help="analysis: also a 121 x 2048^2 (1 GB) stack")
    out_arg(sp)
    sp.set_defaults(func=_cmd_bench)
    return p


def _one_line_warnings() -> None:
    """Warnings as one line each (``cellwet: warning: ...``), never a source-code excerpt."""
    import warnings

    def fmt(message, category, filename, lineno, line=None):
        text = " ".join(str(message).split())
        return f"cellwet: warning: {text} ({category.__name__})\n"

    warnings.formatwarning = fmt


def _terminate_cleanly() -> None:
    """SIGTERM (a scheduler's kill, a closed session) unwinds like an interrupt, so staged output
    folders are removed and output-folder claims released."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return

    def handler(signum, frame):
        raise SystemExit(128 + signum)

    try:
        signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):
        pass


def _log_internal_error(command: str, argv) -> str:
    """Save the traceback of an unexpected exception to a log file; return its path."""
    import tempfile
    import time
    import traceback

    folder = os.environ.get("CELLWET_LOG_DIR") or tempfile.gettempdir()
    text = (f"cellwet {__version__} {command}: internal error at "
            f"{time.strftime('%Y-%m-%d %H:%M:%S')}\nargv: {list(argv) if argv is not None else sys.argv}\n\n"
            + traceback.format_exc())
    try:
        os.makedirs(folder, exist_ok=True)
        fd, path = tempfile.mkstemp(prefix=f"cellwet-{command}-error-", suffix=".log", dir=folder)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        return path
    except OSError:
        return "(no log: cannot write one)"


# the arguments that name a command's input files or folders
_INPUT_ARGS = ("stack", "masks", "top", "bottom", "manifest", "experiment", "model", "run_dir", "summary",
               "config", "images", "segmenter", "cellpose_model", "analysis_dir")


def _check_out_against_inputs(args) -> None:
    """Refuse an ``--out`` that would replace what the command reads or where the user stands: a
    folder that is, or holds, one of its inputs, the current folder or one above it, or a symbolic
    link (the folder it points to is what would be written)."""
    out = getattr(args, "out", None)
    if not out:
        return
    p = Path(out)
    if p.is_symlink():
        raise CellwetError(f"--out {out}: a symbolic link; give the folder it points to "
                           f"({os.path.realpath(out)})")
    target = p.resolve()
    here = Path.cwd().resolve()
    if target == here or target in here.parents:
        raise CellwetError(f"--out {out}: the current folder or one above it; choose a new folder for the outputs")
    for name in _INPUT_ARGS:
        value = getattr(args, name, None)
        for v in (value if isinstance(value, (list, tuple)) else [value]):
            if not v or not isinstance(v, (str, os.PathLike)) or not Path(v).exists():
                continue
            src = Path(v).resolve()
            if src == target or target in src.parents:
                raise CellwetError(f"--out {out}: holds the input {v}; writing the outputs there would "
                                   "replace it: choose another --out")


def _refuse_repeated_options(parser: argparse.ArgumentParser, argv: list[str]) -> None:
    """Refuse a single-valued option given twice (``--preset standard --preset draft``): argparse
    keeps the last silently, so a script that meant the first runs with the other. Repeatable
    options (``--set``, ``--h-um``, ...) append and are not counted."""
    p = parser
    counts: dict[str, int] = {}

    def singles(q):  # its options that take one value (append, count and flags are not counted)
        return {o: a for a in q._actions if type(a) is argparse._StoreAction for o in a.option_strings}

    def subcommands(q):
        return next((a.choices for a in q._actions if isinstance(a, argparse._SubParsersAction)), {})

    options, subs = singles(p), subcommands(p)
    for tok in argv:
        if tok == "--":
            break
        if tok in subs:
            p = subs[tok]
            options.update(singles(p))
            subs = subcommands(p)
            continue
        if not tok.startswith("-") or tok in ("-", "--"):
            continue
        name = tok.split("=", 1)[0]
        hits = [o for o in options if o == name] or [o for o in options if name.startswith("--") and o.startswith(name)]
        if len(hits) == 1:
            dest = options[hits[0]].dest
            counts[dest] = counts.get(dest, 0) + 1
            if counts[dest] > 1:
                raise CellwetError(f"{options[hits[0]].option_strings[-1]}: given twice; give it once")


def main(argv: list[str] | None = None) -> int:
    """Run one command. Bad input: one line naming the file or parameter, exit 2. An unexpected
    exception (a bug): one line ``internal error ..., details in FILE`` with the traceback saved to
    FILE (in ``$CELLWET_LOG_DIR`` or the temporary folder), exit 1. Never a traceback."""
    import matplotlib

    matplotlib.use("Agg")  # the CLI only writes files; the library never picks a backend
    _one_line_warnings()
    _terminate_cleanly()
    command = "cellwet"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        _refuse_repeated_options(parser, sys.argv[1:] if argv is None else argv)
        from cellwet.analysis.provenance import set_command_line
        from cellwet.progress import configure_logging

        set_command_line(sys.argv[1:] if argv is None else argv)

        configure_logging(-1 if args.log_quiet else min(args.log_verbose, 2))
        _check_out_against_inputs(args)
        return int(args.func(args) or 0)
    except CellwetError as exc:
        _say(f"cellwet {command}: error: {_first_line(exc)}")
        return 2
    except KeyboardInterrupt:
        _say(f"cellwet {command}: interrupted")
        return 130
    except SystemExit:
        raise
    except MemoryError:
        log = _log_internal_error(command, argv)
        _say(f"cellwet {command}: error: out of memory; details in {log}")
        return 2
    except (OSError, UnicodeDecodeError) as exc:
        # file-system problems (permissions, a full disk): still one line, still non-zero
        name = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        _say(f"cellwet {command}: error:{name} {type(exc).__name__}: "
             f"{getattr(exc, 'strerror', None) or _first_line(exc)}")
        return 2
    except Exception as exc:  # the last line of defence
        log = _log_internal_error(command, argv)
        _say(f"cellwet {command}: internal error ({type(exc).__name__}: {_first_line(exc)[:200]}), "
             f"details in {log}")
        return 1


def _say(text: str) -> None:
    """Print one line to stderr, whatever the terminal's encoding (file names may not be UTF-8)."""
    try:
        print(text, file=sys.stderr)
    except UnicodeEncodeError:
        sys.stderr.flush()
        sys.stderr.buffer.write((text + "\n").encode("utf-8", "backslashreplace"))
        sys.stderr.flush()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return " ".join(text.split("\n")[0].split()) if text else type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
