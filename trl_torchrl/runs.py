"""The run directory: its files, their formats, the skip / resume / refuse policy, and lookups over many runs.

    <runs_dir>/<task>[-<version>]_<algo>_<scratch | tl-<source>[-init]>_seed<seed>/   (version: v2; none for v0)
        run.json            status (running / finished), task, algo, seed, transfer record, the resolved config,
                            the platform (`platform_record`: runs agree bit for bit only where it does)
        config.yaml         the resolved config, for people
        episodes.csv        one row per finished training episode (EPISODE_FIELDS)
        eval.json           the final greedy evaluation
        eval_highway.json   optional: the final network evaluated again in highway-env (CROSSEVAL_FILE)
        checkpoints/last.pt everything needed to resume;  checkpoints/best.pt  the best evaluated network
        logs/               the logger's files (csv: scalars and videos; tensorboard: the event file)
        wandb/              with logger=wandb: W&B's own run directory (offline-run-*: `wandb sync` it later)
        .hydra/<time>/      Hydra's: the composed config and the overrides of each command that used the directory
    <runs_dir>/<stem>_seeds<first>-<last>/.hydra/   for train.seeds=[...]: the job's own directory, which holds
                        Hydra's files only; each member writes a run directory of the name above, beside it

A run's summary (what a committed study keeps: no checkpoints) holds run.json, the eval files and episodes.csv.gz.

The formats are defined here, and the trainer, the expert lookup and evaluation go through these helpers; some
readers open the files themselves (report/runs.py, apps/reproduce.py's summaries, benchmarks/ceiling.py,
learning.py, train_cost.py and crosseval_bias.py), so a format change must be followed there too.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import shutil
import sys
from importlib import metadata
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf

from trl_torchrl import checkpoint
from trl_torchrl.config import ConfigError, _schema
from trl_torchrl.modules import net_config

EPISODE_FIELDS = ["episode", "frames", "return", "length", "distance", "speed", "crashed", "arrived", "success",
                  "epsilon", "p_expert", "frac_expert", "frac_random", "frac_student", "td_loss", "max_q",
                  "wall_time"]


class ExpertError(RuntimeError):
    """No usable expert, reported in one line that names the fix."""


# -- names ----------------------------------------------------------------------------------------------------
def run_name(cfg: Any, seed: int | None = None) -> str:
    """A run's directory name from its config: `run_name` when set, else
    `<task>[-<version>]_<algo>_<scratch | tl-<source>[-init]>_seed<seed>`, the version only where it is not the
    paper's v0 (so a v2 run never meets a v0 run's directory). `seed`: member `seed` of a K-member job, named as a
    single run with that seed is (`<run_name>_seed<seed>` when run_name is set)."""
    if cfg.run_name:
        return cfg.run_name if seed is None else f"{cfg.run_name}_seed{seed}"
    t = cfg.transfer
    if t.source is None and t.checkpoint is None:
        tag = "scratch"
    else:
        tag = f"tl-{t.source or 'checkpoint'}" + ("-init" if t.init == "expert" else "")
    where = cfg.task.name if cfg.env.version == "v0" else f"{cfg.task.name}-{cfg.env.version}"
    return f"{where}_{cfg.algo.name}_{tag}_seed{cfg.seed if seed is None else seed}"


def job_run_name(cfg: Any) -> str:
    """The Hydra job directory's name (the `trl_run_name` resolver of conf/config.yaml): a single run's, or for
    `train.seeds` the members' common stem + `_seeds<first>-<last>` (the members' own directories are its
    siblings)."""
    seeds = list(cfg.train.seeds or [])
    if not seeds:
        return run_name(cfg)
    stem = cfg.run_name or run_name(cfg, 0).rsplit("_seed", 1)[0]
    return f"{stem}_seeds{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"{stem}_seeds{seeds[0]}"


def experiment_dir(name: str, scale: float) -> str:
    """Where an experiment's sweep writes its runs: scaled-down sweeps get their own directory, so a quick look is
    never mistaken for (or skipped as) the full-budget run."""
    return name if scale == 1 else f"{name}_scale{scale:g}"


def scaled(n: int, scale: float) -> int:
    """An experiment's budget `n` times `experiment.scale`, at least 1."""
    return max(1, round(n * scale))


def register_resolvers() -> None:
    OmegaConf.register_new_resolver("trl_run_name", lambda *, _root_: job_run_name(_root_), replace=True)
    OmegaConf.register_new_resolver("trl_scaled", scaled, replace=True)
    OmegaConf.register_new_resolver("trl_experiment_dir", experiment_dir, replace=True)


# -- files ----------------------------------------------------------------------------------------------------
def write_json(path: Path, payload: dict | list) -> None:
    """Atomically: a reader never sees half a file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2, sort_keys=True))
    tmp.replace(path)


class EpisodeLog:
    """episodes.csv: one row per finished training episode (kept in step with the checkpoint on resume)."""

    def __init__(self, path: Path, keep_until: int | None) -> None:
        self.path = path
        rows = []
        if keep_until is not None and path.exists():
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["episode"]) <= keep_until]
        self._f = path.open("w", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=EPISODE_FIELDS)
        self._w.writeheader()
        self._w.writerows(rows)
        self._f.flush()

    def write(self, row: dict[str, Any]) -> None:
        self._w.writerow(row)
        self._f.flush()

    def close(self) -> None:
        self._f.close()


# conf/recipe/: the settings that tell the recipes apart (encoder, the clock, time-outs in the TD target)
RECIPES = {"attention": ("attention", True, False), "paper": ("mlp", False, True)}


def recipe_of(config: dict[str, Any]) -> str:
    """The recipe (conf/recipe/) a run's resolved config was made with: "attention" (the default: attention encoder,
    the clock observed, no bootstrap at time-outs), "paper" (the paper's MLP agent as stated), or "custom" where it
    matches none (a config without these keys included)."""
    algo, env = config.get("algo", {}), config.get("env", {})
    key = (algo.get("encoder"), env.get("time_feature"), algo.get("bootstrap_timeouts"))
    return next((name for name, settings in RECIPES.items() if settings == key), "custom")


def read_run(run_dir: Path) -> dict[str, Any] | None:
    try:
        return json.loads((Path(run_dir) / "run.json").read_text())
    except (OSError, ValueError):
        return None


def read_episodes(run_dir: Path):
    """episodes.csv as a DataFrame, or a summary's episodes.csv.gz where the run directory is a summary."""
    import pandas as pd

    path = Path(run_dir) / "episodes.csv"
    return pd.read_csv(path if path.is_file() or not path.with_suffix(".csv.gz").is_file() else
                       path.with_suffix(".csv.gz"))


def read_eval(run_dir: Path) -> dict[str, Any]:
    return json.loads((Path(run_dir) / "eval.json").read_text())


# A run's final network evaluated again in highway-env (the reference), beside a batched-backend eval.json: the
# same metrics and fields as eval.json, with eval_backend "highway".
CROSSEVAL_FILE = "eval_highway.json"


def read_crosseval(run_dir: Path) -> dict[str, Any] | None:
    """The run's highway-env cross-evaluation (CROSSEVAL_FILE), or None where it has none."""
    try:
        return json.loads((Path(run_dir) / CROSSEVAL_FILE).read_text())
    except (OSError, ValueError):
        return None


def write_crosseval(run_dir: Path, metrics: dict[str, Any]) -> Path:
    path = Path(run_dir) / CROSSEVAL_FILE
    write_json(path, metrics)
    return path


def is_finished(run_dir: Path) -> bool:
    return (read_run(run_dir) or {}).get("status") == "finished"


def remove_refused(path: Path) -> None:
    """Remove a run directory that a command refused before its run started made, so that a typo leaves no empty
    run behind: one that holds empty folders (a logger's) and at most one record of Hydra's (.hydra/<time>/, that
    command's; a member's directory has none). A directory with anything more (an earlier command's record, a run)
    stays as it is."""
    path = Path(path)
    if path.is_symlink() or not path.is_dir():
        return  # a link is the user's: what it points to is not this command's to remove
    records = list((path / ".hydra").iterdir()) if (path / ".hydra").is_dir() else []
    others = [p for p in path.iterdir() if p.name != ".hydra"]
    if len(records) <= 1 and all(p.is_dir() and not any(p.iterdir()) for p in others):
        shutil.rmtree(path, ignore_errors=True)  # from an error's handler: its own failure would hide the error


class RunDir:
    """One run's directory, as the trainer writes it."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.last = self.path / "checkpoints" / "last.pt"
        self.best = self.path / "checkpoints" / "best.pt"
        self.last_next = self.path / "checkpoints" / "last.next.pt"  # a group checkpoint's first phase (write_group)

    @property
    def name(self) -> str:
        return self.path.name

    def start(self, cfg, meta: dict[str, Any], keep_episodes: int | None) -> EpisodeLog:
        """Write run.json (running) and config.yaml; open episodes.csv, keeping the rows up to `keep_episodes`. A
        resumed run keeps the `platform` it started on, and records another one it resumes on as `platform_resumed`
        (`meta` is updated, for `finish`)."""
        self.path.mkdir(parents=True, exist_ok=True)
        started_on = (read_run(self.path) or {}).get("platform") if keep_episodes is not None else None
        if started_on and started_on != meta.get("platform"):
            meta["platform_resumed"], meta["platform"] = meta.get("platform"), started_on
        write_json(self.path / "run.json", {"status": "running", **meta})
        (self.path / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
        return EpisodeLog(self.path / "episodes.csv", keep_episodes)

    def finish(self, meta: dict[str, Any], final: dict[str, Any], counters: dict[str, Any]) -> None:
        write_json(self.path / "eval.json", final)
        write_json(self.path / "run.json", {**meta, "status": "finished",
                                            "finished_at": datetime.now(timezone.utc).isoformat(),
                                            "episodes": counters["episodes"], "frames": counters["frames"]})


PACKAGES = ("torch", "torchrl", "tensordict", "numpy", "numba", "highway-env", "gymnasium")


def platform_record() -> dict[str, Any]:
    """The machine and the package versions a run's arithmetic depends on: the same code and seed give the same run
    bit for bit only on the same CPU capability (the kernels torch picks) and versions."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"machine": platform.machine(), "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "python": platform.python_version(), "packages": versions}


# -- the policy: skip, resume, refuse ---------------------------------------------------------------------------
def differing_settings(saved: dict[str, Any], now: dict[str, Any], budget: bool = True) -> list[str]:
    """The settings, as dotted keys with both values ("algo.lr: 0.0005 in the run, 0.001 now"), in which `now`
    describes another run than the `saved` config of a run directory.

    A run is its task, algo, env, seed, transfer and (unless resuming) budget; where it looked up its expert, how
    often it logs or evaluates and which other seeds shared its process do not count. A key the saved config lacks
    (a field added to the schema since) counts as its schema default, so runs stay valid across versions while a
    new setting away from its default still makes another run."""
    keys = ["task", "algo", "env", "seed", "transfer"] + (["train"] if budget else [])
    ignore = {"transfer": {"experts_dir", "zoo"}, "train": set(now.get("train", {})) - {"episodes", "frames"},
              "algo": {"compile"}}
    schema = _schema()  # an OmegaConf node, which OmegaConf.select walks
    found: list[str] = []

    def compare(old: Any, new: Any, path: str, skip: set = frozenset()) -> None:
        if isinstance(old, dict) and isinstance(new, dict):
            for k, v in old.items():
                if k not in skip and k in new:
                    compare(v, new[k], f"{path}.{k}")
            for k in new:  # a key the saved config lacks stands for its schema default (a setting added since)
                default = OmegaConf.select(schema, f"{path}.{k}", default=_ABSENT) if k not in old else _ABSENT
                if k not in skip and default is not _ABSENT:
                    compare(_plain(default), new[k], f"{path}.{k}")
        elif old != new:
            found.append(f"{path}: {old} in the run, {new} now")

    for k in keys:
        if k in saved:
            compare(saved[k], now.get(k), k, ignore.get(k, set()))
    return found


_ABSENT = object()


def _plain(value: Any) -> Any:
    return OmegaConf.to_container(value) if OmegaConf.is_config(value) else value


@dataclass
class Plan:
    """What to do with a run directory: "skip" (finished: its eval), "resume" (from `ckpt`) or "start"."""
    action: str
    ckpt: dict[str, Any] | None = None
    eval: dict[str, Any] | None = None


def budget_reached(train: Mapping[str, Any], counters: Mapping[str, Any]) -> bool:
    """Whether a run's `counters` have reached the budget of its `train` config: `frames` when set, else `episodes`."""
    return counters["frames"] >= train["frames"] if train["frames"] > 0 else counters["episodes"] >= train["episodes"]


def plan(run: RunDir, now: dict[str, Any], resume: bool, in_sweep: bool, map_location: Any = "cpu") -> Plan:
    """The policy for a run directory, given the resolved config `now`: a finished run with the same settings is
    skipped, also when asked to resume (`resume`) within the budget it has done, while a larger budget continues
    it; a stopped one resumes when asked or when part of a sweep; anything else already there is never overwritten
    (ConfigError naming the fix)."""
    meta = read_run(run.path)
    finished = meta and meta.get("status") == "finished"
    if resume and not run.last.is_file():
        if (run.path / "episodes.csv").exists() and not finished:  # stopped (Ctrl-C, a crash) before last.pt
            print(f"{run.path} stopped before its first checkpoint: starting it again")
            return Plan("start")
        if in_sweep and not meta and not (run.path / "episodes.csv").exists():
            # a sweep that continues its runs may also add new ones: those start
            print(f"{run.path} holds no run yet: starting it")
            return Plan("start")
        raise ConfigError(f"train.resume=true but {run.last} does not exist: drop train.resume to start this run")
    if finished:
        done = {k: meta.get(k, -1) for k in ("episodes", "frames")}  # -1: a run.json without them
        differ = differing_settings(meta["config"], now)
        if not all(d.startswith("train.") for d in differ):  # more than its budget: another run, resumed or not
            raise ConfigError(f"{run.path} holds a finished run with other settings ({'; '.join(differ)}): use "
                              "run_name=<new name> or another runs_dir for this one")
        if resume and budget_reached(now["train"], done):
            print(f"{run.path} already finished (see its eval.json) with train.episodes / train.frames reached: "
                  "skipping; raise the budget to continue it")
            return Plan("skip", eval=read_eval(run.path))
        if not resume:
            if differ and budget_reached(now["train"], done):
                raise ConfigError(f"{run.path} holds a finished run that trained past this budget "
                                  f"({'; '.join(differ)}): use run_name=<new name> for a run of this budget")
            if differ:
                raise ConfigError(f"{run.path} holds a finished run with another budget ({'; '.join(differ)}): "
                                  "pass train.resume=true to continue it to this budget, or use run_name=<new name> "
                                  "for another run")
            # a sweep run again skips what it has done; a single command asked for that run, and may want another
            print(f"{run.path} already finished (see its eval.json): skipping"
                  + ("" if in_sweep else "; use run_name=<new name> for another run"))
            return Plan("skip", eval=read_eval(run.path))
    resume = resume or (in_sweep and run.last.is_file())
    if not resume and (run.last.exists() or (run.path / "episodes.csv").exists()):
        if not in_sweep:
            raise ConfigError(f"run directory {run.path} already holds a run: pass train.resume=true to continue it, "
                              "or run_name=<new name> to start another")
        print(f"{run.path} stopped before its first checkpoint: starting it again")
    if not resume:
        return Plan("start")
    ckpt = checkpoint.load(run.last, map_location=map_location)
    differ = differing_settings(ckpt["config"], now, budget=False)
    if differ:
        raise ConfigError(f"cannot resume {run.path}: its settings differ from the ones given now "
                          f"({'; '.join(differ)}); resume with the original settings or start a new run_name")
    print(f"{run.path} " + (f"finished at episode {ckpt['counters']['episodes']}: continuing it to this budget"
                            if finished else f"stopped at episode {ckpt['counters']['episodes']}: resuming it"))
    was, goes_on = ((c.get("logger") or {}).get("backend") for c in (ckpt["config"], now))
    if was and goes_on and was != goes_on:  # allowed (not a setting of the run), but its curves split in two
        print(f"note: {run.path} logged with logger={was} up to episode {ckpt['counters']['episodes']} and goes on "
              f"with logger={goes_on}: its earlier steps stay in {was}'s files only")
    kernels_warning(run, meta)
    return Plan("resume", ckpt=ckpt)


_kernels_warned: set[tuple[str, str]] = set()


def kernels_warning(run: RunDir, meta: dict[str, Any] | None) -> None:
    """One line when a run resumes on other CPU kernels than it trained with: it goes on, but no longer as the
    uninterrupted run would (torch's AVX2 and AVX-512 kernels round differently)."""
    was = ((meta or {}).get("platform") or {}).get("cpu_capability")
    now = torch.backends.cpu.get_cpu_capability()
    if was and was != now and (was, now) not in _kernels_warned:  # once per process, not once per member
        _kernels_warned.add((was, now))
        print(f"warning: {run.path} trained with torch's {was} kernels and resumes with {now}: it will not replay "
              f"bit for bit; set ATEN_CPU_CAPABILITY={was.lower()} to resume on the same kernels", file=sys.stderr)


def write_group(runs: list[RunDir], payloads: Iterable[dict[str, Any]]) -> None:
    """The last.pt of K members written as one checkpoint: every member's payload to its last.next.pt first, then
    the renames. A kill during the first phase leaves every last.pt at the previous point; one during the renames
    leaves each member with the new point in last.pt or last.next.pt (`common_resume_point` finds it)."""
    for run, payload in zip(runs, payloads):
        checkpoint.save(run.last_next, payload)
    for run in runs:
        os.replace(run.last_next, run.last)


def common_resume_point(runs: list[RunDir], ckpts: list[dict[str, Any] | None], map_location: Any = "cpu"
                        ) -> list[dict[str, Any] | None]:
    """The checkpoints K members resume from together (None: start afresh): their last.pt where all stopped at
    one step count, else each member's checkpoint (last.pt or last.next.pt) at the newest step count all of them
    hold. ConfigError, naming the fix, where they hold none in common."""
    def frames(c: dict[str, Any] | None) -> int:
        return c["counters"]["frames"] if c else 0

    if len({frames(c) for c in ckpts}) > 1:
        options = []
        for run, c in zip(runs, ckpts):
            held = {frames(c): c}
            if run.last_next.is_file():
                nxt = checkpoint.load(run.last_next, map_location=map_location)
                held.setdefault(frames(nxt), nxt)
            options.append(held)
        common = set.intersection(*(set(o) for o in options))
        if not common:
            raise ConfigError(f"the members {', '.join(r.name for r in runs)} stopped at different points "
                              f"({sorted({frames(c) for c in ckpts})} steps): resume each group of seeds with its "
                              "own train.seeds")
        point = max(common)
        for run, c, held in zip(runs, ckpts, options):
            if frames(c) != point:  # the renames the stop cut short
                os.replace(run.last_next, run.last)
        ckpts = [held[point] for held in options]
        print(f"a stop fell between the members' checkpoint writes: all {len(runs)} resume from step {point}")
    for run in runs:
        run.last_next.unlink(missing_ok=True)  # a first phase that never finished
    return ckpts


def resumed_stream_seed(seed: int, episodes: int) -> int:
    """The scene stream of a resumed parallel run: fresh scenes, reproducible from the seed and the resume point."""
    return int(np.random.SeedSequence([seed, episodes]).generate_state(1)[0])


# -- lookups over many runs ---------------------------------------------------------------------------------------
def run_files(runs_dir: Path) -> list[Path]:
    """Every `run.json` under `runs_dir`, sorted, following symbolic links to run directories (`Path.glob("**")`
    does not before Python 3.13), so a comparison can link runs from several sweeps into one directory."""
    found = []
    for parent, _dirs, files in os.walk(runs_dir, followlinks=True):
        if "run.json" in files:
            found.append(Path(parent) / "run.json")
    return sorted(found)


def finished_runs(runs_dir: Path) -> list[tuple[Path, dict[str, Any]]]:
    """(directory, run.json) of every finished run under `runs_dir`."""
    out = []
    for meta_path in run_files(Path(runs_dir)):
        meta = read_run(meta_path.parent)
        if meta and meta.get("status") == "finished":
            out.append((meta_path.parent, meta))
    return out


# The env settings that shape what a network sees and how it acts: an expert that differs in one learned in another
# observation or action space than the student's, and cannot be its warm start.
OBSERVATION_KEYS = ("action", "relative", "see_behind", "time_feature", "velocity_change", "extra")


def observation_of(env_cfg: dict[str, Any]) -> dict[str, Any]:
    """`OBSERVATION_KEYS` of an env config (a key the config predates: its schema default)."""
    defaults = _schema().env
    return {k: _plain(env_cfg.get(k, defaults[k])) for k in OBSERVATION_KEYS}


def find_expert(runs_dir: str | Path, source: str, algo: str, seed: int | None = None, version: str | None = None,
                like: dict[str, Any] | None = None) -> Path:
    """The best checkpoint of the finished from-scratch run of `source` with `algo` (on intersection `version`, if
    given) under `runs_dir`: of those, one like the student `like` (its config: the same `net_config` and
    `observation_of`; another recipe's expert cannot be its warm start), then the one with `seed` (so a sweep over
    seeds pairs expert and student seeds), then the newest."""
    runs_dir = Path(runs_dir)
    shape = None if like is None else (net_config(like["algo"]), observation_of(like["env"]))
    candidates = []
    for run_dir, meta in finished_runs(runs_dir):
        scratch = not meta.get("transfer", {}).get("source")
        config = meta.get("config", {})
        same_env = version is None or config.get("env", {}).get("version", "v0") == version
        if meta.get("task") == source and meta.get("algo") == algo and scratch and same_env:
            best = run_dir / "checkpoints" / "best.pt"
            if best.is_file():
                alike = shape is None or (net_config(config.get("algo", {"name": algo})),
                                          observation_of(config.get("env", {}))) == shape
                candidates.append((alike, meta.get("seed") == seed, meta.get("finished_at", ""), str(best)))
    if not candidates:
        raise ExpertError(
            f"no finished {algo} run of task {source!r}{'' if version in (None, 'v0') else f' ({version})'} under "
            f"{runs_dir}/: train the expert there first "
            f"(`python -m trl_torchrl.train task={source} algo={algo} runs_dir={runs_dir}`; for an experiment's "
            "transfer runs, `-m +experiment=paper_training` at the same experiment.scale), "
            "or name one with transfer.checkpoint=<path>"
        )
    return Path(max(candidates)[-1])
