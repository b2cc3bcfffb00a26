#!/usr/bin/env python3
"""Coverage-guided fuzzing (atheris, libFuzzer) of the MAVLink parser and the message handlers.

    python tools/fuzz_coverage.py seed                       # (re)write the seed corpus
    python tools/fuzz_coverage.py replay [TARGET …]          # every corpus input through its target
    python tools/fuzz_coverage.py fuzz TARGET [--seconds S | --runs N] [--seed N] [--keep]

Targets (:mod:`tools.fuzz_targets`): ``codec`` (a ground link's decoder, signing off and on),
``services`` (vehicle, parameter and mission services of a fresh vehicle), ``simlink`` (the simulator
link). The corpus lives in ``tests/fuzz_corpus/<target>/``: seeds are one valid frame of every handled
message (``seed-*``); ``fuzz --keep`` adds the inputs libFuzzer found that reach new code (without
``--keep`` they go to a temporary folder, the repository's corpus only seeds the run). A finding is
written as ``crash-*`` next to the corpus and fails the run; ``replay`` keeps every kept input passing.

CI replays the corpus and fuzzes each target for a bounded, seeded number of runs
(``tests/unit/test_fuzz_corpus.py``); the matrix's per-PR and nightly sizes are
``fuzz TARGET --seconds 600`` and ``--seconds 3600``.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
# nothing of the project is imported at the top: `fuzz` instruments the code under test for coverage
# as it imports it, which it can only do for modules not imported yet

CORPUS = REPO / "tests" / "fuzz_corpus"
TARGET_NAMES = ("codec", "services", "simlink")
MAX_LEN = 300  # a MAVLink 2 frame is at most 280 bytes


def write_seeds() -> None:
    from tools.fuzz_targets import seed_inputs  # noqa: PLC0415 - see `fuzz`: imported late on purpose

    for target in TARGET_NAMES:
        folder = CORPUS / target
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in seed_inputs(target).items():
            (folder / name).write_bytes(data)
        print(f"{target}: {len(list(folder.iterdir()))} inputs in {folder.relative_to(REPO)}")


def replay(targets: list[str]) -> int:
    """Run every corpus input through its target; the number of findings."""
    from tools.fuzz_targets import TARGETS  # noqa: PLC0415 - not at the top: `fuzz` instruments it first

    findings = 0
    for target in targets:
        files = sorted(p for p in (CORPUS / target).iterdir() if p.is_file())
        for path in files:
            try:
                TARGETS[target](path.read_bytes())
            except Exception as exc:
                findings += 1
                print(f"{target}/{path.name}: {type(exc).__name__}: {exc}")
        print(f"{target}: {len(files)} inputs replayed")
    return findings


def fuzz(target: str, seconds: float | None, runs: int | None, seed: int, keep: bool) -> int:
    """Run libFuzzer on ``target`` (this process exits with libFuzzer's status)."""
    import atheris  # noqa: PLC0415 - only the fuzz command needs it

    # the code under test is instrumented for coverage as it is imported, so it is imported here
    with atheris.instrument_imports(include=["autopilot", "pymavlink", "tools.fuzz_targets"]):
        from tools import fuzz_targets  # noqa: PLC0415
    test_one = fuzz_targets.TARGETS[target]
    corpus = CORPUS / target
    scratch = corpus if keep else Path(tempfile.mkdtemp(prefix=f"fuzz-{target}-"))
    args = [sys.argv[0], str(scratch), *([] if keep else [str(corpus)])]
    args += [f"-seed={seed}", f"-max_len={MAX_LEN}", f"-artifact_prefix={corpus}/", "-print_final_stats=1"]
    if seconds is not None:
        args.append(f"-max_total_time={round(seconds)}")
    if runs is not None:
        args.append(f"-runs={runs}")
    print(f"fuzzing {target}: corpus {corpus.relative_to(REPO)}, new inputs into {scratch}", flush=True)
    atheris.Setup(args, test_one)
    try:
        atheris.Fuzz()
    finally:
        if not keep:
            shutil.rmtree(scratch, ignore_errors=True)
    return 0


def corpus_digest(target: str) -> str:
    """A short digest of the kept corpus of ``target`` (for the note of a run)."""
    h = hashlib.sha256()
    for path in sorted((CORPUS / target).iterdir()):
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("seed", help="(re)write the seed corpus")
    rp = sub.add_parser("replay", help="every corpus input through its target")
    rp.add_argument(
        "targets", nargs="*", metavar="TARGET", help=f"any of {', '.join(TARGET_NAMES)} (default all)"
    )
    fz = sub.add_parser("fuzz", help="coverage-guided fuzzing of one target")
    fz.add_argument("target", choices=TARGET_NAMES)
    fz.add_argument("--seconds", type=float, help="stop after this long")
    fz.add_argument("--runs", type=int, help="stop after this many inputs")
    fz.add_argument("--seed", type=int, default=1, help="libFuzzer's seed (default 1)")
    fz.add_argument("--keep", action="store_true", help="add the new inputs to the repository's corpus")
    args = ap.parse_args(argv)
    if args.command == "seed":
        write_seeds()
        return 0
    if args.command == "replay":
        unknown = [t for t in args.targets if t not in TARGET_NAMES]
        if unknown:
            ap.error(f"unknown target {unknown[0]!r} (one of {', '.join(TARGET_NAMES)})")
        return 1 if replay(args.targets or list(TARGET_NAMES)) else 0
    if args.seconds is None and args.runs is None:
        ap.error("fuzz needs --seconds or --runs (bounded runs only)")
    return fuzz(args.target, args.seconds, args.runs, args.seed, args.keep)


if __name__ == "__main__":
    sys.exit(main())
