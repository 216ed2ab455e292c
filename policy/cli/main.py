"""The `st2orl` command line: collect, train, evaluate and deploy crowd-navigation policies.

One parser per command family: `policy.cli.evaluate`, `data`, `train`, `deploy` (PyBullet), `plot` and
`replay`.

User mistakes end in one line on stderr and exit code 2; set ST2ORL_DEBUG=1 to see the full
traceback instead.
"""

from __future__ import annotations

import errno
import os
import signal
import sys

from policy.cli import data, deploy, evaluate, plot, replay, train
from policy.cli.args import Parser
from policy.cli.flags import user_message
from policy.util.errors import UserError
from policy.util.interrupt import SIGNALS, signals_as_ctrl_c
from policy.util.threads import use_threads


def build_parser() -> Parser:
    parser = Parser(prog="st2orl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for family in (evaluate, data, train, deploy, plot, replay):
        family.add_commands(sub)
    return parser


def _name(args) -> str:
    return f"st2orl {args.command}" if args else "st2orl"  # None: stopped while parsing


def main(argv=None) -> int:
    try:
        with signals_as_ctrl_c():
            return _main(argv)
    except KeyboardInterrupt:  # a signal in the instant the handlers are put in place or taken away
        print(f"{_name(None)}: interrupted", file=sys.stderr)
        return 130


def _main(argv) -> int:
    args = None
    try:
        args = build_parser().parse_args(argv)
        if "threads" in args:  # the commands that run torch
            use_threads(args.threads)
        args.func(args)
    except UserError as e:
        if os.environ.get("ST2ORL_DEBUG"):
            raise
        print(f"{_name(args)}: error: {user_message(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        print(f"{_name(args)}: interrupted" + (f"; {e}" if str(e) else ""), file=sys.stderr)
        return 130
    except SystemError as e:  # a KeyboardInterrupt that a C extension's callback wrapped (h5py's, Cython's)
        if not isinstance(e.__cause__ or e.__context__, KeyboardInterrupt) or os.environ.get("ST2ORL_DEBUG"):
            raise
        print(f"{_name(args)}: interrupted", file=sys.stderr)
        return 130
    except (MemoryError, ImportError, OSError) as e:  # the process's limits (`ulimit -v`, `ulimit -n`), not a bug
        limit = _limit(e)
        if limit is None or os.environ.get("ST2ORL_DEBUG"):
            raise
        print(f"{_name(args)}: error: {limit}", file=sys.stderr)
        return 1
    return 0


def _limit(e: BaseException) -> str | None:
    """A one-line account of a resource limit the command ran into, or None for any other error."""
    # an extension's loader out of address space: C++'s bad_alloc, or the dynamic linker's mmap refused
    oom = ("bad_alloc", "failed to map segment", "cannot allocate memory")
    if isinstance(e, MemoryError) or (isinstance(e, ImportError) and any(m in str(e).lower() for m in oom)):
        return "out of memory (the machine's, or `ulimit -v`); free memory, raise the limit or use fewer --workers"
    if isinstance(e, OSError) and e.errno in (errno.EMFILE, errno.ENFILE):
        return "too many open files (`ulimit -n`); raise the limit (`ulimit -n 4096`) or use fewer --workers"
    return None


class _Stream:
    """Standard output or error that outlives its reader: a closed pipe (`| head -1`) or a full disk
    (`> /dev/full`) ends the printing, not the command, so every file the command writes is still written."""

    def __init__(self, stream):
        self.stream, self.failed = stream, None

    def write(self, text: str) -> int:
        if self.failed is None:
            try:
                return self.stream.write(text)
            except OSError as e:
                self._fail(e)
        return len(text)

    def flush(self) -> None:
        if self.failed is None:
            try:
                self.stream.flush()
            except OSError as e:
                self._fail(e)

    def _fail(self, e: OSError) -> None:
        self.failed = e.strerror or type(e).__name__
        null = os.open(os.devnull, os.O_WRONLY)  # the interpreter's last flush must not fail on the same bytes
        os.dup2(null, self.stream.fileno())
        os.close(null)

    def __getattr__(self, name):
        return getattr(self.stream, name)


def entry() -> None:
    """The `st2orl` program: `main`, and after a stop an exit without the interpreter's finalization
    (a second or more with torch and PyBullet loaded); every clean-up ran on the way out of main."""
    out, err = sys.stdout, sys.stderr = _Stream(sys.stdout), _Stream(sys.stderr)
    code = main()
    for s in SIGNALS:  # the work is done and its files written: a late stop must not turn that into exit 143
        signal.signal(s, signal.SIG_IGN)
    if (out.failed or err.failed) and code == 0:  # with standard error gone, the exit code says it alone
        which, why = ("output", out.failed) if out.failed else ("error", err.failed)
        print(
            f"st2orl: error: standard {which} failed ({why}); the command ran on and wrote its files", file=sys.stderr
        )
        code = 1
    if code == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
