"""A scenario's name is a name, never a path: the folders named after it stay where the user put them.

A run's default folder is ``results/<name>`` (``<name>_monolithic``, ``<name>_compare``, ...), a study's cases
are folders named after them, and a rerun writes beside its run: so ``name:`` may not hold a path separator, be
``.`` or ``..`` or start with a dot (a hidden folder, and the prefix of the run folders' staging names), hold a
NUL or another control character, or be longer than a folder's name may be once those suffixes are added.  A
sweep case's name (``<name>[key=value,...]``) becomes its folder's name with any path separator replaced.
"""
from __future__ import annotations

import unicodedata

#: the longest name of a file or folder on the file systems cosim writes to
MAX_FOLDER_BYTES = 255
#: what the names of a run's folders add to the one it is named after: the staging folder's ``.`` and
#: ``.new-XXXXXXXX`` (14), a rerun's ``.rerun`` (6)
STAGING_BYTES, RERUN_BYTES = 14, 6
#: the longest folder a run may be named into (a study's case, a default folder with its suffix): its rerun's
#: staging folder still has a name
MAX_RUN_FOLDER_BYTES = MAX_FOLDER_BYTES - STAGING_BYTES - RERUN_BYTES
#: the longest ``name:`` in bytes (UTF-8): its default folder adds at most ``_crosscheck`` (11)
MAX_NAME_BYTES = MAX_RUN_FOLDER_BYTES - len("_crosscheck")


def name_problem(name: str) -> str | None:
    """What keeps ``name`` from naming a run's folder, or None."""
    if not name:
        return "expected a name of one character or more"
    control = next((c for c in name if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp")), None)
    if control is not None:
        return f"holds the control character {control!r}: a name is one line of printable text"
    if name != name.strip():
        return "begins or ends with a space: a name begins and ends with a visible character"
    separator = next((c for c in name if c in "/\\"), None)
    if separator is not None:
        return f"holds {separator!r}: a name is no path (a run's folder is named after it, in results/)"
    if name.startswith("."):
        return "starts with a dot: a name is no path (and a folder named so is hidden)"
    size = len(name.encode("utf-8"))
    if size > MAX_NAME_BYTES:
        return f"is {size} bytes long (UTF-8); at most {MAX_NAME_BYTES} make a folder's name"
    return None


def case_folder(name: str) -> str:
    """A study case's folder in its study's folder: its name, with no path separator."""
    return name.replace("/", "_").replace("\\", "_")


def folder_problem(name: str) -> str | None:
    """What keeps a study case called ``name`` from having a folder of its own, or None."""
    folder = case_folder(name)
    control = next((c for c in folder if unicodedata.category(c) == "Cc"), None)
    if control is not None:
        return f"the case {name!r} holds the control character {control!r}: its folder cannot be named after it"
    size = len(folder.encode("utf-8"))
    if size > MAX_RUN_FOLDER_BYTES:
        return (f"the case {name[:60]!r}... is {size} bytes long (UTF-8); a case's folder may have at most "
                f"{MAX_RUN_FOLDER_BYTES} (a folder's name {MAX_FOLDER_BYTES}, less what its rerun's staging folder "
                f"adds): shorten the name or the swept values")
    return None


def default_folder_problem(folder: str) -> str | None:
    """What keeps ``folder`` (a name with its command's suffix, such as ``_monolithic``) from naming a run's
    default folder in results/, or None."""
    size = len(folder.encode("utf-8"))
    if size > MAX_RUN_FOLDER_BYTES:
        return (f"is {size} bytes long (UTF-8); a run's folder may have at most {MAX_RUN_FOLDER_BYTES}: give a "
                f"shorter name:, or --out FOLDER")
    return None
