"""Print the kill rate of a mutmut run (``make mutants``), by module, and its survivors.

Reads the ``*.meta`` files mutmut 3 leaves beside each mutated module under ``mutants/``
(the exit code of the tests run against each mutant: 1 or 3 killed, 0 survived, 33 or 5 no
test covers the function, 36 or a signal a time-out). A mutant that made the tests hang or
crash was detected, so time-outs and crashes count as killed; a mutant no test reaches
counts as a survivor. Exits 1 if the kill rate is below ``--target`` (default 0.9).

    python test/mutants_report.py [--mutants DIR] [--target 0.9] [--list]
"""

import argparse
import collections
import json
import pathlib
import sys

KILLED = {1, 3, 36, 24, -24, 152, 255, -11, -9, 37}
SURVIVED = {0}
NO_TESTS = {5, 33}


def verdicts(mutants_dir):
    """Yield ``(module, mutant name, verdict)`` for every mutant of a run."""
    root = pathlib.Path(mutants_dir)
    for meta in sorted(root.rglob('*.py.meta')):
        module = meta.relative_to(root).with_suffix('').with_suffix('').as_posix()
        codes = json.loads(meta.read_text())['exit_code_by_key']
        for name, code in sorted(codes.items()):
            if code in KILLED:
                verdict = 'killed'
            elif code in SURVIVED:
                verdict = 'survived'
            elif code in NO_TESTS:
                verdict = 'no tests'
            else:
                verdict = 'not run' if code is None else f'other ({code})'
            yield module, name, verdict


def main(argv=None):
    """Print the table (and with ``--list`` every survivor); return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mutants', default='mutants', help='mutmut\'s folder (mutants/)')
    parser.add_argument('--target', type=float, default=0.9, help='kill rate to reach')
    parser.add_argument('--list', action='store_true', help='name every survivor')
    args = parser.parse_args(argv)
    counts = collections.defaultdict(collections.Counter)
    survivors = []
    for module, name, verdict in verdicts(args.mutants):
        counts[module][verdict] += 1
        if verdict != 'killed':
            survivors.append((module, name, verdict))
    if not counts:
        print(f'no mutmut results under {args.mutants}/ (run `make mutants`)', file=sys.stderr)
        return 2
    print(f"{'module':42s} {'mutants':>8s} {'killed':>7s} {'survived':>9s} {'no tests':>9s} "
          f"{'rate':>7s}")
    total = collections.Counter()
    for module in sorted(counts):
        c = counts[module]
        total.update(c)
        n = sum(c.values())
        print(f"{module:42s} {n:8d} {c['killed']:7d} {c['survived']:9d} {c['no tests']:9d} "
              f"{c['killed'] / n:7.1%}")
    n = sum(total.values())
    rate = total['killed'] / n
    print(f"{'all':42s} {n:8d} {total['killed']:7d} {total['survived']:9d} "
          f"{total['no tests']:9d} {rate:7.1%}")
    print(f'kill rate {rate:.1%} (target {args.target:.0%}): '
          f'{"met" if rate >= args.target else "NOT met"}')
    if args.list:
        for module, name, verdict in survivors:
            print(f'{verdict:9s} {name}')
    return 0 if rate >= args.target else 1


if __name__ == '__main__':
    sys.exit(main())
