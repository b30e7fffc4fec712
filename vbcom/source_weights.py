"""Where the source weights of an --init-from run still are, once the file it named holds other weights.

A run started with `train.py --init-from checkpoints/g1/blind.pt` records that path (vbcom.runner), but a
later ship.py overwrites the shipped file, so a reproduce command naming it would start from the wrong
weights. The run also records the file's git blob id (`blob_id`, what `git hash-object` prints), and
`locate_source` finds the commit whose version of the path has that blob. Runs recorded before the blob
was stored are matched on the source's policy type and iteration instead, if exactly one committed
version of the path has them. A path that is out of git (runs/...) is left as recorded.
"""
from __future__ import annotations

import hashlib
import io
import subprocess
from pathlib import Path


def blob_id(path: str | Path) -> str:
    """Git's object id of the file's bytes (sha1 of 'blob <size>\\0' + bytes), as `git hash-object` prints it."""
    data = Path(path).read_bytes()
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def _git(repo: Path, *args: str, binary: bool = False):
    """stdout of a git command in `repo`, or None where git or the repository is missing."""
    try:
        out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout if binary else out.stdout.decode()


def _versions(repo: Path, rel: str) -> list[tuple[str, str]]:
    """(commit, blob) of every commit that wrote `rel`, newest first."""
    text = _git(repo, "log", "--format=commit %H", "--no-abbrev", "--raw", "--", rel) or ""
    out, commit = [], None
    for line in text.splitlines():
        if line.startswith("commit "):
            commit = line.split()[1]
        elif line.startswith(":") and commit:
            fields = line.split("\t")[0].split()
            if fields[3].strip("0"):  # not a deletion
                out.append((commit, fields[3]))
    return out


def _identity(data: bytes) -> tuple[str | None, int | None]:
    """(policy type, iteration) of a checkpoint's bytes; (None, None) where they are not one."""
    import torch

    try:
        ckpt = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        return ckpt["meta"]["policy_type"], int(ckpt["iter"])
    except Exception:  # noqa: BLE001 - any other file under that path simply does not match
        return None, None


def _holds(init_from: dict, blob, data) -> bool:
    """Whether a file (its git blob id and bytes, each read only when needed) is the run's source: the same
    blob where the run recorded one, else a checkpoint of the same policy type and iteration."""
    if "blob" in init_from:
        return blob() == init_from["blob"]
    return _identity(data()) == (init_from["policy_type"], int(init_from["iterations"]))


def locate_source(init_from: dict, repo: str | Path) -> dict | None:
    """None where `init_from["path"]` still holds the source weights, or is not a file git has seen (then
    the recorded path is all there is). Otherwise {"path": the path relative to the repository, "commit":
    the commit whose version is the source, or None with "reason" where none or several match}."""
    top = _git(Path(repo), "rev-parse", "--show-toplevel")
    if top is None:
        return None
    top = Path(top.strip())
    path = Path(init_from["path"])
    full = path if path.is_absolute() else top / path
    try:
        rel = full.resolve().relative_to(top.resolve()).as_posix()
    except ValueError:
        return None
    if full.is_file() and _holds(init_from, lambda: blob_id(full), full.read_bytes):
        return None
    def committed(blob: str) -> bytes:
        return _git(top, "cat-file", "blob", blob, binary=True) or b""

    found, seen = [], set()
    for commit, blob in _versions(top, rel):  # newest first: each blob is named by the newest commit holding it
        if blob not in seen and _holds(init_from, lambda: blob, lambda: committed(blob)):
            found.append(commit)
        seen.add(blob)
    if len(found) == 1:
        return {"path": rel, "commit": found[0]}
    if not seen:  # git never saw the path: the recorded path is all there is
        return None
    reason = (f"{len(found)} committed versions of it are {init_from['policy_type']} policies at iteration "
              f"{init_from['iterations']}" if found else "no committed version of it holds them")
    return {"path": rel, "commit": None, "reason": reason}


def fetch_name(init_from: dict) -> str:
    """The file name the card's `git show` writes the source weights to: blind_6200.pt."""
    return f"{Path(init_from['path']).stem}_{int(init_from['iterations'])}.pt"


__all__ = ["blob_id", "locate_source", "fetch_name"]
