"""A reproduce command must start from the weights the run started from, even after a later ship.py
replaced the file it named: vbcom.source_weights finds them in git (blob id recorded at --init-from, or the
source's policy type and iteration for runs recorded before), and the model card writes the `git show`."""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import torch

from vbcom.model_card import reproduce_block
from vbcom.source_weights import blob_id, fetch_name, locate_source


def git_blob(path) -> str:
    """The object id git itself computes for the file (independent of vbcom.source_weights)."""
    return subprocess.run(["git", "hash-object", str(path)], capture_output=True, text=True, check=True).stdout.strip()


def _git(repo: Path, *args: str) -> str:
    cmd = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false", *args]
    return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip()


def _ckpt(path: Path, policy_type: str, iteration: int, weight: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"iter": iteration, "meta": {"policy_type": policy_type}, "w": torch.full((4,), weight)}, path)


def _commit(repo: Path, message: str) -> str:
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", message)
    return _git(repo, "rev-parse", "HEAD")


@pytest.fixture
def repo(tmp_path):
    """A repository whose checkpoints/g1/blind.pt was shipped at 6200, then replaced by 6575."""
    _git(tmp_path, "init", "-q")
    shipped = tmp_path / "checkpoints" / "g1" / "blind.pt"
    _ckpt(shipped, "blind", 6200, 1.0)
    first = _commit(tmp_path, "ship 6200")
    old_blob = git_blob(shipped)
    (tmp_path / "README.md").write_text("unrelated\n")
    _commit(tmp_path, "docs")
    _ckpt(shipped, "blind", 6575, 2.0)
    second = _commit(tmp_path, "ship 6575")
    return {"root": tmp_path, "first": first, "second": second, "old_blob": old_blob}


def test_blob_id_is_gits_object_id(tmp_path):
    path = tmp_path / "f.bin"
    path.write_bytes(bytes(range(256)) * 9 + b"\0tail")
    assert blob_id(path) == git_blob(path)


def test_a_replaced_file_is_found_in_the_commit_that_holds_its_blob(repo):
    src = {"path": "checkpoints/g1/blind.pt", "policy_type": "blind", "iterations": 6200, "blob": repo["old_blob"]}
    assert locate_source(src, repo["root"] / "checkpoints") == {"path": "checkpoints/g1/blind.pt",
                                                                 "commit": repo["first"]}
    current = {**src, "iterations": 6575, "blob": git_blob(repo["root"] / "checkpoints/g1/blind.pt")}
    assert locate_source(current, repo["root"]) is None  # the file still holds them: nothing to find


def test_runs_recorded_without_a_blob_match_on_policy_type_and_iteration(repo):
    root = repo["root"]
    src = {"path": "checkpoints/g1/blind.pt", "policy_type": "blind", "iterations": 6200}
    assert locate_source(src, root)["commit"] == repo["first"]
    assert locate_source({**src, "iterations": 6575}, root) is None
    missing = locate_source({**src, "iterations": 4000}, root)
    assert missing["commit"] is None and "no committed version" in missing["reason"]
    assert locate_source({**src, "policy_type": "vision"}, root)["commit"] is None
    _ckpt(root / "checkpoints/g1/blind.pt", "blind", 6200, 3.0)  # another run shipped at the same iteration
    _commit(root, "ship another 6200")
    _ckpt(root / "checkpoints/g1/blind.pt", "blind", 7000, 4.0)
    _commit(root, "ship 7000")
    both = locate_source(src, root)
    assert both["commit"] is None and "2 committed versions" in both["reason"]


def test_paths_git_never_saw_are_left_as_recorded(repo, tmp_path_factory):
    run = repo["root"] / "runs" / "model_10.pt"  # ignored training state
    _ckpt(run, "vision", 10, 0.0)
    assert locate_source({"path": str(run), "policy_type": "vision", "iterations": 99, "blob": "0" * 40},
                         repo["root"]) is None
    outside = tmp_path_factory.mktemp("nogit")
    _ckpt(outside / "a.pt", "vision", 10, 0.0)
    assert locate_source({"path": str(outside / "a.pt"), "policy_type": "vision", "iterations": 9},
                         outside) is None


def test_the_cards_reproduce_block_fetches_the_source_weights_and_starts_from_them(repo):
    root = repo["root"]
    src = {"path": "checkpoints/g1/blind.pt", "policy_type": "blind", "iterations": 6200, "blob": repo["old_blob"]}
    card = {"init_from": src, "reproduce": "python train.py --policy vision --init-from checkpoints/g1/blind.pt "
                                           "--run-dir runs/g1_vision_reproduced --max-iterations 225"}
    lines = reproduce_block(card, root / "checkpoints")
    fetch, command = lines[lines.index("```") + 1], lines[lines.index("```") + 2]
    assert fetch == f"git show {repo['first'][:12]}:checkpoints/g1/blind.pt > blind_6200.pt"
    assert command == ("python train.py --policy vision --init-from blind_6200.pt "
                       "--run-dir runs/g1_vision_reproduced --max-iterations 225")
    assert fetch_name(src) == "blind_6200.pt"
    subprocess.run(fetch, shell=True, cwd=root, check=True)  # what a reader runs
    assert git_blob(root / "blind_6200.pt") == repo["old_blob"]
    assert torch.load(root / "blind_6200.pt", weights_only=True)["iter"] == 6200
    (root / "blind_6200.pt").unlink()
    still = {**card, "init_from": {**src, "iterations": 6575, "blob": git_blob(root / "checkpoints/g1/blind.pt")}}
    assert reproduce_block(still, root) == ["```", card["reproduce"], "```", ""]
