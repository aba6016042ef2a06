#!/usr/bin/env python3
"""Renames the mutants of an earlier cargo-mutants run to the lines of today's tree.

    cargo mutants --list --workspace --file crates/<pkg>/src/<file>.rs > /tmp/new.txt
    scripts/mutants-remap.py OLD/mutants.out/missed.txt /tmp/new.txt            # names
    scripts/mutants-remap.py --regex OLD/mutants.out/missed.txt /tmp/new.txt    # -F patterns

A mutant is matched by file, column and description at the nearest line (within 80 lines):
the tests added after a run move the lines below them. Mutants whose code is gone are listed
on stderr. With --regex each name is printed as an anchored pattern for `-F`, the regex
metacharacters escaped (docs/mutation-testing.md, stop 26).
"""
import re
import sys

NAME = re.compile(r'^(.*?):(\d+):(\d+): (.*)$')
META = set('\\.+*?()|[]{}^$')


def parse(line):
    m = NAME.match(line.strip())
    return (m.group(1), int(m.group(2)), int(m.group(3)), m.group(4)) if m else None


def main(argv):
    regex = '--regex' in argv
    args = [a for a in argv if a != '--regex']
    if len(args) != 2:
        sys.exit(__doc__)
    with open(args[1]) as f:
        new = [n for n in map(parse, f) if n]
    with open(args[0]) as f:
        for line in f:
            old = parse(line)
            if not old:
                continue
            near = [n for n in new
                    if n[0] == old[0] and n[2] == old[2] and n[3] == old[3] and abs(n[1] - old[1]) <= 80]
            if not near:
                print('gone: ' + line.strip(), file=sys.stderr)
                continue
            n = min(near, key=lambda n: abs(n[1] - old[1]))
            name = f'{n[0]}:{n[1]}:{n[2]}: {n[3]}'
            print('^' + ''.join('\\' + c if c in META else c for c in name) + '$' if regex else name)


if __name__ == '__main__':
    main(sys.argv[1:])
