# SPDX-License-Identifier: BSD-3-Clause
"""``body-tracker``: the offline commands.

    body-tracker synth OUT [--frames N] [--seed S] [--light-step FRAME:GAIN]
                       [--light-ramp START:END:GAIN] [--colour-drift AMOUNT]
                       [--occluder CAMERA] [--same-colour legs,arms]
                       [--stature METRES] [--build slim|heavy] [--elliptical-torso] [--room 1|2]
    body-tracker track --mobo ROOT --subject S --walk W --cameras A,B,C --calib CAL.yaml
                       --init JOINTS.csv --out RESULT.csv [--model M] [--particles N]
                       [--measurements edge,ridge,background,template] [--frames N] [--seed S]
                       [--passes N]
                       [tracker settings: python -m body_tracker.settings --markdown]
    body-tracker eval RESULT.csv TRUTH.csv [--json]
    body-tracker background --mobo ROOT --subject S --walk W --cameras A,B --calib CAL.yaml
                            --joints JOINTS.csv [--out ROOT] [--count N] [--overwrite]
    body-tracker import --videos A.mp4,B.mp4,... --calib Calib.toml --out OUT [--trc T.trc]
                        [--subject S] [--walk W] [--offset CAM:DX,DY] [--sync CAM:N,...|off]
                        [--frames N] [--scale F] [--overwrite]
    body-tracker bench [--threads 1,2] [--frames 4] [--quick] [--json]
    body-tracker urdf [--model M] [--init JOINTS.csv] [--out FILE]

Bad input ends with one line on stderr naming the file or option, and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
from typing import NoReturn

from .background import RADIUS_SCALE
from .body import MODEL_NAMES
from .errors import InputError
from .settings import RUNS, TRACKER_SETTINGS, Setting, default
from .smoothing import BACKWARD, SMOOTH
from .tracker import TrackerConfig, config_from

PROG = "body-tracker"


def _csv_list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {v}")
    return v


def _one_line_errors(parser: argparse.ArgumentParser) -> None:
    """Make ``parser`` end a parse error with one line (no usage) and exit status 2."""

    def error(message: str) -> NoReturn:
        parser.exit(2, f"{parser.prog}: error: {message}\n")

    parser.error = error  # type: ignore[method-assign]


def _on_off(text: str) -> bool:
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, not {text!r}")
    return text == "on"


def _option_help(s: Setting) -> str:
    d = default(s.name)
    if s.kind is bool:
        shown = ("on" if d else "off") if s.bool_style == "onoff" else None
    elif s.kind is list:
        shown = ",".join(map(str, d)) or None
    else:
        shown = str(d)
    allowed = f"; {s.range_text()}" if s.has_range else ""
    if s.kind is bool and s.bool_style == "negated":
        return f"turn {s.name} off ({s.description})".replace("%", "%%")
    return (
        s.description.replace("%", "%%")
        + allowed
        + (f" (default {shown})" if shown is not None else "")
    )


def add_tracker_options(p: argparse.ArgumentParser) -> None:
    """One option per tracker setting (body_tracker.settings), each also a node parameter.

    Options not given are left out of the namespace, so that the defaults come from the
    schema alone (:func:`tracker_config`).
    """
    g = p.add_argument_group("tracker settings (each also a tracker node parameter)")
    for s in TRACKER_SETTINGS:
        assert s.flag is not None  # every tracker setting has one (test_settings)
        flags = [s.flag, *s.cli_aliases]
        help_ = _option_help(s)
        if s.kind is bool and s.bool_style == "flag":
            g.add_argument(
                *flags, dest=s.name, default=argparse.SUPPRESS, help=help_, action="store_true"
            )
        elif s.kind is bool and s.bool_style == "negated":
            g.add_argument(
                *flags, dest=s.name, default=argparse.SUPPRESS, help=help_, action="store_false"
            )
        elif s.kind is bool:
            g.add_argument(
                *flags,
                dest=s.name,
                default=argparse.SUPPRESS,
                help=help_,
                type=_on_off,
                metavar="on|off",
            )
        else:
            metavar = "|".join(s.choices) if s.choices and s.kind is not list else None
            g.add_argument(
                *flags,
                dest=s.name,
                default=argparse.SUPPRESS,
                help=help_,
                type=s.parse,
                metavar=metavar,
            )


def tracker_config(args) -> TrackerConfig:
    """The TrackerConfig of the options given (the schema's defaults for the rest)."""
    return config_from(
        {s.name: getattr(args, s.name) for s in TRACKER_SETTINGS if hasattr(args, s.name)}
    )


def synth_stress(args):
    """The stress options of ``synth`` as a :class:`body_tracker.synth.Stress`.

    InputError names a bad one.
    """
    from .synth import parse_stress

    return parse_stress(
        light_step=args.light_step,
        light_ramp=args.light_ramp,
        colour_drift=args.colour_drift,
        occluder=args.occluder,
        same_colour=args.same_colour,
        stature=args.stature,
        build=args.build,
        elliptical_torso=args.elliptical_torso,
        room=args.room,
    )


def _cmd_synth(args) -> int:
    from .mobo import remove_sequence, sequence_files
    from .paths import check_output_dir
    from .synth import synthesize

    stress = synth_stress(args)  # a bad option is refused before anything is removed
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        # a shorter sequence written over a longer one would leave a mixture that track accepts
        if not args.overwrite:
            raise InputError(
                f"{out}: directory is not empty (pass --overwrite to replace a sequence "
                "written there before)"
            )
        _, others = sequence_files(out)
        if others:
            raise InputError(
                f"{out}: holds files that are not a synthetic sequence's ({', '.join(others[:3])}"
                f"{', ...' if len(others) > 3 else ''}); not replacing it"
            )
        check_output_dir(out, "OUT", create=False)
        remove_sequence(out)
    else:
        check_output_dir(out, "OUT")
    r = synthesize(
        args.out,
        frames=args.frames,
        seed=args.seed,
        subject=args.subject,
        walk=args.walk,
        stress=stress,
    )
    print(
        f"wrote {r.frames} frames x {len(r.cameras)} cameras to {r.root}"
        + (f" (stress: {stress.describe()})" if stress.describe() else "")
    )
    print(f"  calibration: {r.calibration_path}\n  ground truth: {r.truth_path}")
    print(
        f"  track it: {PROG} track --mobo {r.root} --subject {r.subject} --walk {r.walk} "
        f"--cameras {','.join(r.cameras)} --calib {r.calibration_path} --init {r.truth_path} "
        f"--out result.csv"
    )
    return 0


def _cmd_track(args) -> int:
    from .offline import TrackJob, track

    job = TrackJob(
        mobo=Path(args.mobo),
        subject=args.subject,
        walk=args.walk,
        cameras=args.cameras,
        calib=Path(args.calib),
        init=Path(args.init),
        out=Path(args.out),
        config=tracker_config(args),
        frames=args.frames,
        start=args.start,
        overlays=Path(args.overlays) if args.overlays else None,
        overlay_every=args.overlay_every,
        plots=Path(args.plots) if args.plots else None,
        truth=Path(args.truth) if args.truth else None,
        diagnostics=Path(args.diagnostics) if args.diagnostics else None,
        progress=not args.quiet,
        passes=args.passes,
        background_estimate=args.background_estimate,
        smooth=args.smooth,
        backward=args.backward == "on",
        runs=args.runs,
    )
    s = track(job)
    notes = ", ".join(f"{c}: {src}" for c, src in s.backgrounds.items())
    print(
        f"tracked {s.frames} frames in {s.seconds:.1f} s ({s.fps:.2f} frames/s), "
        f"mean ESS {s.mean_ess:.1f}"
        + (f", {s.passes} passes" if s.passes > 1 else "")
        + (", forward and backward" if s.backward else "")
        + (f", {s.runs} runs averaged" if s.runs > 1 else "")
        + (f"; backgrounds {notes}" if notes else "")
        + f"; wrote {args.out}"
    )
    if s.check:
        print(s.check)
    return 0


def _cmd_eval(args) -> int:
    from .evaluation import evaluate, format_report
    from .joints import read_joints

    ev = evaluate(
        read_joints(args.result),
        read_joints(args.truth),
        names=(f"the result {args.result}", f"the ground truth {args.truth}"),
    )
    if args.json:
        print(json.dumps(ev.to_dict(), indent=2))
    else:
        print(format_report(ev))
    return 0


def _cmd_bench(args) -> int:
    from .bench import run_bench, run_capture_bench

    if args.capture is not None and args.live:
        return _live_bench(args)
    if args.capture is not None:
        run_capture_bench(
            args.capture,
            frames=args.frames or 20,
            seed=args.seed,
            model=args.model,
            threads=args.threads[0],
            defaults=args.defaults,
            as_json=args.json,
        )
        return 0
    run_bench(
        frames=args.frames or 4, threads=tuple(args.threads), as_json=args.json, quick=args.quick
    )
    return 0


def _live_bench(args) -> int:
    import tempfile

    import yaml

    from .pipeline import run_live

    params = {"model": args.model, "seed": args.seed}
    for item in args.param or ():
        name, sep, value = item.partition("=")
        if not sep:
            raise InputError(f"--param {item!r}: expected NAME=VALUE (a tracker parameter)")
        params[name] = yaml.safe_load(value)
    with tempfile.TemporaryDirectory(prefix="body-tracker-live-") as tmp:
        r = run_live(args.capture, args.keep or tmp, args.live, args.fps, params)
        lines = [
            f"live through the three nodes: {r.seconds:.1f} s of playback at {args.fps:g} "
            f"sets/s, model {args.model}, seed {args.seed}",
            f"  {r.fps:.2f} sets/s processed ({r.sets_processed} of {r.sets_published}; "
            f"{r.sets_skipped} skipped, newest kept), {r.cpu_ms_per_set:.0f} CPU ms per "
            f"processed set, peak RSS {r.peak_rss_mb:.0f} MB",
            f"  start-up {r.start_up_s:.1f} s (nodes started to graph connected), first "
            f"estimate {r.first_estimate_s:.1f} s after the first set",
            f"  published estimates against the reference: {r.mean_mm:.1f} mm mean, worst "
            f"{r.worst_mm:.1f} mm",
        ]
        if args.json:
            print(json.dumps({**r.__dict__, "fps": r.fps, "log": str(r.log)}, indent=2))
        else:
            print("\n".join(lines))
    return 0


def _cmd_experiments(args) -> int:
    from .experiments import ThesisJob, run_thesis

    s = run_thesis(
        ThesisJob(
            out=Path(args.out),
            sequence=Path(args.sequence) if args.sequence else None,
            quick=args.quick,
            seeds=tuple(args.seeds) if args.seeds is not None else None,
            frames=args.frames,
            particles=args.particles,
            model=args.model,
            sections=tuple(args.sections),
            subject=args.subject,
            walk=args.walk,
            progress=not args.quiet,
        )
    )
    print(
        f"ran {s.runs} runs in {s.seconds / 60:.1f} min (CPU {s.cpu_seconds / 60:.1f} min); "
        f"wrote {s.report} and its tables and pictures in {s.out}"
    )
    return 0


def _cmd_demo(args) -> int:
    from .pipeline import run_pipeline

    r = run_pipeline(
        Path(args.out),
        frames=args.frames,
        seed=args.seed,
        particles=args.particles,
        model=args.model,
        layers=args.layers,
        rate=args.rate,
        quiet=args.quiet,
    )
    print(
        f"tracked {r.frames} frames through the replay, synchronizer and tracker nodes: "
        f"{r.fps:.2f} frames/s ({r.seconds:.1f} s)"
    )
    print(
        f"accuracy: mean {r.mean_mm:.1f} mm, worst frame {r.max_frame_mm:.1f} mm "
        "(HumanEva, vs ground truth)"
    )
    print(f"  joints: {r.result_csv}\n  overlays: {r.overlays}/\n  node logs: {r.logs}/")
    return 0


def _cmd_urdf(args) -> int:
    from .body import build_model
    from .urdf import model_urdf

    if args.init:
        from .fitting import fit_body
        from .joints import check_pose, read_joints

        track = read_joints(args.init)
        try:
            row = track.row(args.frame)
        except KeyError:
            raise InputError(f"--frame {args.frame}: {args.init} has no row for it") from None
        where = f"{args.init} frame {args.frame}"
        try:
            model, _ = fit_body(
                args.model,
                check_pose(row, where),
                torso=not args.legs_only,
                where=where,
                spine=args.spine,
            )
        except ValueError as e:
            raise InputError(f"{where}: cannot fit the body model to it ({e})") from None
    else:
        model = build_model(args.model, torso=not args.legs_only, spine=args.spine)
    text = model_urdf(model, name=args.name)
    if args.out:
        from .paths import check_output_file

        check_output_file(args.out, "--out", {"--init": args.init})
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
        print(f"wrote the URDF of model {model.name} ({len(model.limbs)} limbs) to {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def _cmd_mobo2bag(args) -> int:
    from .bag import write_mobo_bag
    from .calibration import load_calibration
    from .mobo import MoboSequence

    seq = MoboSequence(args.mobo, args.subject, args.walk, args.cameras)
    s = write_mobo_bag(
        seq,
        load_calibration(args.calib),
        args.out,
        fps=args.fps,
        storage=args.storage,
        topic_prefix=args.prefix,
        overwrite=args.overwrite,
    )
    print(
        f"wrote {s.frames} frames x {len(args.cameras)} cameras ({len(s.topics)} topics, "
        f"{s.duration_ns / 1e9:.2f} s) to {s.path} [{s.storage}]"
    )
    return 0


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text}")
    return v


def _non_negative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, not {text}")
    return v


def _cmd_import(args) -> int:
    from .importer import ImportJob, import_footage, parse_offset, parse_sync

    offsets = dict(parse_offset(o) for o in args.offset)
    sync, find_sync = parse_sync(args.sync)
    s = import_footage(
        ImportJob(
            videos=args.videos,
            calib=Path(args.calib),
            out=Path(args.out),
            trc=Path(args.trc) if args.trc else None,
            subject=args.subject,
            walk=args.walk,
            offsets=offsets,
            sync=sync,
            find_sync=find_sync,
            frames=args.frames,
            scale=args.scale,
            overwrite=args.overwrite,
        )
    )
    w, h = s.size[0]
    print(
        f"imported {s.frames} frames x {len(s.cameras)} cameras ({', '.join(s.cameras)}; "
        f"{w}x{h}, {s.fps:g} fps) to {s.root}"
    )
    print(
        f"  calibration: {s.calibration_path}"
        + (f"\n  joints: {s.joints_path}" if s.joints_path else "")
    )
    init = s.joints_path or "JOINTS.csv"
    print(
        f"  track it: {PROG} track --mobo {s.root} --subject {s.subject} --walk {s.walk} "
        f"--cameras {','.join(s.cameras)} --calib {s.calibration_path} --init {init} "
        "--out result.csv"
    )
    print(
        f"  replay it: --ros-args --params-file {s.calibration_path} -p mobo_root:={s.root} "
        f"-p subject:={s.subject} -p walk:={s.walk} -p fps:={float(s.fps)}"
    )
    return 0


def _cmd_background(args) -> int:
    from .background import GHOST_WARNING, write_backgrounds

    results = write_backgrounds(
        args.mobo,
        args.subject,
        args.walk,
        args.cameras,
        args.calib,
        args.joints,
        out=args.out,
        count=args.count,
        model_name=args.model,
        radius_scale=args.radius_scale,
        threshold=args.threshold,
        overwrite=args.overwrite,
    )
    for r in results:
        print(
            f"{r.camera}: ghost {r.ghost:.2f} (plain median {r.plain_ghost:.2f}), "
            f"{100 * r.unseen:.1f}% never seen (inpainted); wrote {r.path}"
        )
        if r.ghost > GHOST_WARNING:
            print(
                f"{PROG}: warning: camera {r.camera}: "
                f"the background still explains {100 * r.ghost:.0f}% "
                f"of the person (a ghost, or clothes the colour of the scene)",
                file=sys.stderr,
            )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Multi-camera 3D body tracking (Sigelman 2003)."
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("synth", help="render a synthetic MoBo sequence with ground truth")
    s.add_argument("out")
    s.add_argument("--frames", type=_positive_int, default=60)
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--subject", default="04002")
    s.add_argument("--walk", default="slowWalk")
    s.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a sequence written into OUT before (only its files are removed)",
    )
    # the stress suite (body_tracker/synth/stress.py): the command parses the values, so a bad
    # one ends with the usual single line, and so does a missing one (_one_line_errors)
    g = s.add_argument_group("stress options (combinable; the default sequence has none)")
    g.add_argument(
        "--light-step",
        metavar="FRAME:GAIN",
        help="from FRAME on the whole image is GAIN times as bright (not the backgrounds)",
    )
    g.add_argument(
        "--light-ramp",
        metavar="START:END:GAIN",
        help="the image gain goes linearly from 1 at frame START to GAIN at frame END",
    )
    g.add_argument(
        "--colour-drift",
        metavar="AMOUNT",
        help="white balance drifts over the sequence: red gain to 1+AMOUNT, blue to 1-AMOUNT",
    )
    g.add_argument(
        "--occluder",
        metavar="CAMERA",
        help="a pole between CAMERA and the walk, in its frames but not its background images",
    )
    g.add_argument(
        "--same-colour",
        metavar="legs,arms",
        help="one plain fabric over thigh and calf / long sleeves over upper arm and forearm",
    )
    g.add_argument(
        "--stature", metavar="METRES", help="the person's stature (default drawn in 1.55-1.95)"
    )
    g.add_argument("--build", metavar="slim|heavy", help="girths well outside the drawn range")
    g.add_argument(
        "--elliptical-torso", action="store_true", help="trunk depth half its width (default 0.7)"
    )
    g.add_argument(
        "--room", metavar="1|2", help="2: other wall and floor textures, colours and lighting"
    )
    _one_line_errors(s)
    s.set_defaults(func=_cmd_synth)

    t = sub.add_parser("track", help="track a MoBo sequence, write the joints CSV")
    t.add_argument("--mobo", required=True, help="MoBo root directory")
    t.add_argument("--subject", required=True)
    t.add_argument("--walk", required=True)
    t.add_argument("--cameras", required=True, type=_csv_list)
    t.add_argument("--calib", required=True, help="calibration parameter file (YAML)")
    t.add_argument(
        "--init",
        required=True,
        help=(
            "joints CSV holding the initial pose, or 'auto': found from the foreground "
            "(needs backgrounds)"
        ),
    )
    t.add_argument("--out", required=True, help="result joints CSV")
    t.add_argument("--frames", type=_positive_int, default=None, help="track at most N frames")
    t.add_argument("--start", type=int, default=0, help="first frame to track")
    t.add_argument("--overlays", default=None, help="directory for overlay PNGs")
    t.add_argument("--overlay-every", type=_positive_int, default=1)
    t.add_argument(
        "--plots",
        default=None,
        help=(
            "directory for eccentricity plots, errors.png (per-joint error over time) "
            "and views.gif"
        ),
    )
    t.add_argument(
        "--truth",
        default=None,
        help="reference joints CSV for errors.png (default: --init when it holds later frames)",
    )
    t.add_argument(
        "--diagnostics",
        default=None,
        help="JSON-lines file of per-frame diagnostics (with a reference: the likelihood check)",
    )
    t.add_argument(
        "--passes",
        type=_positive_int,
        default=1,
        help=(
            "tracking passes; each after the first starts again on the temporal medians "
            "masked at the previous pass's estimates (docs/experiments/auto-start.md, "
            "*More passes*)"
        ),
    )
    t.add_argument(
        "--smooth",
        type=_non_negative_float,
        default=SMOOTH,
        metavar="FRAMES",
        help=(
            "the written joints averaged over time, both ways, by a Gaussian of this many "
            f"frames (0: each frame's estimate as it is; default {SMOOTH:g})"
        ),
    )
    t.add_argument(
        "--backward",
        choices=("on", "off"),
        default="on" if BACKWARD else "off",
        help=(
            "on: the frames tracked again from the last back to the first (starting from "
            "the forward estimate of the last), and each joint written as the two passes' "
            "mean weighted by their particles' spread (about twice the time); off: the "
            f"forward pass alone, as the node tracks (default {'on' if BACKWARD else 'off'})"
        ),
    )
    t.add_argument(
        "--runs",
        type=int,
        default=0,
        metavar="N",
        help=(
            "independent runs of the whole job, each with a seed of its own, their joints "
            "averaged frame by frame (N times the time); 0: by model ("
            + ", ".join(f"the {m} model {n}" for m, n in RUNS.items())
            + ", the others 1)"
        ),
    )
    t.add_argument(
        "--background-estimate",
        choices=("auto", "median", "stable"),  # offline.ESTIMATES
        default="auto",
        help=(
            "a camera without a bgImage: the temporal median of its frames, or the value "
            "each pixel shows most often while it keeps still (stable); auto: stable with "
            "--init auto, else median"
        ),
    )
    t.add_argument("--quiet", action="store_true")
    add_tracker_options(t)
    _one_line_errors(t)
    t.set_defaults(func=_cmd_track)

    e = sub.add_parser("eval", help="HumanEva error of a result against a ground truth")
    e.add_argument("result")
    e.add_argument("truth")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=_cmd_eval)

    bg = sub.add_parser(
        "background", help="background images of a sequence with the person masked out"
    )
    bg.add_argument("--mobo", required=True, help="MoBo root directory")
    bg.add_argument("--subject", required=True)
    bg.add_argument("--walk", required=True)
    bg.add_argument("--cameras", required=True, type=_csv_list)
    bg.add_argument("--calib", required=True, help="calibration parameter file (YAML)")
    bg.add_argument(
        "--joints",
        required=True,
        help="joints CSV of the person: the initial pose (held) or estimates of later frames",
    )
    bg.add_argument(
        "--out", default=None, help="MoBo root to write bgImage/ into (default: --mobo)"
    )
    bg.add_argument(
        "--count", type=_positive_int, default=25, help="frames the median is taken over"
    )
    bg.add_argument(
        "--model", default="full", choices=["full", "walking"], help="body model of the mask"
    )
    bg.add_argument(
        "--radius-scale",
        type=_positive_float,
        default=RADIUS_SCALE,
        help="mask limbs this much wider",
    )
    bg.add_argument(
        "--threshold",
        type=float,
        default=default("background_threshold"),
        help="foreground threshold of the ghost estimate (intensities in [0, 1])",
    )
    bg.add_argument(
        "--overwrite", action="store_true", help="replace background images already there"
    )
    bg.set_defaults(func=_cmd_background)

    im = sub.add_parser(
        "import", help="videos + a Pose2Sim calibration (+ .trc keypoints) as a MoBo sequence"
    )
    im.add_argument(
        "--videos", required=True, type=_csv_list, help="one video per camera, comma-separated"
    )
    im.add_argument("--calib", required=True, help="Pose2Sim/OpenCV calibration (.toml)")
    im.add_argument(
        "--out", required=True, help="directory for the sequence, calibration.yaml, joints.csv"
    )
    im.add_argument(
        "--trc", default=None, help="Pose2Sim 3D keypoints (.trc) to write as joints.csv"
    )
    im.add_argument("--subject", default="00001", help="MoBo subject id (five digits)")
    im.add_argument("--walk", default="trial", help="MoBo walk name")
    im.add_argument(
        "--offset",
        action="append",
        default=[],
        metavar="CAM:DX,DY",
        help="video pixel (0,0) is calibration pixel (DX,DY) for camera CAM (default 0,0)",
    )
    im.add_argument(
        "--sync",
        action="append",
        default=[],
        metavar="CAM:N|off|auto",
        help="camera CAM's video frame N is sequence frame 0 (comma-separated or repeated; "
        "cameras not named: 0); off: every camera from frame 0; auto (the default): with "
        "--trc the starts are found from the keypoints, without it every camera starts at 0",
    )
    im.add_argument("--frames", type=_positive_int, default=None, help="import at most N frames")
    im.add_argument(
        "--scale",
        type=_positive_float,
        default=1.0,
        help="resize frames by this factor, intrinsics to match (e.g. 0.5)",
    )
    im.add_argument(
        "--overwrite",
        action="store_true",
        help="replace frames imported before, and an OUT's calibration.yaml and joints.csv",
    )
    im.set_defaults(func=_cmd_import)

    d = sub.add_parser(
        "demo", help="the main job: a synthetic sequence through the three ROS nodes"
    )
    d.add_argument(
        "--out", default="demo-output", help="directory for the sequence, results and logs"
    )
    d.add_argument("--frames", type=_positive_int, default=60)
    d.add_argument("--seed", type=int, default=1)
    d.add_argument("--particles", type=_positive_int, default=1000)
    d.add_argument("--model", default="lower_body", choices=["walking", "lower_body", "full"])
    d.add_argument("--layers", type=_positive_int, default=3, help="annealing layers per frame")
    d.add_argument("--rate", type=float, default=1.0, help="replay rate")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_cmd_demo)

    mb = sub.add_parser(
        "mobo2bag", help="write a MoBo sequence as a rosbag2 bag (Image + CameraInfo)"
    )
    mb.add_argument("--mobo", required=True)
    mb.add_argument("--subject", required=True)
    mb.add_argument("--walk", required=True)
    mb.add_argument("--cameras", required=True, type=_csv_list)
    mb.add_argument("--calib", required=True)
    mb.add_argument("--out", required=True, help="bag directory to create")
    mb.add_argument("--fps", type=float, default=30.0)
    mb.add_argument("--storage", default="sqlite3", choices=["sqlite3", "mcap"])
    mb.add_argument("--prefix", default="", help="topic namespace")
    mb.add_argument("--overwrite", action="store_true")
    mb.set_defaults(func=_cmd_mobo2bag)

    u = sub.add_parser("urdf", help="the URDF of a body model (for RViz / robot_state_publisher)")
    u.add_argument("--model", default=default("model"), choices=MODEL_NAMES)
    u.add_argument("--legs-only", action="store_true", help="lower_body without torso and head")
    u.add_argument(
        "--spine",
        type=_on_off,
        default=default("spine"),
        metavar="on|off",
        help="full: a 2-DOF spine halfway up the torso (default "
        + ("on" if default("spine") else "off")
        + ", as the tracker's)",
    )
    u.add_argument(
        "--init", default=None, help="joints CSV: fit the limb lengths to this pose (else average)"
    )
    u.add_argument("--frame", type=int, default=0, help="row (frame) of --init")
    u.add_argument("--name", default="body", help="the robot's name")
    u.add_argument("--out", default=None, help="file to write (default: stdout)")
    u.set_defaults(func=_cmd_urdf)

    b = sub.add_parser(
        "bench", help="CPU time per particle, layer and camera, and per frame, for the main cases"
    )
    b.add_argument(
        "--threads",
        type=lambda t: [_positive_int(v) for v in _csv_list(t)],
        default=[1, 2],
        help="thread counts to compare (default 1,2)",
    )
    b.add_argument(
        "--frames",
        type=_positive_int,
        default=None,
        help="timed frames per row (default 4; with --capture 20)",
    )
    b.add_argument(
        "--quick", action="store_true", help="two particle counts per case, none above 2000"
    )
    b.add_argument("--json", action="store_true")
    b.add_argument(
        "--capture",
        default=None,
        metavar="DIR",
        help="an imported sequence (body-tracker import --trc): profile the tracker node's "
        "step on it (the forward pass from joints.csv's first row), phase by phase, and its "
        "error against joints.csv; --frames frames (default 20), the first --threads count",
    )
    b.add_argument(
        "--defaults",
        action="store_true",
        help="with --capture: also track the whole sequence with track's defaults",
    )
    b.add_argument("--model", default="full", help="with --capture: the body model (full)")
    b.add_argument(
        "--live",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="with --capture: replay the sequence through the three nodes for this many "
        "seconds, looping, the tracker keeping the newest set, and print what it processed",
    )
    b.add_argument(
        "--fps", type=float, default=30.0, help="with --live: the replay's rate (sets/s)"
    )
    b.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="with --live: a tracker parameter (repeated), e.g. background_sets=60",
    )
    b.add_argument("--keep", default=None, help="with --live: keep the logs and CSV here")
    b.add_argument("--seed", type=int, default=0, help="with --capture: the tracker's seed")
    b.set_defaults(func=_cmd_bench)

    x = sub.add_parser(
        "experiments", help="rerun the thesis's Chapter 4 and write a report (markdown, CSV, PNG)"
    )
    x.add_argument("experiment", choices=["thesis"], help="thesis: Chapter 4, sections 4.1-4.5")
    x.add_argument("--out", required=True, help="directory for the report, tables and pictures")
    x.add_argument(
        "--sequence",
        default=None,
        help="a MoBo sequence or import (calibration.yaml, ground_truth.csv or joints.csv); "
        "default: the embedded synthetic walk, rendered into OUT/sequence",
    )
    x.add_argument(
        "--quick", action="store_true", help="a smoke run: 5 frames, at most 60 particles"
    )
    x.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        help="tracker seeds, each run once per seed (default 0 1; --quick 0)",
    )
    x.add_argument("--frames", type=_positive_int, default=None, help="use the first N frames")
    x.add_argument(
        "--particles", type=_positive_int, default=None, help="every run's particles"
    )
    x.add_argument(
        "--model",
        default="lower_body",
        choices=["lower_body", "walking", "full"],
        help="the body model of 4.2-4.4 (the thesis: lower_body)",
    )
    x.add_argument(
        "--sections",
        type=_csv_list,
        default=["4.1", "4.2", "4.3", "4.4", "4.5"],
        help="comma-separated sections to run (default all: 4.1,4.2,4.3,4.4,4.5)",
    )
    x.add_argument("--subject", default=None, help="with --sequence: the subject (if several)")
    x.add_argument("--walk", default=None, help="with --sequence: the walk (if several)")
    x.add_argument("--quiet", action="store_true")
    _one_line_errors(x)
    x.set_defaults(func=_cmd_experiments)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no complaint at exit
        return 1
    except OSError as e:  # e.g. an output directory that cannot be written
        where = f" {e.filename}:" if getattr(e, "filename", None) else ""
        print(f"{PROG}: error:{where} {e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
