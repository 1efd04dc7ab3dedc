"""The ``osdbench`` command line. Every subcommand takes Hydra overrides (``group=option``, ``a.b=v``).

    osdbench config [overrides]                 print the resolved config
    osdbench run [overrides]                    train if needed, evaluate, write runs/<name>/seed<k>/
    osdbench sweep ablation=X [overrides]       every row x seed of a paper table (Optuna grid, resumable)
    osdbench sweep ablation=X ... --status      its progress, from the storage (any machine)
    osdbench tune study=X [overrides]           Optuna search (TPE + Lightning pruning)
    osdbench report [ablation=X]                Markdown + LaTeX tables and plots from reports/*.csv
    osdbench report validity [eval_dataset=cmu] reports/validity.{csv,md,png}: ours vs the paper, relative to TRACE
    osdbench data build|show|check|calibrate [overrides]
    osdbench refine INPUT -o OUTPUT [--model default|RUN_DIR] [--fps F] [--up-axis A] [--units U] [--passes 1|2]
                    [--view]
                                                  the shipped model (or a trained row) over your own sequence
    osdbench model export RUN_DIR --command C [--set KEY=VALUE] | show [MODEL]
                                                  a trained run as a shipped model; a model's card
    osdbench view OUTPUT.npz [-o OUT] [--truth T.npz] [--no-gif]
                                                  an animation (GIF) and a self-contained 3D page (HTML) of it
    osdbench character export PATH.urdf
    osdbench bench [--quick] [--compile] [--sweep] [--parts P,Q]   reports/bench.csv + bench.md
"""

from __future__ import annotations

import argparse
import logging
import sys

from osdbench.plumbing.config import ConfigError, compose, to_yaml


def _count(lowest: int):
    """An argparse type: a whole number >= ``lowest``, refused in one line naming the option's rule."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < lowest:
            raise argparse.ArgumentTypeError(f"{value} is below {lowest}; expected a whole number >= {lowest}")
        return value
    return parse


EPILOG = "Overrides use Hydra's grammar, e.g. filter=classical_kf filter.ratio=10 profile=smoke seeds=[0,1]."


class _OneLineParser(argparse.ArgumentParser):
    """argparse with its usage errors as the one line every other error is (``osdbench: error: ...``), the
    command's ``--help`` named for the rest."""

    def error(self, message: str):
        self.exit(2, f"osdbench: error: {message}; see `{self.prog} --help`\n")


def _parser() -> argparse.ArgumentParser:
    p = _OneLineParser(prog="osdbench", description="Physics-based human motion capture benchmarks "
                                "(OSDCap ablations): pluggable filters, dynamics and datasets.", epilog=EPILOG)
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def add(name, help_, **kw):
        sp = sub.add_parser(name, help=help_, description=help_, epilog=EPILOG, **kw)
        sp.add_argument("overrides", nargs="*", help="Hydra overrides")
        return sp

    add("config", "print the resolved config")
    add("run", "train one row if needed, evaluate it, write runs/<name>/seed<k>/")
    sw = add("sweep", "run every row x seed of an ablation table as an Optuna study (resumable)")
    sw.add_argument("--no-progress", action="store_true", help="no progress display")
    sw.add_argument("--status", action="store_true",
                    help="print the sweep's progress from its storage (running trials' epoch and step) and exit")
    add("tune", "Optuna study from configs/study/ (best parameters to reports/tune_<study>.yaml)")
    add("report", "render Markdown / LaTeX tables and plots from reports/<ablation>.csv")
    d = sub.add_parser("data", help="build, summarise or calibrate datasets")
    d.add_argument("action", choices=["build", "show", "check", "calibrate", "retarget-cmu"])
    d.add_argument("--only", nargs="+", metavar="FILE",
                   help="retarget-cmu: refit just these manifest files, keep the other clips of the asset")
    d.add_argument("--mocap-root", default="data/cmu_sources",
                   help="retarget-cmu: the CMU clips folder tools/gather_cmu.py wrote")
    d.add_argument("--force", action="store_true",
                   help="retarget-cmu: replace the shipped asset by a full refit (a copy is kept in assets/.backups/)")
    d.add_argument("overrides", nargs="*")
    d.add_argument("--trials", type=_count(1), default=300, help="calibrate: stage-1 Optuna trials (observation only)")
    d.add_argument("--learned-trials", type=_count(0), default=0,
                   help="calibrate: stage-2 grid points (each trains cKF 1/1 once, minutes on 2 cores)")
    r = sub.add_parser("refine", help="refine your own sequence with the shipped model or a trained row "
                       "(npz + BVH + PNG)",
                       description="Refine a TRACE .npz, a .npz/.npy of states (T, 67) or joints (Human3.6M or "
                       "COCO (T, 17, 3), SMPL (T, 24, 3)), or a .bvh: writes OUTPUT.npz, OUTPUT.bvh, OUTPUT.png. "
                       "The shipped default model (docs/models.md) needs no training.")
    r.add_argument("paths", nargs="+", metavar="INPUT", help="the sequence to refine (.npz, .npy or .bvh); the "
                   "older form `refine RUN_DIR INPUT` names a run first")
    r.add_argument("--model", default=None, help="default (the shipped model; the default), another shipped model, "
                   "a model folder (osdbench model export) or a run folder runs/<name>/seed<k>/")
    r.add_argument("-o", "--output", required=True, help="output path stem (OUTPUT.npz, .bvh, .png)")
    r.add_argument("--fps", type=float, default=25.0, help="frame rate of the input (default 25)")
    r.add_argument("--up-axis", default=None, help="the input's up direction: z (ours; the default, and joints "
                   "lying along the floor in every frame are then refused), y, -z, -y (an image camera frame, e.g. "
                   "TRACE's), x or -x")
    r.add_argument("--units", default="m", choices=["m", "cm", "mm"],
                   help="the input's length unit (default m); joints that do not span a body in it are refused")
    r.add_argument("--ground", default="refined", choices=["refined", "physics"],
                   help="refined (default): put the output on the floor by the input's rule (5th percentile of "
                        "the lowest foot point); physics: keep the heights the loop produced")
    r.add_argument("--feet", default="planted", choices=["planted", "loop"],
                   help="planted (default): a last stage pins each stance foot where it landed, on the floor, and "
                        "smooths the rest (osdbench.data.foot_cleanup); loop: the loop's output as it is")
    r.add_argument("--view", action="store_true", help="also write OUTPUT.gif and OUTPUT.html (osdbench view)")
    r.add_argument("--format", default="auto", dest="fmt",
                   choices=["auto", "states", "h36m17", "smpl24", "coco17", "bvh", "trace"],
                   help="the input's layout (default auto: from the file and the array's shape)")
    r.add_argument("--passes", type=int, default=None, choices=[1, 2],
                   help="2 (default): the row run forward and backward over the recording, met halfway (an offline "
                        "smoother, osdbench.method.two_pass); 1: forward only, as the row runs online")
    v = sub.add_parser("view", help="see a refined recording: OUT.gif (animation) and OUT.html (3D, scrub, play)",
                       description="Write an animation (GIF: input vs refined skeletons over the ground, feet "
                       "coloured by contact, a time bar) and a self-contained HTML page (3D, play/pause, scrub, "
                       "per-frame metrics with --truth) of an `osdbench refine` output.")
    v.add_argument("output_npz", help="the OUTPUT.npz that `osdbench refine` wrote")
    v.add_argument("-o", "--out", default=None, help="output path stem (default: beside the npz)")
    v.add_argument("--truth", default=None, help="an .npz with the ground truth's keypoints (T, 26, 3) on the same "
                   "frames: per-frame MPJPE on the page")
    v.add_argument("--no-gif", action="store_true", help="only the HTML page")
    m = sub.add_parser("model", help="shipped models: export a trained run as one, or show a model's card",
                       description="export RUN_DIR: write the run as a model folder (default: the package's "
                       "osdbench/models/<name>/); show [MODEL]: print a model's card (docs/models.md).")
    m.add_argument("action", choices=["export", "show"])
    m.add_argument("target", nargs="?", default=None, help="export: the run folder; show: a model name or folder "
                   "(default: default)")
    m.add_argument("--name", default="default", help="export: the model's name (default: default)")
    m.add_argument("--out", default=None, help="export: the folder to write (default: osdbench/models/<name>/)")
    m.add_argument("--command", default=None, dest="train_command",
                   help="export: the command that trained the run (recorded in the card; required)")
    m.add_argument("--known-issue", default=None,
                   help="export: one line the card keeps and refine prints with every use (where it is known to fail)")
    m.add_argument("--force", action="store_true",
                   help="export: replace an existing model folder (the shipped default included; a copy is kept "
                        "in .backups/ beside it)")
    m.add_argument("--set", action="append", default=None, dest="rules", metavar="KEY=VALUE",
                   help="export: a loop rule without weights the model refines by instead of the run's "
                        "(model.root_position, model.after_gap, model.reference_after_gap); repeatable")
    c = sub.add_parser("character", help="the proxy character")
    c.add_argument("action", choices=["export", "info"])
    c.add_argument("path", nargs="?", default="proxy.urdf")
    b = add("bench", "benchmarks to reports/bench.csv")
    b.add_argument("--quick", action="store_true", help="smoke sizes and few iterations (CI)")
    b.add_argument("--sweep", action="store_true", help="also time `sweep ablation=ckf_ratios profile=default`")
    b.add_argument("--output", default=None, help="CSV path (default reports/bench.csv)")
    b.add_argument("--compile", action="store_true", help="also time compile=true (torch.compile; minutes)")
    b.add_argument("--parts", default=None,
                   help="comma list of online,parts,compiled,precision,ukf,priors,eval,training,sweep,throughput "
                        "(default: online,parts,priors,eval,training); other rows already in the CSV are kept")
    b.add_argument("--precision-run", default=None, metavar="RUN_DIR",
                   help="with --parts precision: also the MPJPE of this trained run (runs/<name>/seed<k>/) with "
                        "its linear weights rounded to each format")
    b.add_argument("--baseline", default=None,
                   help="earlier bench CSV to compare with (default reports/bench_baseline.csv if present)")
    return p


def _joined_negative_axes(argv: list[str]) -> list[str]:
    """``--up-axis -y`` as ``--up-axis=-y``: argparse reads a value starting with ``-`` as the next option."""
    out: list[str] = []
    for a in argv:
        if out and out[-1] == "--up-axis" and a in ("-x", "-y", "-z"):
            out[-1] = f"--up-axis={a}"
        else:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = _joined_negative_axes(list(sys.argv[1:] if argv is None else argv))
    args, unknown = _parser().parse_known_args(argv)
    if unknown:  # overrides given after an option (e.g. `data calibrate --trials 5 profile=smoke`)
        bad = [u for u in unknown if u.startswith("-")]
        if bad:
            print(f"osdbench: error: unrecognized arguments: {' '.join(bad)}", file=sys.stderr)
            return 2
        args.overrides = list(getattr(args, "overrides", [])) + unknown
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(message)s")
    for noisy in ("lightning", "lightning.pytorch", "lightning.fabric", "pytorch_lightning"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    try:
        return _dispatch(args) or 0
    except ConfigError as e:
        for line in str(e).splitlines():  # one line per problem
            print(f"osdbench: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("osdbench: interrupted (completed work is kept; run the same command again to resume)",
              file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - user-facing errors get one line; -v shows the traceback
        from osdbench.data.schema import DataError
        from osdbench.method.system import ConfigurationError
        from osdbench.plumbing.outputs import OutputError
        from osdbench.training.lightning_module import NonFiniteLossError

        if args.verbose:
            raise
        if isinstance(e, (DataError, NonFiniteLossError, ConfigurationError, ValueError, OutputError)) \
                or type(e).__name__ == "SweepIncomplete":  # its message is a worker's line (jobs/sweep.py)
            print(f"osdbench: error: {e}", file=sys.stderr)
        else:
            from osdbench.plumbing.errors import one_line

            print(f"osdbench: error: {one_line(e)}", file=sys.stderr)
        return 1


def _refine_paths(args) -> tuple[str, str]:
    """(model, input) of ``refine [RUN_DIR] INPUT [--model M]``."""
    if len(args.paths) > 2:
        raise ValueError(f"refine: expected INPUT (or RUN_DIR INPUT), got {len(args.paths)} paths: "
                         f"{' '.join(args.paths)}")
    if len(args.paths) == 2:
        if args.model is not None:
            raise ValueError("refine: name the model once: `refine INPUT --model M` or `refine RUN_DIR INPUT`")
        return args.paths[0], args.paths[1]
    from osdbench.method.pretrained import DEFAULT

    return args.model or DEFAULT, args.paths[0]


def _dispatch(args) -> int | None:
    cmd = args.command
    if cmd == "character":
        from osdbench.simulators.character import Character

        char = Character()
        if args.action == "export":
            path = char.export_urdf(args.path)
            print(f"wrote {path} ({char.model.nq} q, {char.model.nv} dof, {char.total_mass:.2f} kg)")
        else:
            print(char.model)
        return 0
    overrides = list(getattr(args, "overrides", []))
    if cmd == "data":
        from osdbench.jobs import data_commands

        return data_commands.main(args.action, overrides, trials=args.trials, mocap_root=args.mocap_root,
                                  learned_trials=args.learned_trials, only=args.only, force=args.force)
    if cmd == "refine":
        from osdbench.jobs import refine

        model, input_path = _refine_paths(args)
        return refine.main(model, input_path, args.output, args.fps, args.up_axis, args.ground, args.units,
                           view=args.view, fmt=args.fmt, passes=args.passes, feet=args.feet)
    if cmd == "model":
        from osdbench.jobs import model_export

        if args.action == "show":
            print(model_export.show(args.target or "default"))
            return 0
        if not args.target or not args.train_command:
            raise ValueError("model export: expected RUN_DIR and --command 'the osdbench run ... that trained it'")
        out = model_export.export(args.target, args.train_command, args.name, args.out, args.known_issue,
                                  model_export.parse_rules(args.rules), force=args.force)
        print(f"wrote {out} (card.json, config.yaml, weights.pt)")
        return 0
    if cmd == "view":
        from osdbench.jobs import view

        return view.main(args.output_npz, args.out, args.truth, gif=not args.no_gif)
    if cmd == "bench":
        from osdbench.jobs import bench

        return bench.main(overrides, quick=args.quick, sweep=args.sweep, output=args.output, compiled=args.compile,
                          baseline=args.baseline, parts=args.parts, precision_run=args.precision_run)
    if cmd == "sweep":
        from osdbench.jobs import sweep

        if not any(o.startswith("ablation=") for o in overrides):
            from osdbench.plumbing.config import group_options

            raise ConfigError(f"sweep needs ablation=<name>; valid ablation choices: "
                              f"{', '.join(group_options('ablation'))}")
        return sweep.main(overrides, progress=not args.no_progress, show_status=args.status)
    if cmd == "tune":
        from osdbench.jobs import tune

        if not any(o.startswith("study=") for o in overrides):
            from osdbench.plumbing.config import group_options

            raise ConfigError(f"tune needs study=<name>; valid study choices: {', '.join(group_options('study'))}")
        return tune.main(overrides)
    if cmd == "report" and overrides[:1] == ["validity"]:  # `osdbench report validity [overrides]`
        from osdbench.jobs import validity

        return validity.main(compose(overrides[1:]))
    if cmd == "report":
        from osdbench.jobs import report

        return report.main(overrides)
    cfg = compose(overrides)
    if cmd == "config":
        print(to_yaml(cfg), end="")
        return 0
    if cmd == "run":
        import torch

        if any(o.lstrip("+").startswith("seeds=") for o in overrides):
            raise ConfigError("osdbench run trains one seed: use seed=K (seeds=[...] is for `osdbench sweep`)")

        from osdbench.training.runner import resolve_threads, run

        torch.set_num_threads(resolve_threads(cfg))
        run(cfg)
        return 0
    raise ConfigError(f"unknown command {cmd!r}")


if __name__ == "__main__":
    sys.exit(main())
