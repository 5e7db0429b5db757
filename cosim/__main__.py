"""``cosim`` and ``python -m cosim``: SIGINT and SIGTERM end the command cleanly from its first line to its last.

Importing the command line takes tens of milliseconds; a signal in that time
would otherwise print a KeyboardInterrupt traceback or kill the process
without a word.  Nothing has been written yet, so the command just ends with
one line and the shell's exit code.  ``cli.main`` installs its own handlers
as it starts, and ``program`` leaves the process without Python's own exit
(see there).
"""
import os
import signal
import sys
import traceback
from typing import NoReturn

from cosim.processes.stop_signals import EXIT_CODES, NOT_STARTED, REASONS  # noqa: E402  (small: signal, threading, time)


def _stop_before_start(signum: int, frame) -> None:
    os.write(2, (NOT_STARTED.format(REASONS[signum]) + "\n").encode())
    os._exit(EXIT_CODES[signum])


for _signum in EXIT_CODES:
    signal.signal(_signum, _stop_before_start)

from cosim.cli import main  # noqa: E402  (after the handlers, on purpose)


def program() -> NoReturn:
    """Run the command, then leave the process at once, ignoring any signal after the command has ended.

    Python's own exit restores the default handlers before it finalizes the
    modules (tens of milliseconds: a signal then kills the process without a
    word), and it ends by SIGINT itself if a KeyboardInterrupt ever went
    unhandled inside C code, even one that the command caught.
    """
    code = 1
    try:
        code = main()
    except SystemExit as exc:                         # argparse: --help, --version, bad arguments
        code = exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 1
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
    except BaseException:                             # a bug: say where
        traceback.print_exc()
    finally:
        for signum in EXIT_CODES:
            signal.signal(signum, signal.SIG_IGN)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):             # a closed pipe: nothing more can be said
                pass
        if "multiprocessing.util" in sys.modules:     # a study's forkserver: its socket's pymp-* temp folder goes
            sys.modules["multiprocessing.util"]._exit_function()        # (what atexit would do; os._exit skips it)
        os._exit(code)


if __name__ == "__main__":
    program()
