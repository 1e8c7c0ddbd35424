"""Time one training configuration end to end and by part, beside a reference checkout.

::

    git clone -q /work/main /tmp/speed-ref        # the reference: main, say
    nice -n 10 python benchmarks/bench_train_parts.py --algo sac-eil-gail --episodes 60 \\
        --reference /tmp/speed-ref --rounds 2

Each run is one ``cathlog train`` in a subprocess of its own (``PYTHONPATH`` set to the tree
it measures: this checkout, and with ``--reference PATH`` that one, in interleaved rounds so
that the machine's load drifts over both alike). The subprocess installs timers by wrapping
functions at run time (nothing in the library is timed permanently) and reports, per part,
the CPU time (``time.process_time``, user + sys of the training process) spent inside it:

* ``env step``: SB3's ``DummyVecEnv.step_wait``, everything below the learner: physics,
  rendering, perception, the expert's correction, recording, the copy of the infos;
* ``perception``: every ``vision.pose.estimate_pose`` call (the env's, the correction loop's
  and the expert's pose sources); ``render``: ``Camera.render``; ``expert correction``:
  ``ExpertInTheLoop._correct`` (its perception and renders included);
  ``recording``: the ``Recorder``'s writes in the training process (the writer process's
  CPU is in ``recorder process``); ``info deepcopy``: SB3's ``deepcopy`` of the infos;
* ``gradient step``: SB3's ``SAC.train`` / ``TD3.train`` (the learner's updates);
  ``discriminator``: ``GailTrainer.update``; ``action``: ``_sample_action``;
  ``checkpoints``: ``save_checkpoint``;
* ``start-up``: CPU from the process's start to ``learn()`` (imports, env and model build,
  expert data); ``imports``: to the end of the imports the run needs.

Parts nest (perception and render are inside the env step), so shares do not add up to 100 %;
each is a share of the whole process tree's CPU (``whole tree``: user + sys of the training
process and everything it waited for, the recorder's writer process included, as
``/usr/bin/time`` reports), per environment step (``summary.json``'s ``timesteps``).
Ratios are reference / current: above 1, the current tree is faster. The load average is
printed before and after: on a shared machine absolute times are noise, ratios measured side
by side are the figure.

GAIL variants need expert data: ``--expert-data DIR``, or a small dataset is recorded and
converted with this checkout first (6 demonstrator episodes, no frames) and used by both trees.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve()
CURRENT = HERE.parents[1]

PARTS = (
    "env step",
    "perception",
    "render",
    "expert correction",
    "recording",
    "info deepcopy",
    "gradient step",
    "discriminator",
    "action",
    "checkpoints",
)


def _cpu_self() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


# --- the child: one instrumented training run ------------------------------------------------


class _Timers:
    def __init__(self) -> None:
        self.cpu = dict.fromkeys(PARTS, 0.0)
        self.calls = dict.fromkeys(PARTS, 0)
        self._depth = dict.fromkeys(PARTS, 0)
        self.learn_cpu: float | None = None

    def wrap(self, part: str, fn):
        """``fn`` timed into ``part``; a call inside another of the same part counts once."""

        def timed(*args, **kwargs):
            if self._depth[part]:
                return fn(*args, **kwargs)
            self._depth[part] += 1
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu[part] += time.process_time() - start
                self.calls[part] += 1
                self._depth[part] -= 1

        timed.__wrapped__ = fn  # type: ignore[attr-defined]
        return timed

    def patch(self, owner, name: str, part: str) -> None:
        setattr(owner, name, self.wrap(part, getattr(owner, name)))


def _instrument(timers: _Timers) -> None:
    """Wrap the functions each part is made of (see the module docstring)."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.common.vec_env import dummy_vec_env

    import cathlog.control.eil as eil
    import cathlog.record.writer as writer
    import cathlog.sim.camera as camera
    import cathlog.train.checkpoint as checkpoint
    import cathlog.train.gail as gail
    import cathlog.train.run  # noqa: F401  (imports what a run imports)
    import cathlog.vision.pose as pose

    timers.patch(dummy_vec_env.DummyVecEnv, "step_wait", "env step")
    timers.patch(dummy_vec_env, "deepcopy", "info deepcopy")
    timers.patch(camera.Camera, "render", "render")
    timers.patch(eil.ExpertInTheLoop, "_correct", "expert correction")
    for name in dir(writer.Recorder):
        if name.startswith(("write_", "attach_")) or name == "end_episode":
            timers.patch(writer.Recorder, name, "recording")
    timers.patch(sb3.SAC, "train", "gradient step")
    timers.patch(sb3.TD3, "train", "gradient step")
    timers.patch(gail.GailTrainer, "update", "discriminator")
    timers.patch(OffPolicyAlgorithm, "_sample_action", "action")
    timers.patch(checkpoint, "save_checkpoint", "checkpoints")
    # estimate_pose is imported by name into the modules that call it: wrap every reference
    original = pose.estimate_pose
    timed = timers.wrap("perception", original)
    for module in list(sys.modules.values()):
        if getattr(module, "__name__", "").startswith("cathlog") and (
            getattr(module, "estimate_pose", None) is original
        ):
            module.estimate_pose = timed
    learn = OffPolicyAlgorithm.learn

    def learn_timed(self, *args, **kwargs):
        timers.learn_cpu = _cpu_self()
        return learn(self, *args, **kwargs)

    OffPolicyAlgorithm.learn = learn_timed


def child(args: argparse.Namespace) -> int:
    wall0 = time.monotonic()
    # every import a training run makes, before the timers go in
    import cathlog.cli
    import cathlog.control.pose_source
    import cathlog.train.learners
    import cathlog.vision.perception

    imports_cpu = _cpu_self()
    timers = _Timers()
    _instrument(timers)
    argv = [
        "train",
        "--algo",
        args.algo,
        "--episodes",
        str(args.episodes),
        "--seed",
        str(args.seed),
        "--out",
        args.out,
        "--overwrite",
        "--quiet",
    ]
    if args.expert_data:
        argv += ["--expert-data", args.expert_data]
    for assignment in args.set:
        argv += ["--set", assignment]
    code = cathlog.cli.main(argv)
    summary = json.loads((Path(args.out) / "summary.json").read_text())
    result = {
        "tree": str(Path(cathlog.cli.__file__).resolve().parents[1]),
        "code": code,
        "timesteps": summary["timesteps"],
        "success_rate": summary["success_rate"],
        "cpu_self": _cpu_self(),
        "cpu_children": _cpu_children(),
        "wall_s": time.monotonic() - wall0,
        "imports_cpu": imports_cpu,
        "startup_cpu": timers.learn_cpu,
        "parts": timers.cpu,
        "calls": timers.calls,
    }
    Path(args.result).write_text(json.dumps(result))
    return code


# --- the parent: rounds of runs, side by side -------------------------------------------------


def _run(tree: Path, args: argparse.Namespace, work: Path, tag: str) -> dict:
    result = work / f"{tag}.json"
    cmd = [
        sys.executable,
        str(HERE),
        "--child",
        "--algo",
        args.algo,
        "--episodes",
        str(args.episodes),
        "--seed",
        str(args.seed),
        "--out",
        str(work / tag),
        "--result",
        str(result),
    ]
    if args.expert_data:
        cmd += ["--expert-data", args.expert_data]
    for assignment in args.set:
        cmd += ["--set", assignment]
    env = {**os.environ, "PYTHONPATH": str(tree), "HF_HUB_OFFLINE": "1"}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    before = _cpu_children()
    wall0 = time.monotonic()
    subprocess.run(cmd, env=env, check=True, cwd=str(tree), timeout=args.timeout)
    out = json.loads(result.read_text())
    out["tree_cpu"] = _cpu_children() - before
    out["tree_wall"] = time.monotonic() - wall0
    if Path(out["tree"]) != tree.resolve():
        raise SystemExit(f"the run imported cathlog from {out['tree']}, not {tree}")
    return out


def _expert_data(work: Path) -> str:
    """A small expert dataset made with this checkout (both trees read the same one)."""
    env = {**os.environ, "PYTHONPATH": str(CURRENT), "HF_HUB_OFFLINE": "1"}
    cli = [sys.executable, "-m", "cathlog.cli"]
    rec, ds = work / "expert", work / "expert-ds"
    subprocess.run(
        [
            *cli,
            *("record", "--policy", "expert", "--episodes", "6", "--frames", "none"),
            *("--frame-every", "0", "--out", str(rec), "--overwrite"),
        ],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    subprocess.run(
        [*cli, "convert", str(rec), "--out", str(ds), "--images", "none", "--quiet"],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return str(ds)


def _per_step(run: dict) -> dict[str, float]:
    """ms of CPU per env step for each row of the table."""
    n = max(1, run["timesteps"])
    rows = {
        "whole tree": run["tree_cpu"],
        "training process": run["cpu_self"],
        "recorder process": run["cpu_children"],
        "start-up": run["startup_cpu"] or 0.0,
        "imports": run["imports_cpu"],
        "learn loop": run["cpu_self"] - (run["startup_cpu"] or 0.0),
        **run["parts"],
        "wall": run["tree_wall"],
    }
    return {k: 1e3 * v / n for k, v in rows.items()}


def _median_rows(runs: list[dict]) -> dict[str, float]:
    rows = [_per_step(r) for r in runs]
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def parent(args: argparse.Namespace) -> int:
    work = Path(args.work or tempfile.mkdtemp(prefix="bench-train-parts-"))
    work.mkdir(parents=True, exist_ok=True)
    if "gail" in args.algo and not args.expert_data:
        args.expert_data = _expert_data(work)
    trees = {"current": CURRENT}
    if args.reference:
        trees["reference"] = Path(args.reference).resolve()
    print(f"{args.algo}, {args.episodes} episodes, seed {args.seed}; {_load()}", flush=True)
    runs: dict[str, list[dict]] = {name: [] for name in trees}
    for r in range(args.rounds):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]
        for name in order:
            run = _run(trees[name], args, work, f"{name}-{r}")
            runs[name].append(run)
            print(
                f"  round {r} {name}: {run['timesteps']} steps, "
                f"{1e3 * run['tree_cpu'] / run['timesteps']:.1f} ms CPU/step, "
                f"{run['tree_wall']:.1f} s wall, success {run['success_rate']:.1%}",
                flush=True,
            )
    table = {name: _median_rows(rs) for name, rs in runs.items()}
    cur = table["current"]
    total = cur["whole tree"]
    head = f"{'part (ms CPU per env step)':28s} {'current':>9s} {'share':>6s}"
    ref = table.get("reference")
    if ref:
        head += f" {'reference':>10s} {'share':>6s} {'ref/cur':>8s}"
    print(head)
    for key in cur:
        line = f"{key:28s} {cur[key]:9.2f} {_share(cur[key], total, key)}"
        if ref:
            ratio = ref[key] / cur[key] if cur[key] > 0 else float("nan")
            line += f" {ref[key]:10.2f} {_share(ref[key], ref['whole tree'], key)} {ratio:8.2f}"
        print(line)
    steps = {name: [r["timesteps"] for r in rs] for name, rs in runs.items()}
    print(f"env steps per run: {steps}; {_load()}")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs, "table": table}, indent=1))
    return 0


def _share(value: float, total: float, key: str) -> str:
    return f"{'':>6s}" if key == "wall" else f"{100 * value / total:5.1f}%"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", default="sac")
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--seed", type=int, default=1000, help="a tuning seed (>= 1000)")
    p.add_argument("--reference", default="", help="a checkout to time beside this one")
    p.add_argument("--rounds", type=int, default=1, help="runs per tree, interleaved")
    p.add_argument("--expert-data", default="", help="LeRobot dataset (GAIL variants)")
    p.add_argument("--set", action="append", default=[], help="TrainConfig NAME=VALUE")
    p.add_argument("--work", default="", help="folder for the runs (default: a temp folder)")
    p.add_argument("--json", default="", help="also write every run's figures here")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds per run")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", default="", help=argparse.SUPPRESS)
    p.add_argument("--result", default="", help=argparse.SUPPRESS)
    args = p.parse_args()
    return child(args) if args.child else parent(args)


if __name__ == "__main__":
    sys.exit(main())
