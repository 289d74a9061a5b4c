"""``gearctl run``: the main job -- the whole pipeline on a pair, one report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gearctl.cli._common import add_common_arguments, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the whole pipeline on a pair and write the report",
        description="geometry -> mesh stiffness -> Fourier harmonics -> normal form -> error-dynamics "
        "design -> cases 1-3 with three controllers -> the verdict matrix (case 1 over plant stiffness "
        "model x mesh damping ratio x controller stiffness mismatch) -> one self-contained HTML report "
        "(report.html), summary.json and the data in --out DIR. CONFIG is a TOML file or a shipped "
        "example (case1, case2, case3, table-4.2, drive); without it the built-in pair runs with the "
        "thesis' settings; a [drive] table adds the digital-drive stage. A gear-train file ([train] "
        "table, e.g. two_stage) runs the train pipeline instead: geometry and stiffness per mesh, "
        "normal form per shaft, cases 1-3 for every train law, the verdict over damping ratio x "
        "controller stiffness scale (docs/trains.md). Ctrl-C keeps what finished, writes the "
        "report of it and exits 130.")
    p.add_argument("config", nargs="?", help="TOML configuration (default: built-in pair)")
    p.add_argument("--out", default="gearctl-out", help="output directory (default gearctl-out)")
    p.add_argument("--quick", action="store_true",
                   help="short horizons (simulation.quick_t_end, default 1.5 s), small grids and a "
                   "reduced verdict matrix: a layout check, not results")
    p.add_argument("--config-template", action="store_true",
                   help="print the complete configuration with its defaults (or CONFIG's values) and exit")
    p.add_argument("--only", metavar="STAGES",
                   help="comma-separated stages to run (geometry, stiffness, harmonics, normal_form, "
                   "design, simulation, verdict, stability, drive); the report and summary.json are "
                   "always written")
    add_common_arguments(p)
    p.set_defaults(handler=run)


def _stages(only: str | None) -> tuple[str, ...] | None:
    from gearctl.errors import InputError
    from gearctl.run.pipeline import STAGES

    if only is None:
        return None
    names = [s.strip() for s in only.split(",") if s.strip()]
    known = [s.name for s in STAGES]
    bad = [s for s in names if s not in known]
    if not names or bad:
        raise InputError(f"'--only' must list stages among {', '.join(known)} "
                         f"(got {only!r})")
    return tuple(names)


def run_train(args: argparse.Namespace) -> int:
    """``gearctl run TRAIN.toml``: the train pipeline (gearctl.run.train) into --out."""
    from gearctl.errors import InputError
    from gearctl.run.train import check_source, run_train_pipeline

    for flag, given in (("--config-template", args.config_template), ("--only", args.only)):
        if given:
            raise InputError(f"'{flag}' applies to a pair configuration, not to the train file "
                             f"{args.config!r}")
    if not str(args.out).strip():
        raise InputError("'--out' must name a directory (got an empty string)")
    check_source(args.config)  # an invalid train is a user error: exit 2 before anything is written
    out = Path(args.out)
    try:
        summary = run_train_pipeline(args.config, out, quick=args.quick)
    except KeyboardInterrupt:
        sys.stderr.write(f"interrupted: {out / 'report.html'} and summary.json hold what "
                         "finished\n")
        return 130
    if args.json:
        print_json(summary)
    else:
        print(summary.get("headline", ""))
        print(f"report written to {out / 'report.html'}")
    return 0


def run(args: argparse.Namespace) -> int:
    from gearctl.config import config_template, load_config
    from gearctl.errors import InputError
    from gearctl.run.train import is_train_file

    if is_train_file(args.config):
        return run_train(args)
    cfg = load_config(args.config)
    if args.config_template:
        sys.stdout.write(config_template(cfg) + "\n")
        return 0
    from gearctl.run.pipeline import run_pipeline, run_summary

    stages = _stages(args.only)
    if not str(args.out).strip():
        raise InputError("'--out' must name a directory (got an empty string)")
    cfg.gear_pair()  # an invalid pair is a user error: exit 2 before anything is written
    out = Path(args.out)
    interrupted = False
    results = None
    try:
        results = run_pipeline(cfg, out, quick=args.quick, stages=stages)
    except KeyboardInterrupt:
        interrupted = True
    if results is None:  # interrupted: the pipeline wrote summary.json of what finished
        import json

        summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else {}
        records = summary.get("stages", {})
        statuses = {n: (r.get("status", ""), r.get("message", "")) for n, r in records.items()}
    else:
        summary = run_summary(results)
        statuses = {n: (r.status, r.message) for n, r in results.stages.items()}
    if args.json:
        print_json(summary)
    else:
        report_status, report_message = statuses.get("report", ("", ""))
        if report_status == "ok":
            print(f"report written to {out / 'report.html'}")
        else:
            why = report_message or report_status or "unknown reason"
            if why.startswith("report NOT written"):
                print(why)
            else:
                print(f"report NOT written ({why})")
        for name, (status, message) in statuses.items():
            if name != "report" and status not in ("ok", "not requested"):
                print(f"  stage {name}: {status}: {message}")
    if interrupted:
        sys.stderr.write("interrupted: the report and summary.json hold what finished\n")
        return 130
    ok = all(s in ("ok", "skipped", "not requested") for s, _ in statuses.values())
    return 0 if ok else 1
