"""The ``catgrasp`` command (also ``python -m catgrasp_jax``).

Errors from bad input print one line (``catgrasp: error: ...``) and exit
with status 2; no traceback. ``catgrasp plan`` exits with 3 when it refuses
(nothing stable, collision-free and reachable: the plan's ``status``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence

from . import __version__
from .errors import CatgraspError
from .experiments import EXPERIMENTS as EXPERIMENT_NAMES
from .names import BACKENDS, DENSITIES, SOLVERS

__all__ = ["main", "build_parser"]


def _cmd_demo(args: argparse.Namespace) -> int:
    from .apps.grasp_demo import run_grasp_demo

    result = run_grasp_demo(
        args.out,
        seed=args.seed,
        task=args.task,
        density=args.density,
        solver=args.solver,
        quick=args.quick,
        progress=not args.no_progress,
        hand=args.hand,
    )
    print(result.text)
    print("\nwrote " + ", ".join(str(f) for f in result.files))
    return 0


def _cmd_landscape(args: argparse.Namespace) -> int:
    from .apps.landscape_study import format_table, run_landscape

    rows, png = run_landscape(
        args.out, seed=args.seed, task=args.task, z_min=args.z_min, quick=args.quick, show_progress=not args.no_progress
    )
    print(format_table(rows))
    print(f"\nwrote {png} and {png.with_name('landscape.txt')}")
    return 0


#: ``catgrasp plan``'s exit status when the plan is refused (nothing stable and reachable); bad input: 2.
EXIT_REFUSED = 3
#: Where ``catgrasp experiment`` writes unless told: an ignored folder, not the committed results.
EXPERIMENT_OUT = "out/experiments"


def _workspace_from_args(args: argparse.Namespace):
    from .workspace import Workspace

    if not any(v is not None for v in (args.workspace_min, args.workspace_max, args.approach_axis)):
        return None
    angle = None
    if args.approach_axis is not None:  # the cone's half-angle, 45 deg unless given
        angle = math.radians(45.0 if args.approach_angle_deg is None else args.approach_angle_deg)
    return Workspace.make(
        args.workspace_min or (float("-inf"),) * 3, args.workspace_max or (float("inf"),) * 3, args.approach_axis, angle
    )


def _cmd_plan(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from .errors import CatgraspInputError
    from .training.store import load_model

    if args.bag is not None:
        return _plan_bag(args)
    if args.bag_out or args.grasp_yaml:
        raise CatgraspInputError("--bag-out and --grasp-yaml are for a plan from a --bag")
    robot = args.camera_to_base is not None
    if (args.cloud is None) == (args.depth is None):
        raise CatgraspInputError("give --cloud or --depth (with --intrinsics and --camera-to-base), or --bag")
    if args.depth is not None and not (robot and args.intrinsics):
        raise CatgraspInputError("--depth needs --intrinsics JSON and --camera-to-base FILE")
    model = load_model(args.model)
    print(
        f"planning task {args.task} with the {model.category} model ({len(model.objects)} objects) for "
        f"{args.cloud or args.depth} ...",
        flush=True,
    )
    options = dict(density=args.density, solver=args.solver, validate=not args.no_validate, backend=args.backend)
    if robot:
        from .perception.cloud_io import read_points
        from .perception.depth import load_depth, load_intrinsics
        from .robot.frames import load_transform
        from .robot.planning import plan_robot

        camera_to_base = load_transform(args.camera_to_base)
        if args.depth is not None:
            source = args.depth
            inputs = dict(depth=load_depth(args.depth), intrinsics=load_intrinsics(args.intrinsics, args.depth_scale))
        else:
            source = args.cloud
            inputs = dict(cloud=read_points(args.cloud))
        grasp = plan_robot(
            model,
            args.task,
            camera_to_base,
            workspace=_workspace_from_args(args),
            approach_distance=args.approach_distance,
            near=args.near,
            arm=args.arm,
            **inputs,
            **options,
        )
        p, cloud, answer = grasp.plan, grasp.observation.cloud, grasp.to_json()
        print(f"{source}: {len(grasp.observation.points_base)} points in view, {len(cloud)} on the object")
    else:
        from .perception import load_cloud
        from .planner import plan

        cloud = load_cloud(args.cloud)
        if args.segment:
            from .perception import segment_object

            cloud = segment_object(cloud)
        p = plan(cloud, model, args.task, viewpoint=args.camera_position, **options)
        answer = p.to_json()
        print(f"{args.cloud}: {len(cloud)} points")
    print(f"{model.category} model of {len(model.objects)} objects; task {args.task}")
    print(p.table())
    print(f"\nstatus: {p.status}; chosen by: {p.rule}")
    print(f"expected success {p.expected_success:.2f} (expected stability {p.candidate.stability:.2f})")
    print(f"membership in the category {p.membership:.2f} (threshold {p.membership_threshold:.2f})")
    if p.warning:
        print(f"catgrasp: warning: {p.warning}", file=sys.stderr)
    what = "pose" if p.status == "ok" else "inspected pose (refused: not for execution)"
    print(f"{what} [m, rad] (table frame): {[round(float(x), 4) for x in p.pose]}, spread {p.spread:.3f} rad")
    if robot and grasp.grasp is not None:
        pos, quat = grasp.grasp.position, grasp.grasp.quaternion
        print(f"grasp in the base frame: position {pos.round(4).tolist()} m, quaternion xyzw {quat.round(4).tolist()}")
    timings = grasp.timings if robot else p.timings
    print("timings [s]: " + ", ".join(f"{k} {v:.3f}" for k, v in timings.items()))
    if timings.get("compile", 0.0) > 1.0:
        print("  (compile: the first run's JAX programs, kept in the compilation cache for the next runs)")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(answer, indent=1))
        print(f"wrote {args.json}")
    if args.png:
        if robot:
            from .robot.figure import plot_robot_grasp
            from .sim.category import simulated

            print(f"wrote {plot_robot_grasp(grasp, args.png, hand=simulated(model).hand_shape(grasp.spread))}")
        else:
            from .plots.plan_figure import plot_plan

            print(f"wrote {plot_plan(p, cloud, model, args.png)}")
    if p.status != "ok":
        print(f"catgrasp: refused: {p.reason}", file=sys.stderr)
        return EXIT_REFUSED
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    from .planner import PlannerConfig
    from .robot.service import serve

    serve(
        args.model,
        args.host,
        args.port,
        PlannerConfig(backend=args.backend),
        warm_up=not args.no_warmup,
        max_queue=args.max_queue,
        timeout=args.timeout,
        token=args.token,
        insecure=args.insecure,
        workers=args.workers,
    )
    return 0


def _cmd_batch(args: argparse.Namespace) -> int:
    from .batch import run_batch
    from .errors import CatgraspInputError
    from .planner import PlannerConfig
    from .sim.trial import TrialConfig

    config = PlannerConfig(
        density=args.density,
        solver=args.solver,
        validate=not args.no_validate,
        backend=args.backend,
        trial=TrialConfig.quick() if args.quick_trials else None,
    )
    if (args.scenes is None) == (args.bag is None):
        raise CatgraspInputError("give --scenes (a directory or glob of clouds) or --bag, not both")
    if args.bag is not None:
        from .robot.bag_batch import run_bag_batch

        s = run_bag_batch(
            args.model,
            args.bag,
            args.task,
            args.out,
            cloud_topic=args.cloud_topic,
            depth_topic=args.depth_topic,
            camera_info_topic=args.camera_info_topic,
            base_frame=args.base_frame,
            start=args.time,
            every=args.every,
            config=dataclasses.replace(config, lazy_validation=True),
            retry_failed=args.retry_failed,
            progress=not args.no_progress,
        )
    else:
        s = _run_scenes(args, config, run_batch)
    print(
        f"{s.total} scenes: {s.planned} planned, {s.failed} failed, {s.skipped} already done "
        f"({s.seconds:.1f} s, {s.scenes_per_s:.2f} scenes/s)"
    )
    for name, reason in sorted(s.errors.items()):
        print(f"  {name}: {reason}")
    print(f"wrote {args.out}/scenes/*.json and {args.out}/summary.json")
    return 0


def _run_scenes(args: argparse.Namespace, config, run_batch):
    return run_batch(
        args.model,
        args.scenes,
        args.task,
        args.out,
        config=config,
        batch_size=args.batch_size,
        address=args.address,
        num_cpus=args.num_cpus,
        segment=args.segment,
        retry_failed=args.retry_failed,
        progress=not args.no_progress,
    )


def _cmd_experiment(args: argparse.Namespace) -> int:
    from .experiments import EXPERIMENTS, run_experiment
    from .experiments.report import write_report

    if args.name == "paper":
        from .experiments.paper_report import write_paper

        if args.hand != "barrett":
            from .errors import CatgraspInputError

            raise CatgraspInputError("experiment paper runs the paper's hand, the Barrett; --hand is for the others")

        command = (
            "catgrasp experiment paper"
            + (" --quick" if args.quick else "")
            + (f" --seed {args.seed}" if args.seed else "")
            + (f" --arm {args.arm}" if args.arm else "")
        )
        paths = write_paper(
            args.out, seed=args.seed, quick=args.quick, progress=not args.no_progress, command=command, arm=args.arm
        )
        print("paper: " + ", ".join(str(p) for p in paths))
        return 0
    names = list(EXPERIMENTS) if args.name == "all" else [args.name]
    for name in names:
        result = run_experiment(name, quick=args.quick, seed=args.seed, progress=not args.no_progress, hand=args.hand)
        command = (
            f"catgrasp experiment {name}"
            + (f" --hand {args.hand}" if args.hand != "barrett" else "")
            + (" --quick" if args.quick else "")
            + (f" --seed {args.seed}" if args.seed else "")
        )
        paths = write_report(result, args.out, command)
        print(f"{name}: " + ", ".join(str(p) for p in paths))
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from .hand import get_hand
    from .objects import make_object
    from .progress import stage
    from .sim.render import render_hand, render_trial
    from .sim.setup import build_setup
    from .sim.trial import TrialConfig

    hand = get_hand(args.hand)
    if args.hand_only:
        path = render_hand(args.out, spread=args.spread, hand=hand)
        print(f"wrote {path}")
        return 0
    if args.mesh:
        from .objects.mesh_import import import_mesh

        print(f"importing {args.mesh} ...", flush=True)
        obj = import_mesh(args.mesh, scale=args.scale, mass=args.mass, up=args.up)
    else:
        obj = make_object(args.category, args.seed)
    if args.pose is None:
        lo, hi = obj.mesh.bounds
        r = 0.5 * min(hi[0] - lo[0], hi[1] - lo[1])
        # a side grasp: the Barrett's palm 25 mm off the object, a gripper's pads (its TCP) on the axis
        standoff = float(hand.tcp[2]) if hand.finger_length > 0 else r + 0.025
        pose = np.array([-standoff, 0.0, 0.55 * hi[2], 0.0, np.pi / 2, 0.0])
    else:
        pose = np.asarray(args.pose, dtype=float)
    config = TrialConfig.quick() if args.quick else TrialConfig()
    with stage(f"{obj.name}: building the trial scene"):
        scene = build_setup(obj, hand=hand)
    with stage(f"{obj.name}: grasp trial ({'short' if args.quick else 'full'} schedule) and picture"):
        path = render_trial(scene, pose, args.out, spread=args.spread, config=config)
    print(f"{obj.name}: pose {np.round(pose, 4).tolist()} spread {args.spread:.3f} rad")
    print(f"wrote {path}")
    return 0


def _mesh_objects(args: argparse.Namespace) -> list:
    """Every mesh of ``--meshes`` imported into the same object frame (``objects.import_mesh``)."""
    import glob
    from pathlib import Path

    from .errors import CatgraspInputError
    from .objects.mesh_import import import_mesh

    paths = sorted(glob.glob(args.meshes)) or ([args.meshes] if Path(args.meshes).is_file() else [])
    paths = [p for p in paths if Path(p).is_file()]
    if not paths:
        raise CatgraspInputError(f"--meshes {args.meshes!r} matches no file")
    objects = []
    bar = None
    if not args.no_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(paths), desc="importing meshes", unit="mesh")
    for path in paths:
        objects.append(
            import_mesh(
                path,
                scale=args.scale,
                density=args.density,
                category=args.category,
                up=args.up,
                rest_height=args.rest_height,
                fast=args.quick,
            )
        )
        if bar:
            bar.update(1)
    if bar:
        bar.close()
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise CatgraspInputError("--meshes: two meshes have the same file name; give each object its own name")
    return objects


def _cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .errors import CatgraspInputError
    from .objects import CATEGORIES
    from .sim.trial import TrialConfig
    from .training.store import check_store_target, save_model
    from .training.tasks import load_tasks
    from .training.train import train_category

    if args.meshes and not args.category:
        raise CatgraspInputError("--meshes needs --category NAME (the category the meshes are of)")
    if args.meshes and not args.tasks and args.category not in CATEGORIES:
        raise CatgraspInputError(f"category {args.category!r} has no built-in tasks: give --tasks tasks.json")
    if args.tasks and not args.meshes:
        raise CatgraspInputError("--tasks is for a category of your own meshes: give --meshes too")
    categories = [args.category] if args.category else list(CATEGORIES)
    out = Path(args.out)
    config = TrialConfig.quick() if args.quick else TrialConfig()
    tasks = load_tasks(args.tasks, args.category) if args.tasks else None  # a bad file fails before the imports
    objects = _mesh_objects(args) if args.meshes else None
    for category in categories:  # a wrong --out fails now, not after the training
        check_store_target(out if args.category else out / category)
    for category in categories:
        report: list[str] = []
        model = train_category(
            category,
            objects=objects,
            num_objects=args.objects,
            seed=args.seed,
            demonstrations=args.demos,
            samples=args.samples,
            config=config,
            backend=args.backend,
            progress=not args.no_progress,
            report=report,
            tasks=tasks,
            hand=args.hand,
        )
        if not model.demonstrations:
            raise CatgraspInputError(
                f"{category}: no stable grasp was found for any object and task ({len(report)} left out); "
                "check the task rules (seed poses, search regions) with `catgrasp render --mesh ... --pose ...`"
            )
        target = out if args.category else out / category
        save_model(model, target)
        print(
            f"{category}: {len(model.demonstrations)} demonstrations on {len(model.objects)} objects in "
            f"{model.info['seconds']} s -> {target}"
        )
        for line in report:
            print(f"  left out: {line}")
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .training.inspect import summary_table, write_pictures
    from .training.store import load_model

    model = load_model(args.model)
    print(summary_table(model))
    if not args.no_pictures:
        paths = write_pictures(model, Path(args.png_dir) if args.png_dir else Path(args.model) / "pictures")
        print(f"\nwrote {len(paths)} pictures to {paths[0].parent if paths else '-'}")
    return 0


def _add_common_options(
    p: argparse.ArgumentParser,
    out: tuple[str | None, str] | None = None,
    seed: str | None = None,
    quick: str | None = None,
    progress: bool = True,
) -> None:
    """The options several commands share, each with the command's own meaning: ``out`` (default path,
    or None for a required one; help), ``seed`` and ``quick`` (their help), ``--no-progress``."""
    if out is not None:
        default, help_ = out
        if default is None:
            p.add_argument("--out", required=True, help=help_)
        else:
            p.add_argument("--out", default=default, help=f"{help_} (default: {default})")
    if seed is not None:
        p.add_argument("--seed", type=int, default=0, help=f"{seed} (default: 0)")
    if quick is not None:
        p.add_argument("--quick", action="store_true", help=quick)
    if progress:
        p.add_argument("--no-progress", action="store_true", help="no progress bar")


#: The registered hands' names (``hand.registry.HANDS``; spelled out so that ``--help`` imports no
#: physics; a test holds the two equal) and the default, the paper's BH8-282.
HAND_CHOICES = ("barrett", "franka", "robotiq_2f85")


def _add_hand_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--hand NAME``, one of the registered hands, default the Barrett."""
    p.add_argument(
        "--hand", default="barrett", choices=HAND_CHOICES, help=f"{what} (default: barrett, the paper's BH8-282)"
    )


def _add_planner_arguments(p: argparse.ArgumentParser) -> None:
    """The options ``plan`` and ``batch`` share: model, task, density, solver, table removal, validation."""
    p.add_argument("--model", required=True, help="a category model directory (`catgrasp train`)")
    p.add_argument("--task", required=True, help="a task of the model (e.g. top, side, handle, use)")
    p.add_argument("--density", default="laplace", choices=DENSITIES)
    p.add_argument("--solver", default="lbfgs", choices=SOLVERS)
    p.add_argument("--segment", action="store_true", help="the clouds include the table: remove it first")
    p.add_argument("--no-validate", action="store_true", help="skip the validation trials")
    p.add_argument("--backend", default="auto", choices=BACKENDS, help="trial back end")


def _demo_parser(sub) -> None:
    demo = sub.add_parser(
        "demo",
        help="plan a grasp for a novel mug from one noisy view with the shipped mug model; score it in physics",
        description="Load the shipped default mug model, make a mug that is in no training set, place it on the "
        "table, render one noisy depth view, segment it, plan a grasp for the task (registration, Eq. 2, "
        "multistart L-BFGS, validation on the registered models), then run the grasp trial of the plan and "
        "of the best-single baseline on the true mug. Prints the candidates and results; writes OUT/plan.png, "
        "OUT/grasp.png, OUT/best_single.png, OUT/plan.json.",
    )
    demo.add_argument(
        "--task", default="top", choices=["top", "side", "handle"], help="task (default: top, the paper's robot task)"
    )
    demo.add_argument("--density", default="laplace", choices=DENSITIES)
    demo.add_argument("--solver", default="lbfgs", choices=SOLVERS)
    _add_hand_option(demo, "the hand: its shipped mug model plans, the trial scores with it")
    _add_common_options(
        demo, ("out/demo", "output folder"), "which novel mug and placement", "short trial schedule for the evaluation"
    )
    demo.set_defaults(func=_cmd_demo)


def _landscape_parser(sub) -> None:
    land = sub.add_parser(
        "landscape",
        help="optimise a synthetic mug scene with every density and solver; print a table, write a PNG",
        description="Draw a synthetic mug scene (7 training models), maximise Eq. (2) with the Gaussian, "
        "Gaussian-R and Laplace densities and the lbfgs, optax_lbfgs, adam and nelder_mead solvers, print "
        "the results and write OUT/landscape.png (objective slices with the optima and multistart paths) "
        "and OUT/landscape.txt.",
    )
    land.add_argument("--task", default="top", choices=["top", "side", "handle"], help="task (default: top)")
    land.add_argument("--z-min", type=float, default=0.05, help="table bound on the palm height, m (default: 0.05)")
    _add_common_options(
        land, ("out/landscape", "output folder"), "seed of the synthetic scene", "coarser picture (faster)"
    )
    land.set_defaults(func=_cmd_landscape)


def _plan_bag(args: argparse.Namespace) -> int:
    """``catgrasp plan --bag``: the view of a bag's topic planned by ``plan_robot``, the answer printed
    and written as JSON, a bag of ROS messages and a MoveIt grasp record where asked."""
    import json
    from pathlib import Path

    from .errors import CatgraspInputError
    from .robot.bags import from_bag, write_grasp_bag, write_grasp_yaml
    from .robot.planning import plan_robot
    from .training.store import load_model

    if args.cloud or args.depth or args.camera_to_base:
        raise CatgraspInputError(
            "--bag carries the view and its transforms: leave out --cloud, --depth, --camera-to-base"
        )
    if args.bag_out and Path(args.bag_out).exists():  # before the planning, not after
        raise CatgraspInputError(f"{args.bag_out} exists: the output bag is written new (give another path)")
    obs = from_bag(
        args.bag,
        cloud_topic=args.cloud_topic,
        depth_topic=args.depth_topic,
        camera_info_topic=args.camera_info_topic,
        base_frame=args.base_frame,
        time=args.time,
    )
    model = load_model(args.model)
    print(
        f"planning task {args.task} with the {model.category} model for {obs.topic} at {obs.stamp * 1e-9:.3f} s "
        f"(frame {obs.frame_id} -> {obs.base_frame}) ...",
        flush=True,
    )
    grasp = plan_robot(
        model,
        args.task,
        workspace=_workspace_from_args(args),
        approach_distance=args.approach_distance,
        near=args.near,
        arm=getattr(args, "arm", None),
        density=args.density,
        solver=args.solver,
        validate=not args.no_validate,
        backend=args.backend,
        **obs.plan_inputs(),
    )
    p = grasp.plan
    print(p.table())
    print(f"\nstatus: {p.status}; chosen by: {p.rule}; expected success {p.expected_success:.2f}")
    if grasp.grasp is not None:
        pos, quat = grasp.grasp.position, grasp.grasp.quaternion
        print(
            f"grasp in {obs.base_frame}: position {pos.round(4).tolist()} m, quaternion xyzw {quat.round(4).tolist()}"
        )
    answer = grasp.to_json()
    answer["stamp"] = {"sec": obs.stamp // 1_000_000_000, "nanosec": obs.stamp % 1_000_000_000}
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(answer, indent=1))
        print(f"wrote {args.json}")
    if args.bag_out:
        print(f"wrote {write_grasp_bag(args.bag_out, grasp, obs.stamp, obs.base_frame, args.bag_storage)}")
    if args.grasp_yaml and grasp.grasp is not None:
        print(f"wrote {write_grasp_yaml(args.grasp_yaml, grasp, obs.stamp)}")
    if p.status != "ok":
        print(f"catgrasp: refused: {p.reason}", file=sys.stderr)
        return EXIT_REFUSED
    return 0


def _plan_parser(sub) -> None:
    plan = sub.add_parser(
        "plan",
        help="plan a task grasp for an observed cloud with a category model",
        description="Register the cloud (.ply/.pcd/.npy/.xyz, metres, world = table frame, z up) to every "
        "training model, maximise Eq. (2), validate the candidates on the registered models and print the "
        "chosen grasp with its checks. Exit status: 0 planned, 3 refused (the JSON's grasp is null), 2 bad input.",
    )
    plan.add_argument(
        "--cloud",
        help="the observed cloud: the object in the table frame (table removed, or --segment); with "
        "--camera-to-base, the camera-frame view with the table",
    )
    plan.add_argument("--depth", help="a depth image (16-bit PNG or .npy); needs --intrinsics and --camera-to-base")
    plan.add_argument("--intrinsics", help="camera intrinsics JSON: fx, fy, cx, cy [, depth_scale] or ROS K")
    plan.add_argument("--depth-scale", type=float, help="metres per depth unit (default: the JSON's, or 0.001)")
    plan.add_argument(
        "--camera-to-base",
        help="camera-to-base transform: JSON (4x4, 3x4 [R|t], or position + unit quaternion), .npy, text",
    )
    plan.add_argument(
        "--approach-distance", type=float, default=0.10, help="pre-grasp distance back along the approach, m (0.10)"
    )
    plan.add_argument("--workspace-min", type=float, nargs=3, metavar=("X", "Y", "Z"), help="base-frame box, m")
    plan.add_argument("--workspace-max", type=float, nargs=3, metavar=("X", "Y", "Z"), help="base-frame box, m")
    plan.add_argument("--approach-axis", type=float, nargs=3, metavar=("X", "Y", "Z"), help="allowed approach (base)")
    plan.add_argument("--approach-angle-deg", type=float, help="half-angle of the approach cone, deg (default 45)")
    plan.add_argument("--near", type=float, nargs=3, metavar=("X", "Y", "Z"), help="plan for the object nearest this")
    plan.add_argument(
        "--arm",
        choices=("panda", "lbr4"),
        help="the arm whose base is the robot base, the hand on its flange: reach in the solver, "
        "IK-checked candidates, joint configurations in the answer",
    )
    plan.add_argument(
        "--camera-position",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="where the camera was, in the --cloud's table frame, m (sharpens the category-membership check)",
    )
    _add_bag_arguments(plan)
    plan.add_argument(
        "--bag-out",
        help="write the grasp, pre-grasp, lift and candidates here as ROS messages (.bag: ROS 1; else ROS 2)",
    )
    plan.add_argument(
        "--bag-storage", default="sqlite3", choices=("sqlite3", "mcap"), help="a ROS 2 --bag-out's storage"
    )
    plan.add_argument("--grasp-yaml", help="write the grasp as a moveit_msgs/Grasp record (YAML) here")
    _add_planner_arguments(plan)
    plan.add_argument("--json", help="write the plan as JSON here")
    plan.add_argument("--png", help="write a picture of the plan here")
    plan.set_defaults(func=_cmd_plan)


def _add_bag_arguments(parser) -> None:
    parser.add_argument("--bag", help="a ROS 1 .bag or ROS 2 bag directory: the view and its /tf, /tf_static")
    parser.add_argument("--cloud-topic", help="the bag's sensor_msgs/PointCloud2 topic (camera frame, with the table)")
    parser.add_argument("--depth-topic", help="the bag's depth sensor_msgs/Image topic (16UC1 mm or 32FC1 m)")
    parser.add_argument("--camera-info-topic", help="the bag's sensor_msgs/CameraInfo topic of the depth images")
    parser.add_argument("--base-frame", help="the robot's base frame in the bag's TF (default: the TF tree's root)")
    parser.add_argument(
        "--time", type=float, default=0.0, help="seconds into the bag: the first message from then with a TF (0)"
    )


def _serve_parser(sub) -> None:
    srv = sub.add_parser(
        "serve",
        help="serve plans over HTTP (POST /plan, GET /health)",
        description="Take the port, load and warm up each model once, then answer POST /plan (a depth image or "
        "camera-frame cloud, intrinsics, camera_to_base, task) with base-frame grasps, and GET /health. A port "
        "in use fails at once (exit 2).",
    )
    srv.add_argument("--model", action="append", required=True, help="a model directory (repeat for several)")
    srv.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    srv.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    srv.add_argument("--backend", default="auto", choices=BACKENDS, help="trial back end")
    srv.add_argument("--no-warmup", action="store_true", help="skip the start-up plans (the first answer compiles)")
    srv.add_argument("--max-queue", type=int, default=8, help="requests that may wait; beyond, 503 + Retry-After (8)")
    srv.add_argument("--timeout", type=float, default=60.0, help="seconds a request may take; beyond, 504 (60)")
    srv.add_argument("--token", help="bearer token every request but GET /health must carry (needed off localhost)")
    srv.add_argument("--insecure", action="store_true", help="serve a non-loopback --host without a --token")
    srv.add_argument("--workers", type=int, default=1, help="planner processes, each warm before ready (default 1)")
    srv.set_defaults(func=_cmd_serve)


def _batch_parser(sub) -> None:
    batch = sub.add_parser(
        "batch",
        help="plan a task grasp for every cloud of a directory or glob (Ray; resumable)",
        description="Ray reads and registers the clouds on the CPU cores (a local Ray by default, --address "
        "for a cluster); the planner solves and validates them in batches. One JSON per scene under "
        "OUT/scenes (errors recorded with their reason) and OUT/summary.json; a rerun skips the scenes "
        "planned with the same task, model, settings and version from the same file.",
    )
    batch.add_argument("--scenes", help="a directory of clouds (.npy/.ply/.pcd/.xyz) or a glob (or --bag)")
    _add_bag_arguments(batch)
    batch.add_argument("--every", type=int, default=1, help="with --bag: plan one view in every N (default 1)")
    _add_common_options(batch, (None, "results directory"))
    _add_planner_arguments(batch)
    batch.add_argument("--batch-size", type=int, default=256, help="scenes per planner call (default 256)")
    batch.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    batch.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")
    batch.add_argument("--retry-failed", action="store_true", help="plan scenes recorded as errors again")
    batch.add_argument("--quick-trials", action="store_true", help="validate with the short trial schedule")
    batch.set_defaults(func=_cmd_batch)


def _experiment_parser(sub) -> None:
    exp = sub.add_parser(
        "experiment",
        help="reproduce one of the paper's experiments in simulation (JSON + markdown + PNG)",
        description="loo_mug, loo_bottle: §4 leave-one-out; tools: §5 hammers to knives; placements: §6 novel "
        "mugs x placements with failure causes; solvers: L-BFGS vs Nelder-Mead in the pipeline; novel_mug, "
        "novel_bottle: every method on the novel families (objects.families), per task; all: every one; "
        "paper: §6 on the paper-like novel mugs with the robot's error sources (upright and 6-DOF registration), "
        "Table 2's causes, sign tests, Fig. 15, the hand-eye error sweep, then tools and loo_mug. "
        "The committed results are benchmarks/results/experiments (`--out` there to replace them).",
    )
    exp.add_argument("name", choices=[*EXPERIMENT_NAMES, "all", "paper"])
    exp.add_argument(
        "--arm",
        choices=("panda", "lbr4"),
        help="paper only: the arm behind the table in the placement studies (Table 2's reachability, the reach "
        "term in the objective; default: none)",
    )
    _add_hand_option(exp, "the hand whose shipped default models plan and are scored (not with paper)")
    _add_common_options(
        exp,
        (EXPERIMENT_OUT, "output folder"),
        "scene seed",
        "small sizes and the short trial schedule",
    )
    exp.set_defaults(func=_cmd_experiment)


def _render_parser(sub) -> None:
    render = sub.add_parser(
        "render",
        help="run one grasp trial (C MuJoCo) and write a PNG of its start, grasp and end",
        description="Place a hand (default the Barrett BH8-282) at a palm pose X = [x y z ax ay az] (m, rad; "
        "world = table frame, the object upright at the origin), run the grasp trial and draw the hand, object "
        "and contacts. Without --pose: a side grasp. --hand-only draws the hand alone, closing.",
    )
    render.add_argument("--category", default="mug", help="procedural category (default: mug)")
    render.add_argument("--mesh", help="an OBJ/STL/PLY file to grasp instead (metres, or give --scale)")
    render.add_argument("--scale", type=float, help="mesh units to metres (0.001 for millimetres)")
    render.add_argument("--up", default="z", help="the mesh's up axis: z, y, x, -z, -y or -x (default: z)")
    render.add_argument("--mass", type=float, help="the mesh object's mass, kg (default: from 700 kg/m^3)")
    render.add_argument("--pose", type=float, nargs=6, metavar=("X", "Y", "Z", "AX", "AY", "AZ"), help="palm pose")
    render.add_argument("--spread", type=float, default=0.0, help="finger spread, rad in [0, pi] (default: 0)")
    render.add_argument("--hand-only", action="store_true", help="draw the hand alone (open and closing)")
    _add_hand_option(render, "the hand placed")
    _add_common_options(render, ("out/render.png", "PNG path"), "object seed", "short trial schedule", progress=False)
    render.set_defaults(func=_cmd_render)


def _train_parser(sub) -> None:
    train = sub.add_parser(
        "train",
        help="find demonstrated task grasps, explore their covariances (Eq. 6) and save a category model",
        description="For every training object and task: search the task's region for the most stable grasp "
        "(batched grasp trials), explore each DOF both ways until it turns unstable (Eq. 6), sample the "
        "object's registration cloud, and save the category model directory. Without --category: all four "
        "default categories into OUT/<category>.",
    )
    train.add_argument("--category", help="mug, bottle, hammer or knife (default: all four); with --meshes, any name")
    train.add_argument("--meshes", help="a glob of OBJ/STL/PLY files: train on your own objects ('dir/*.obj')")
    train.add_argument("--tasks", help="JSON task rules of your category (see training.tasks)")
    train.add_argument("--scale", type=float, help="mesh units to metres (0.001 for millimetres)")
    train.add_argument("--up", default="z", help="the meshes' up axis: z, y, x, -z, -y or -x (default: z)")
    train.add_argument("--rest-height", type=float, help="the objects lie on a rest this high above the table, m")
    train.add_argument("--density", type=float, default=700.0, help="the meshes' density, kg/m^3 (default: 700)")
    train.add_argument("--objects", type=int, help="use the first N objects of the default set")
    train.add_argument("--demos", help="JSON file of demonstrations to use instead of the search")
    train.add_argument("--samples", type=int, default=32, help="trials per task in the search (default: 32)")
    train.add_argument("--backend", default="auto", choices=BACKENDS, help="trial back end")
    _add_hand_option(train, "the hand whose grasps are demonstrated and planned")
    _add_common_options(
        train,
        (None, "output directory"),
        "search seed",
        "the short trial schedule and quick mesh decomposition (for trying out)",
    )
    train.set_defaults(func=_cmd_train)


def _inspect_parser(sub) -> None:
    inspect = sub.add_parser("inspect", help="summarise a category model and draw its demonstrated grasps")
    inspect.add_argument("model", help="a directory written by `catgrasp train`")
    inspect.add_argument("--png-dir", help="where the PNGs go (default: MODEL/pictures)")
    inspect.add_argument("--no-pictures", action="store_true", help="print the table only")
    inspect.set_defaults(func=_cmd_inspect)


#: One function a command: each adds its sub-parser, options and handler.
COMMANDS = (
    _demo_parser,
    _landscape_parser,
    _plan_parser,
    _serve_parser,
    _batch_parser,
    _experiment_parser,
    _render_parser,
    _train_parser,
    _inspect_parser,
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``catgrasp`` (one sub-command per job, ``COMMANDS``)."""
    parser = argparse.ArgumentParser(
        prog="catgrasp",
        description="Category-based task-specific grasp planning (Nikandrova & Kyrki 2015) in JAX. "
        "Units: metres and radians.",
    )
    parser.add_argument("--version", action="version", version=f"catgrasp-jax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``catgrasp``; returns the exit status."""
    import os
    from pathlib import Path

    # JAX's persistent compilation cache: the second run of a command skips most compiles.
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path.home() / ".cache" / "catgrasp-jax" / "jax"))
    # ... every program, not only those over JAX's default 1 s of compile time: the service's warm
    # start-up took 20.8 s with the default and 12.5 s with this on the 2-core CPU (bench_service.py).
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except CatgraspError as error:
        print(f"catgrasp: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
