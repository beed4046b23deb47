"""``gabril-bench run``: expand the grid, skip done cells, run the rest, then print the report."""

from __future__ import annotations

import argparse
import json
import sys

from ..training.budgets import BUDGETS
from .argtypes import nonnegative_int, positive_float, positive_int
from .store_arg import DEFAULT_STORE

#: The budget of a run of task ids without --budget; a suite runs at its own budget (SuiteSpec.budget).
DEFAULT_BUDGET = "quick"
#: The methods of a run without --methods whose tasks are not one suite with methods of its own.
DEFAULT_METHODS = "bc,gabril"


def add_grid_arguments(p: argparse.ArgumentParser) -> None:
    """Options shared by run, status and report for selecting a grid."""
    p.add_argument("--tasks", default=None, help="suites, task ids or globs, comma separated (e.g. atari-confounded)")
    p.add_argument("--methods", default=None,
                   help=f"'all', a comma list, or grids like gabril[lam=1,10] (default: the suite's methods, else "
                        f"{DEFAULT_METHODS})")
    p.add_argument("--seeds", default=None, help="e.g. 0-7, 0,3,5 (default: the suite's seeds, else 0)")
    p.add_argument("--budget", default=None, choices=list(BUDGETS),
                   help=f"compute budget (default: the suite's own, e.g. paper for atari-confounded and quick for "
                        f"quickstart; {DEFAULT_BUDGET} for task ids); `gabril-bench list` shows each suite's")
    p.add_argument("--epochs", type=positive_int, default=None,
                   help="override the budget's training epochs (recorded in each cell's identity)")
    p.add_argument("--predictor-epochs", type=positive_int, default=None, metavar="N",
                   help="override the budget's gaze-predictor pretraining epochs (official Atari: 1000; driving "
                        "trains half as many); part of the identity of the cells whose method uses the predictor")
    p.add_argument("--lr-schedule", default=None, choices=["scaled", "first-epochs"],
                   help="the learning rate's StepLR halving (official: every 100 of 500 epochs): scaled (its period "
                        "scaled to the budget's epochs, so a short run sees the whole decay; the paper budget's) or "
                        "first-epochs (the official period, so a short run is the first epochs of the official "
                        "schedule, a constant rate; the CPU budgets'); part of the cell identity when it differs")
    p.add_argument("--precision", default=None, choices=["fp32", "bf16"],
                   help="training precision: fp32 (the official arithmetic; the paper budget's) or bf16 autocast "
                        "(the quick budget's default: measured about 2x faster on these CPUs with the same learning, "
                        "docs/budgets.md); part of the cell identity")
    p.add_argument("--cpu-kernels", default=None, choices=["native", "avx2"],
                   help="CPU kernels of the arithmetic: native (the CPU's best; every budget's default) or avx2 (AVX2 "
                        "code on any x86 CPU, so fp32 results match an AVX2-only machine's; slower where the "
                        "CPU has AVX-512, and bf16 then runs fp32, as on AVX2 machines); part of the cell identity")
    p.add_argument("--eval-episodes", type=positive_int, default=None, help="override the budget's evaluation episodes")
    p.add_argument("--eval-max-steps", type=positive_int, default=None, help="override the budget's evaluation step cap")
    p.add_argument("--eval-every", type=positive_int, default=None, metavar="N",
                   help="also evaluate every N epochs (the official script: 100), storing those scores beside the "
                        "final ones (intermediate_episodes.csv); the report uses the final checkpoint; default: the "
                        "budget's (paper-cpu: 8, the others: none); part of the cell identity when set")
    p.add_argument("--data-root", default=None,
                   help="demonstration data root (default: $GABRIL_BENCH_DATA, else ~/.cache/gabril-bench/data)")
    p.add_argument("--store", default=None,
                   help=f"result store folder (default: the config file's store, else {DEFAULT_STORE})")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="train and evaluate methods on tasks (tasks x methods x seeds)")
    add_grid_arguments(p)
    p.add_argument("--config", default=None, help="YAML experiment file with the same keys as these flags")
    p.add_argument("--dry-run", action="store_true",
                   help="print the plan (summary, a task x method table of cells, the estimate from cached or "
                        "shipped costs) and stop; measures nothing and writes nothing (--emit-commands writes the "
                        "specs without running)")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="also list every cell of the plan with its key, state and action")
    p.add_argument("--force", action="store_true",
                   help="recompute cells even if done (stale and damaged cells are recomputed without it)")
    p.add_argument("--retry-failed", action="store_true", help="rerun failed cells")
    p.add_argument("--require-available", action="store_true",
                   help="run (and fail) cells whose task needs something missing here, instead of skipping them")
    add_executor_arguments(p)
    p.add_argument("--no-report", action="store_true", help="do not print the report at the end")
    p.add_argument("--quiet", action="store_true",
                   help="no progress (default: a live bar per cell on a terminal, a line per epoch in a log)")
    p.add_argument("--yes", "-y", action="store_true",
                   help="run a plan that needs confirmation (more than 3 compute-hours here, synthetic data at the "
                        "paper budget, or a suite at its paper budget) without asking; needed off a terminal")
    p.set_defaults(func=run)


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """How cells run: in this process, a local pool, Ray, Slurm, or printed as commands (docs/scale-out.md)."""
    g = p.add_argument_group("execution (see docs/scale-out.md)")
    g.add_argument("--executor", default=None, choices=["inprocess", "pool", "ray", "slurm"],
                   help="inprocess (default; -j N > 1 implies pool), pool, ray or slurm")
    g.add_argument("-j", "--jobs", type=positive_int, default=None,
                   help="parallel cells: pool workers, or the CPUs of a local Ray instance (default 1: one cell "
                        "after another in this process)")
    g.add_argument("--address", default=None, help="Ray cluster address (default: start a local one; 'auto' joins)")
    g.add_argument("--resources", action="append", default=None, metavar="METHOD:KEY=V[,KEY=V]",
                   help="Ray request per cell for a method ('*' = all), keys num_cpus, num_gpus, memory "
                        "(e.g. 'oreo:num_cpus=2,num_gpus=1', '*:memory=4G'); repeatable")
    g.add_argument("--device", default=None, help="torch device for every cell (default: cuda if present, else cpu)")
    g.add_argument("--emit-commands", action="store_true",
                   help="write the specs, print one `gabril-bench run-cell STORE KEY` line per pending cell, "
                        "and run nothing")
    g.add_argument("--slurm-cluster", default=None, choices=["auto", "slurm", "local", "debug"],
                   help="submitit backend (default auto: Slurm where sbatch exists)")
    g.add_argument("--slurm-partition", default=None)
    # Defaults are None here and applied in executor_from_args, so that a config file's value can fill them.
    g.add_argument("--slurm-time", type=positive_int, default=None, metavar="MIN",
                   help=f"time limit per cell (minutes; default {SLURM_DEFAULTS['slurm_time']})")
    g.add_argument("--slurm-cpus", type=positive_int, default=None,
                   help=f"CPUs per array task (default {SLURM_DEFAULTS['slurm_cpus']})")
    g.add_argument("--slurm-gpus", type=nonnegative_int, default=None,
                   help=f"GPUs per array task (default {SLURM_DEFAULTS['slurm_gpus']})")
    g.add_argument("--slurm-mem-gb", type=positive_float, default=None,
                   help="memory per array task (GB; default: the cluster's)")
    g.add_argument("--slurm-array-parallelism", type=positive_int, default=None,
                   help=f"at most this many array tasks run at once (default "
                        f"{SLURM_DEFAULTS['slurm_array_parallelism']})")
    g.add_argument("--slurm-folder", default=None, help="submitit log folder (default STORE/slurm/logs)")
    g.add_argument("--slurm-wait", action="store_true", default=None,
                   help="block until the array has finished (default: return once it is submitted)")
    g.add_argument("--slurm-extra", action="append", default=None, metavar="KEY=VALUE",
                   help="any other submitit Slurm parameter (e.g. account=abc, qos=low); repeatable")


#: The Slurm options' values when neither a flag nor the config file gives them.
SLURM_DEFAULTS = {"slurm_time": 60, "slurm_cpus": 2, "slurm_gpus": 0, "slurm_array_parallelism": 64,
                  "slurm_wait": False}


def _given(args: argparse.Namespace, name: str):
    """The flag's (or config file's) value, else its default from :data:`SLURM_DEFAULTS`."""
    value = getattr(args, name, None)
    return SLURM_DEFAULTS[name] if value is None else value


def executor_from_args(args: argparse.Namespace):
    """The executor the run flags ask for."""
    from ..errors import ConfigError
    from ..runner.executors import get_executor

    jobs = getattr(args, "jobs", None)
    name = getattr(args, "executor", None) or ("pool" if jobs and jobs > 1 else "inprocess")
    if jobs is not None and jobs < 1:
        raise ConfigError("-j/--jobs must be at least 1")
    extra = {}
    for item in getattr(args, "slurm_extra", None) or ():
        key, eq, value = item.partition("=")
        if not eq:
            raise ConfigError(f"--slurm-extra {item!r}: write KEY=VALUE")
        extra[key.strip()] = value.strip()
    cluster = getattr(args, "slurm_cluster", None)
    return get_executor(
        name, jobs=jobs, address=getattr(args, "address", None), resources=getattr(args, "resources", None),
        device=getattr(args, "device", None), folder=getattr(args, "slurm_folder", None),
        cluster=None if cluster in (None, "auto") else cluster, partition=getattr(args, "slurm_partition", None),
        time_min=_given(args, "slurm_time"), cpus_per_task=_given(args, "slurm_cpus"),
        gpus_per_node=_given(args, "slurm_gpus"), mem_gb=getattr(args, "slurm_mem_gb", None),
        array_parallelism=_given(args, "slurm_array_parallelism"), wait=bool(_given(args, "slurm_wait")),
        extra=extra,
    )


def prepare_data(cells: list, *, data_root: str | None, progress: bool) -> None:
    """Load (and so generate or install, for synthetic data) each task's demonstrations once, here.

    Local workers then find the data in the cache instead of generating the same set side by side, and the
    user sees what is being prepared. Remote executors (Ray, Slurm) prepare data where the cells run.
    """
    from .. import registry
    from ..runner.data_request import data_request_for

    seen: set[tuple[str, str]] = set()
    for cell in cells:
        tspec = registry.tasks.get(cell.task)
        budget = cell.resolved_budget
        request = data_request_for(tspec, budget, data_root)
        task = tspec.load(budget)
        ident = (tspec.domain, json.dumps(task.data_identity(request), sort_keys=True, default=str))
        if ident in seen or not task.availability()[0]:
            continue
        seen.add(ident)
        try:
            task.load_demos(request, progress=progress)
        except Exception as exc:  # the cells report it as their failure; the grid goes on
            print(f"  could not prepare the data of {cell.task}: {type(exc).__name__}: {exc}", file=sys.stderr)


def keep_pairs(cells: list, pairs: tuple[str, ...]) -> list:
    """The cells whose (task, method) matches one of a suite's ``"<task glob>:<method>"`` pairs."""
    import fnmatch

    parsed = [p.rsplit(":", 1) for p in pairs]
    return [c for c in cells if any(fnmatch.fnmatch(c.task, t) and c.method == m for t, m in parsed)]


def resolve_grid_args(args: argparse.Namespace) -> dict:
    """Merge CLI flags, a YAML config and a suite's defaults (flags win)."""
    from .. import registry
    from ..errors import ConfigError
    from ..runner.grid import split_top_level

    cfg: dict = {}
    if getattr(args, "config", None):
        from .config_file import SCHEMA, load_run_config

        cfg = load_run_config(args.config)  # checked against the schema: each problem is one line
        for name in (k for k in cfg if SCHEMA[k].group == "executor"):
            if getattr(args, name, None) is None:  # a flag given on the command line wins
                setattr(args, name, cfg[name])
    get = lambda name: getattr(args, name) if getattr(args, name) is not None else cfg.get(name)  # noqa: E731
    tasks = get("tasks")
    if tasks is None:
        raise ConfigError("no tasks given: use --tasks (e.g. --tasks atari-confounded); see `gabril-bench list`")
    if isinstance(tasks, list):
        tasks = ",".join(tasks)
    items = split_top_level(tasks)
    named = [registry.suites.get(item) for item in items if item in registry.suites]
    suite = named[0] if len(items) == 1 and named else None
    methods = get("methods") or (",".join(suite.methods) if suite and suite.methods else DEFAULT_METHODS)
    if isinstance(methods, list):
        methods = ",".join(methods)
    # A suite runs at its own budget (atari-confounded: paper; quickstart: quick) unless --budget says otherwise
    budget, budget_from = get("budget"), _given_where(args, cfg, "budget")
    if budget is None:
        budget, budget_from = _suites_default(named, "budget", DEFAULT_BUDGET, "--budget")
    seeds, seeds_from = get("seeds"), _given_where(args, cfg, "seeds")
    if seeds is None:  # the suites' own seeds, else 0
        seeds, seeds_from = _suites_default(named, "seeds", [0], "--seeds")
        seeds = list(seeds)
    store = get("store") or DEFAULT_STORE
    pairs = tuple(suite.pairs) if suite and suite.pairs and not get("methods") else ()
    return {"tasks": tasks, "methods": methods, "seeds": seeds, "budget": budget, "pairs": pairs,
            "budget_given": get("budget") is not None, "suite": ",".join(s.name for s in named) or None,
            "suite_budget": suite.budget if suite else None, "budget_from": budget_from, "seeds_from": seeds_from,
            "eval_episodes": get("eval_episodes"), "eval_max_steps": get("eval_max_steps"),
            "eval_every": get("eval_every"), "epochs": get("epochs"), "precision": get("precision"),
            "predictor_epochs": get("predictor_epochs"), "lr_schedule": get("lr_schedule"),
            "cpu_kernels": get("cpu_kernels"),
            "data_root": get("data_root"), "store": store}


def _given_where(args: argparse.Namespace, cfg: dict, name: str) -> str:
    """Where a given value came from, as a plan says it: ``--seeds`` or ``the config file``."""
    return f"--{name}" if getattr(args, name, None) is not None else "the config file"


def _suites_default(suites: list, field: str, fallback, flag: str) -> tuple:
    """(the named suites' ``field``, where it came from), else (``fallback``, 'the default'); suites that
    disagree are one error naming each suite's value and the flag that settles it."""
    values = {s.name: getattr(s, field) for s in suites if getattr(s, field)}
    if len({repr(tuple(v)) if isinstance(v, (list, tuple)) else repr(v) for v in values.values()}) > 1:
        from ..errors import ConfigError
        from .plan_table import format_seeds

        def show(v):
            return format_seeds(list(v)) if isinstance(v, (list, tuple)) else str(v)

        listed = ", ".join(f"{name}: {show(v)}" for name, v in values.items())
        raise ConfigError(f"the suites in --tasks have different {field.rstrip('s')}s ({listed}); pass {flag} to "
                          f"choose one for all of them, or run each suite on its own")
    if values:
        where = "the suite's" if len(suites) == 1 else "the suites'"
        return next(iter(values.values())), f"{where}; {flag} to change"
    return fallback, f"the default{'' if suites else ' for task ids'}; {flag} to change"


def run(args: argparse.Namespace) -> int:
    from ..runner.grid import expand_grid
    from ..runner.plan import plan, reset_for_force
    from ..runner.store import ResultStore

    grid = resolve_grid_args(args)
    store = ResultStore(grid["store"])  # a file where the store belongs fails here, before anything else
    # Every option is checked before the first write: a bad flag must leave the store as it was.
    executor = None if args.dry_run or getattr(args, "emit_commands", False) else executor_from_args(args)
    cells = expand_grid(grid["tasks"], grid["methods"], grid["seeds"], grid["budget"],
                        eval_episodes=grid["eval_episodes"], eval_max_steps=grid["eval_max_steps"],
                        data_root=grid["data_root"], epochs=grid["epochs"],
                        precision=grid["precision"], eval_every=grid["eval_every"],
                        predictor_epochs=grid["predictor_epochs"], lr_schedule=grid["lr_schedule"],
                        cpu_kernels=grid["cpu_kernels"])
    if grid["pairs"]:
        cells = keep_pairs(cells, grid["pairs"])
    from .plan_summary import confirm, summarise_plan

    emit = getattr(args, "emit_commands", False)
    # First without writing: the dry run ends here, and a plan that needs confirmation is asked before any
    # spec is written.
    planned = plan(cells, store, force=args.force, retry_failed=args.retry_failed, data_root=grid["data_root"],
                   require_available=args.require_available, write=False)
    from ..runner.cpu_kernels import kernels_of_plan, pin_process

    kernels = kernels_of_plan([p.cell for p in planned if p.action == "run"])  # one kind a run, said before writing
    local = not emit and (executor is None or executor.name in ("inprocess", "pool"))
    workers = getattr(executor, "jobs", None) or max(1, int(getattr(args, "jobs", None) or 1))
    # Estimated from cached or shipped costs, so that a dry run and the run it previews agree (and measure nothing)
    header, reasons = summarise_plan(planned, grid=grid, args=args, workers=workers, local=local)
    if args.dry_run:  # nothing written or measured: the store and the data root are as they were
        print_plan(planned, header, verbose=getattr(args, "verbose", False))
        return 0
    if not emit:
        print_plan(planned, header, verbose=getattr(args, "verbose", False))
        confirm(reasons, yes=args.yes, local=local)
    planned = plan(cells, store, force=args.force, retry_failed=args.retry_failed, data_root=grid["data_root"],
                   require_available=args.require_available, write=True)
    to_run = [p.cell.key for p in planned if p.action == "run"]
    if getattr(args, "emit_commands", False):
        from ..runner.executors import emit_commands

        if args.force:
            reset_for_force(store, to_run)
        print(f"grid: {len(cells)} cells, {len(to_run)} to run -> store {store.root}", file=sys.stderr)
        emit_commands(store.root.resolve(), to_run, device=getattr(args, "device", None))
        return 0
    # (the plan above said what is skipped and recomputed; -v named each cell)
    if args.force:
        reset_for_force(store, to_run)
    pin_process(kernels)  # before this process computes (the cost measurement) and before workers start
    if executor.name in ("inprocess", "pool") and to_run:
        from .calibrate import measure_for_plan

        # this machine's costs, measured once (when idle) for the next plans' estimates
        measure_for_plan([p.cell for p in planned if p.action == "run"], grid=grid, args=args, workers=workers)
        prepare_data([p.cell for p in planned if p.action == "run"], data_root=grid["data_root"],
                     progress=not args.quiet)
    results = _run_stoppable(executor, store, to_run, progress=not args.quiet)
    submitted = [k for k, state in results.items() if state == "submitted"]
    if submitted:
        print(f"{len(submitted)} cells submitted; follow them with `gabril-bench status {store.root}`, then "
              f"`gabril-bench report {store.root}`")
        return 0
    failed = [k for k, state in results.items() if state == "failed"]
    for key in failed:
        status = store.read_status(key)
        print(f"  FAILED {store.read_spec(key).get('label', key)}: {status.get('error')}", file=sys.stderr)
    if not args.no_report:
        from .report import print_default_report

        print_default_report(store, allow_incomplete=True, cells=cells)
    if not args.quiet:
        print(f"\nresults: {store.root}/cells/ (one folder per cell). Next: `gabril-bench status {store.root}`, "
              f"`gabril-bench report {store.root} --stats --plots plots/`, "
              f"`gabril-bench report {store.root} --metrics validation`, `gabril-bench explain {store.root}/cells/KEY --out explain/ --store {store.root}`")
    return 1 if failed else 0


def _run_stoppable(executor, store, keys: list[str], *, progress: bool) -> dict[str, str]:
    """``executor.run``, stopped cleanly by Ctrl-C, SIGTERM or SIGHUP: the cells in flight release their locks
    (keeping their training state), and one line says how far the grid got and how to go on."""
    from ..runner.executors import store_states
    from ..runner.store import STATUS_DONE
    from ..termination import Terminated, terminations_raise

    try:
        with terminations_raise():
            return executor.run(store.root, keys, progress=progress)
    except (KeyboardInterrupt, Terminated):
        done = sum(state == STATUS_DONE for state in store_states(store.root, keys).values())
        print(f"gabril-bench: stopped with {done} of {len(keys)} cells done; the cells in flight keep their "
              "training state: rerun the same command to go on from there", file=sys.stderr)
        raise


def print_plan(planned: list, header: list[str], *, verbose: bool = False) -> None:
    """The summary first, then the task x method table; each cell's row with ``verbose`` (``-v``)."""
    from .plan_table import cell_rows, table_lines

    print("\n".join(header))
    if planned:
        print()
        print("\n".join(table_lines(planned)))
    if verbose and planned:
        print()
        print("\n".join(cell_rows(planned)))
