"""Mutation testing of deployjax's physics and statistics and optimize's margins.

A mutant is the code with one small deliberate bug (one operator, one constant, one
condition); the suite *kills* it when a test fails. This runs cosmic-ray over the
modules of ``benchmarks/mutation.toml``, each group against the tests that cover
it, and reports the kill rate by module. Not part of the suite or CI: every mutant
changes the source, so the programs it runs are traced and compiled again (a
killed mutant takes 10-60 s, a surviving one its group's whole test run). Run it
before a release; docs/mutation.md keeps the figures and the survivors' reasons.

From the repository root::

    pip install -e ".[test,mutation]"
    python benchmarks/mutation.py run                     # every group, every mutant (hours)
    python benchmarks/mutation.py run --group snatch      # one group (repeatable)
    python benchmarks/mutation.py run --sample 0.1 --seed 0   # a stratified sample
    python benchmarks/mutation.py report [--json FILE]    # the table, the survivors
    python benchmarks/mutation.py list                    # groups and mutant counts

Why cosmic-ray: every mutant runs in a fresh test process with the mutated file on
disk, so JAX, its compilation threads and deployjax's store (keyed by the
packages' source) see exactly the mutant. mutmut 3 runs each mutant in a forked
child of one process that has already started JAX (fork after XLA's threads
exist can deadlock) and switches mutants at call time, after JAX has traced and
cached the unmutated function.

Work goes in ``.mutation/`` (ignored by git; ``--workdir``): a copy of the
repository per group (the working tree's own files are never mutated), the
cosmic-ray session (``session.sqlite``: ``run`` again goes on where it stopped) and
a compilation cache that the group's mutants share (JAX keys executables by the
program, deployjax's store by the source: an unmutated program is reused, a
mutated one never is, and the files a mutant adds are removed after it).

A surviving mutant is either killed by a new test or shown to be equivalent (no
result can change): ``benchmarks/mutation_equivalent.toml`` lists those, each with
its reason, matched by module, operator and source line. The kill rate is killed
over run mutants less the equivalent ones.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import shlex
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CONFIG = HERE / "mutation.toml"
EQUIVALENT = HERE / "mutation_equivalent.toml"
WORKDIR = ROOT / ".mutation"

#: A line with this comment is not mutated (cosmic-ray's pragma filter).
PRAGMA = "pragma: no mutate"


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def load_config(path: Path = CONFIG) -> dict:
    with open(path, "rb") as handle:
        config = tomllib.load(handle)
    names = [group["name"] for group in config["group"]]
    if len(set(names)) != len(names):
        raise SystemExit(f"{path}: two groups have the same name")
    return config


def _copy_repository(target: Path) -> None:
    """The repository's tracked and untracked-but-not-ignored files, copied into
    ``target`` (replacing what was there)."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout.split(b"\0")
    if target.exists():
        shutil.rmtree(target)
    for name in filter(None, listed):
        source = ROOT / os.fsdecode(name)
        if not source.is_file():
            continue
        destination = target / os.fsdecode(name)
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, destination)


def _test_command(group: dict, config: dict) -> str:
    """What cosmic-ray runs for each mutant: this script's ``test`` step."""
    return shlex.join(
        [
            sys.executable,
            str(Path(__file__).resolve()),
            "--config",
            str(config["_path"]),
            "--workdir",
            str(config["_workdir"]),
            "test",
            "--group",
            group["name"],
        ]
    )


def _pytest_arguments(group: dict) -> list[str]:
    return [
        "-m",
        "pytest",
        "-x",
        "-q",
        "-p",
        "no:cacheprovider",
        "-p",
        "no:xdist",
        "-o",
        "addopts=",
        *group["tests"],
    ]


def _environment(group_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(group_dir / "src")
    env["DEPLOYJAX_CACHE_DIR"] = str(group_dir / "cache")
    # The runtime type checks are not what is measured here (17 % of the time).
    env["DEPLOYJAX_TYPECHECK"] = "0"
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    # The group's tests in the order it names them, fastest first (the suite runs
    # its slowest modules first: tests/conftest.py).
    env["DEPLOYJAX_TEST_ORDER"] = "given"
    return env


def command_test(args) -> int:
    """One mutant's tests (run by cosmic-ray in the group's copy, with the mutant on
    disk): pytest on the group's tests, then the cache files it added are removed
    (a mutated program is never used again)."""
    config = _load(args)
    group = _group(config, args.group)
    group_dir = _group_dir(args, group)
    cache = group_dir / "cache"
    before = (
        {path for path in cache.rglob("*") if path.is_file()}
        if cache.exists()
        else set()
    )
    try:
        done = subprocess.run(
            [sys.executable, *_pytest_arguments(group)],
            cwd=group_dir / "src",
            env=_environment(group_dir),
        )
    finally:
        for path in cache.rglob("*") if cache.exists() else ():
            if path.is_file() and path not in before:
                path.unlink(missing_ok=True)
    return done.returncode


def _group(config: dict, name: str) -> dict:
    for group in config["group"]:
        if group["name"] == name:
            return group
    known = ", ".join(repr(g["name"]) for g in config["group"])
    raise SystemExit(f"--group: no group {name!r} (groups: {known})")


def _group_dir(args, group: dict) -> Path:
    return Path(args.workdir).resolve() / _slug(group["name"])


def _load(args) -> dict:
    path = Path(args.config).resolve()
    config = load_config(path)
    config["_path"] = path
    config["_workdir"] = Path(args.workdir).resolve()
    return config


def _cosmic_ray_config(group: dict, config: dict) -> str:
    lines = [
        "[cosmic-ray]",
        f"module-path = {json.dumps(group['modules'])}",
        f"timeout = {float(config.get('timeout', 900))}",
        "excluded-modules = []",
        f"test-command = {json.dumps(_test_command(group, config))}",
        "[cosmic-ray.distributor]",
        'name = "local"',
    ]
    return "\n".join(lines) + "\n"


def _kept(pattern: re.Pattern, operator: str, line: str) -> bool:
    """Whether a mutant is planted: a kept operator, not on a line with the pragma,
    and not a signature's ``*`` or ``/`` marker (cosmic-ray reads the keyword-only
    ``*`` of ``def f(a, *, b)`` as a multiplication: no result can change)."""
    if not pattern.match(operator) or PRAGMA in line:
        return False
    signature = line.lstrip().startswith(("def ", "async def "))
    return not (signature and operator.startswith("core/ReplaceBinaryOperator_"))


def _kept_pattern(config: dict) -> re.Pattern:
    return re.compile("|".join(f"(?:{pattern})$" for pattern in config["operators"]))


def _select(
    session: Path, config: dict, sample: float | None, seed: int
) -> tuple[int, int]:
    """Mark as skipped the mutants of operators not kept, of lines with the pragma,
    and (with ``sample``) those outside a sample stratified by module. Returns
    (kept, to run)."""
    from cosmic_ray.work_db import WorkDB
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    kept = _kept_pattern(config)
    db = WorkDB(str(session), WorkDB.Mode.open)
    try:
        by_module: dict[str, list[str]] = {}
        skipped: list[str] = []
        sources: dict[Path, list[str]] = {}
        for item in db.pending_work_items:
            (mutation,) = item.mutations
            path = session.parent / "src" / mutation.module_path
            lines = sources.setdefault(path, path.read_text().splitlines())
            line = lines[mutation.start_pos[0] - 1]
            if not _kept(kept, mutation.operator_name, line):
                skipped.append(item.job_id)
            else:
                by_module.setdefault(str(mutation.module_path), []).append(item.job_id)
        if skipped:
            db.set_multiple_results(
                skipped,
                WorkResult(
                    output="operator not kept", worker_outcome=WorkerOutcome.SKIPPED
                ),
            )
        total = sum(len(ids) for ids in by_module.values())
        if sample is None:
            return total, total
        generator = random.Random(seed)
        outside: list[str] = []
        chosen = 0
        for module in sorted(by_module):
            ids = sorted(by_module[module])
            size = max(1, math.ceil(sample * len(ids)))
            picked = set(generator.sample(ids, size))
            chosen += size
            outside += [job for job in ids if job not in picked]
        if outside:
            db.set_multiple_results(
                outside,
                WorkResult(output="not sampled", worker_outcome=WorkerOutcome.SKIPPED),
            )
        return total, chosen
    finally:
        db.close()


def _retest(group_dir: Path, group: dict, config: dict) -> bool:
    """Prepare a session to test its surviving mutants again with today's tests:
    the copy's tests are replaced by the working tree's, and the results of the
    survivors (but those judged equivalent) are forgotten. Refused when a mutated
    module has changed (its mutants would not be the same: start again with
    ``--fresh``)."""
    import sqlite3

    for module in group["modules"]:
        kept = group_dir / "pristine" / module
        if (ROOT / module).read_bytes() != kept.read_bytes():
            print(f"   {module} changed since this session began: run it with --fresh")
            return False
    shutil.rmtree(group_dir / "src" / "tests")
    shutil.copytree(
        ROOT / "tests",
        group_dir / "src" / "tests",
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    report = collect(
        group_dir.parent, {"operators": config["operators"], "group": [group]}
    )
    again = sorted(survivor["job_id"] for survivor in report["survivors"])
    connection = sqlite3.connect(group_dir / "session.sqlite")
    with connection:
        connection.executemany(
            "DELETE FROM work_results WHERE job_id = ?", [(job,) for job in again]
        )
    connection.close()
    print(
        f"   {len(again)} surviving mutants to test again with today's tests",
        flush=True,
    )
    return True


def _pending(session: Path) -> int:
    from cosmic_ray.work_db import WorkDB

    db = WorkDB(str(session), WorkDB.Mode.open)
    try:
        return sum(1 for _ in db.pending_work_items)
    finally:
        db.close()


def command_run(args) -> int:
    config = _load(args)
    groups = (
        [_group(config, name) for name in args.group] if args.group else config["group"]
    )
    for group in groups:
        group_dir = _group_dir(args, group)
        session = group_dir / "session.sqlite"
        fresh = args.fresh or not session.exists()
        print(f"== {group['name']}: {', '.join(group['modules'])}", flush=True)
        if args.retest and not fresh:
            if not _retest(group_dir, group, config):
                return 1
        if fresh:
            group_dir.mkdir(parents=True, exist_ok=True)
            session.unlink(missing_ok=True)
            _copy_repository(group_dir / "src")
            # The unmutated modules, put back before a run goes on (a run that was
            # killed leaves its last mutant on disk).
            for module in group["modules"]:
                pristine = group_dir / "pristine" / module
                pristine.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(group_dir / "src" / module, pristine)
            (group_dir / "cosmic-ray.toml").write_text(
                _cosmic_ray_config(group, config)
            )
            subprocess.run(
                ["cosmic-ray", "init", "../cosmic-ray.toml", "../session.sqlite"],
                cwd=group_dir / "src",
                check=True,
            )
            kept, chosen = _select(session, config, args.sample, args.seed)
            print(
                f"   {kept} mutants of the kept operators; {chosen} to run", flush=True
            )
        if fresh or args.retest:
            # The unmutated tests must pass, and fill the cache with the
            # unmutated programs (kept for every mutant of the group).
            started = time.perf_counter()
            baseline = subprocess.run(shlex.split(_test_command(group, config)))
            if baseline.returncode != 0:
                print(
                    f"   the unmutated tests fail (exit {baseline.returncode}): stopped"
                )
                return 1
            print(
                f"   baseline passed in {time.perf_counter() - started:.0f} s",
                flush=True,
            )
        for module in group["modules"]:
            shutil.copy2(group_dir / "pristine" / module, group_dir / "src" / module)
        pending = _pending(session)
        print(f"   {pending} mutants to run", flush=True)
        started = time.perf_counter()
        worker = subprocess.Popen(
            ["cosmic-ray", "exec", "../cosmic-ray.toml", "../session.sqlite"],
            cwd=group_dir / "src",
            env=_environment(group_dir),
        )
        while worker.poll() is None:
            time.sleep(args.progress)
            left = _pending(session)
            elapsed = time.perf_counter() - started
            print(
                f"   {pending - left}/{pending} done, {elapsed / 60:.1f} min",
                flush=True,
            )
        if worker.returncode != 0:
            print(f"   cosmic-ray exec failed (exit {worker.returncode})")
            return 1
    return command_report(args)


def _equivalents(path: Path = EQUIVALENT) -> list[dict]:
    if not path.exists():
        return []
    with open(path, "rb") as handle:
        return tomllib.load(handle).get("equivalent", [])


def _is_equivalent(
    entry: dict, module: str, operator: str, line: str, diff: str | None
) -> bool:
    """Whether a survivor is the mutant ``entry`` describes: its module, operator
    (a regular expression) and unmutated line, and (where the entry gives
    ``mutant``, for a line with several mutants of one operator) its mutated line."""
    if (
        "mutant" in entry
        and (_mutated_line(diff) or "").strip() != entry["mutant"].strip()
    ):
        return False
    return (
        entry["module"] == module
        and re.fullmatch(entry["operator"], operator) is not None
        and entry["line"].strip() == line.strip()
    )


def _original_line(diff: str | None) -> str | None:
    """The unmutated line of a mutant's diff (the copy on disk may hold another
    mutant while a run goes on)."""
    for line in (diff or "").splitlines():
        if line.startswith("-") and not line.startswith("---"):
            return line[1:]
    return None


def _mutated_line(diff: str | None) -> str | None:
    """The mutated line of a mutant's diff."""
    for line in (diff or "").splitlines():
        if line.startswith("+") and not line.startswith("+++"):
            return line[1:]
    return None


def _source_line(path: Path, mutation) -> str:
    return path.read_text().splitlines()[mutation.start_pos[0] - 1]


def wilson(killed: int, total: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion."""
    if total == 0:
        return (0.0, 1.0)
    p = killed / total
    centre = (p + z * z / (2 * total)) / (1 + z * z / total)
    half = (
        z
        * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total))
        / (1 + z * z / total)
    )
    return (max(0.0, centre - half), min(1.0, centre + half))


def _empty_row(group: dict) -> dict:
    """A module's counts before any of its mutants is counted."""
    keys = ("run", "killed", "survived", "equivalent", "incompetent")
    return {"group": group["name"], **dict.fromkeys(keys, 0)}


def collect(workdir: Path, config: dict) -> dict:
    """The results of every group's session: counts by module and the survivors."""
    from cosmic_ray.work_db import WorkDB
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    equivalents = _equivalents()
    kept = _kept_pattern(config)
    modules: dict[str, dict] = {}
    survivors: list[dict] = []
    for group in config["group"]:
        session = workdir / _slug(group["name"]) / "session.sqlite"
        if not session.exists():
            continue
        db = WorkDB(str(session), WorkDB.Mode.open)
        try:
            items = {item.job_id: item for item in db.work_items}
            for job_id, result in db.results:
                if result.worker_outcome == WorkerOutcome.SKIPPED:
                    continue
                (mutation,) = items[job_id].mutations
                module = str(mutation.module_path)
                row = modules.setdefault(module, _empty_row(group))
                line = _original_line(result.diff) or _source_line(
                    workdir / _slug(group["name"]) / "src" / module, mutation
                )
                if not _kept(kept, mutation.operator_name, line):
                    continue  # planted by an older rule (a session begun before it)
                if result.worker_outcome != WorkerOutcome.NORMAL:
                    row["incompetent"] += 1
                    continue
                row["run"] += 1
                if result.test_outcome == TestOutcome.KILLED:
                    row["killed"] += 1
                    continue
                if any(
                    _is_equivalent(e, module, mutation.operator_name, line, result.diff)
                    for e in equivalents
                ):
                    row["equivalent"] += 1
                    continue
                row["survived"] += 1
                survivors.append(
                    {
                        "job_id": job_id,
                        "module": module,
                        "line_number": mutation.start_pos[0],
                        "line": line.strip(),
                        "operator": mutation.operator_name,
                        "occurrence": mutation.occurrence,
                        "diff": result.diff,
                    }
                )
            for item in items.values():
                modules.setdefault(
                    str(item.mutations[0].module_path), _empty_row(group)
                )
        finally:
            db.close()
    for row in modules.values():
        counted = row["run"] - row["equivalent"]
        row["kill_rate"] = row["killed"] / counted if counted else None
        row["interval"] = wilson(row["killed"], counted) if counted else None
    run = sum(r["run"] for r in modules.values())
    killed = sum(r["killed"] for r in modules.values())
    equivalent = sum(r["equivalent"] for r in modules.values())
    counted = run - equivalent
    return {
        "modules": dict(sorted(modules.items())),
        "total": {
            "run": run,
            "killed": killed,
            "equivalent": equivalent,
            "survived": counted - killed,
            "kill_rate": killed / counted if counted else None,
            "interval": wilson(killed, counted) if counted else None,
        },
        "survivors": survivors,
    }


def command_report(args) -> int:
    config = _load(args)
    report = collect(Path(args.workdir).resolve(), config)
    if not report["modules"]:
        print(
            f"no session in {args.workdir}: run `python benchmarks/mutation.py run` first"
        )
        return 1
    header = f"{'module':44s} {'run':>5s} {'killed':>7s} {'equiv.':>6s} {'surv.':>6s} {'kill rate':>10s}  95 % interval"
    print(header)
    print("-" * len(header))

    def line(name, row):
        rate = "-" if row["kill_rate"] is None else f"{100 * row['kill_rate']:.1f} %"
        interval = (
            ""
            if row["interval"] is None
            else (f"{100 * row['interval'][0]:.0f}-{100 * row['interval'][1]:.0f} %")
        )
        print(
            f"{name:44s} {row['run']:5d} {row['killed']:7d} {row['equivalent']:6d} "
            f"{row['survived']:6d} {rate:>10s}  {interval}"
        )

    for module, row in report["modules"].items():
        line(module, row)
    print("-" * len(header))
    line("all", report["total"])
    if report["survivors"]:
        print(
            f"\n{len(report['survivors'])} surviving mutants (kill each by a test, or list it "
            f"in {EQUIVALENT.relative_to(ROOT)} with the reason):"
        )
        for survivor in report["survivors"]:
            print(
                f"  {survivor['module']}:{survivor['line_number']}  {survivor['operator']}"
                f" #{survivor['occurrence']}\n      {survivor['line']}"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


def command_list(args) -> int:
    config = _load(args)
    for group in config["group"]:
        print(
            f"{group['name']}: {', '.join(group['modules'])}\n    tests: {' '.join(group['tests'])}"
        )
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="benchmarks/mutation.py",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--config", default=str(CONFIG), help="groups and operators (TOML)"
    )
    parser.add_argument(
        "--workdir", default=str(WORKDIR), help="where sessions are kept"
    )
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="plant and test the mutants")
    run.add_argument(
        "--group", action="append", help="a group of mutation.toml (repeatable)"
    )
    run.add_argument(
        "--sample", type=float, help="run this fraction of each module's mutants"
    )
    run.add_argument("--seed", type=int, default=0, help="the sample's seed")
    run.add_argument("--fresh", action="store_true", help="start the session again")
    run.add_argument(
        "--retest",
        action="store_true",
        help="test the survivors again with the working tree's tests",
    )
    run.add_argument(
        "--progress", type=float, default=60.0, help="seconds between progress lines"
    )
    run.add_argument("--json", help="write the report as JSON to this file")
    test = commands.add_parser("test", help="(used by cosmic-ray) one mutant's tests")
    test.add_argument("--group", required=True)
    report = commands.add_parser(
        "report", help="the kill rate by module and the survivors"
    )
    report.add_argument("--json", help="write the report as JSON to this file")
    commands.add_parser("list", help="the groups")
    args = parser.parse_args(argv)
    if args.command == "run" and args.sample is not None and not 0 < args.sample <= 1:
        parser.error("--sample: must be a fraction in (0, 1]")
    return {
        "run": command_run,
        "test": command_test,
        "report": command_report,
        "list": command_list,
    }[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
