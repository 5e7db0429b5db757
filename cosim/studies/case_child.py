"""``python -m cosim.studies.case_child FD``: one case in a fresh interpreter, for a parent that cannot fork one.

A Dask worker runs its tasks in threads of a daemonic process: multiprocessing
refuses it children, and forking a threaded process can deadlock the child.
So a Dask task starts this module with ``subprocess`` instead.  It reads the
pickled ``CaseJob`` from standard input and runs ``local_pool.case_process``
on it, which sends its events and its ``CaseOutcome`` through the pipe whose
writing end is the file descriptor ``FD``, exactly as a local pool's case
process does: the same supervision, the same messages.
"""
from __future__ import annotations

import multiprocessing.connection
import pickle
import sys

from cosim.studies.local_pool import case_process


def main(argv: list[str]) -> None:
    job = pickle.loads(sys.stdin.buffer.read())
    case_process(job, multiprocessing.connection.Connection(int(argv[0]), readable=False))


if __name__ == "__main__":
    main(sys.argv[1:])
