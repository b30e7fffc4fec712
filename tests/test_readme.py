"""The README's notebook snippet runs as written (only the two checkpoint paths point at tiny checkpoints)."""
from __future__ import annotations

import re
from pathlib import Path

from tiny_checkpoint import tiny_checkpoint

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_block_after(marker: str) -> str:
    text = README.read_text()
    start = text.index(marker)
    return re.search(r"```python\n(.*?)```", text[start:], re.S).group(1)


def test_notebook_snippet_runs_as_written(tmp_path, capsys):
    code = _python_block_after("In a notebook")
    vision = tiny_checkpoint("g1", "vision", tmp_path / "v.pt", 0)
    blind = tiny_checkpoint("g1", "blind", tmp_path / "b.pt", 1)
    assert code.count('"runs/g1_vision/model_3000.pt"') == 1 and code.count('"runs/g1_blind/model_3000.pt"') == 1
    code = code.replace("runs/g1_vision/model_3000.pt", str(vision)).replace("runs/g1_blind/model_3000.pt", str(blind))
    code = code.replace("range(100)", "range(10)")  # the snippet's loop, shorter
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["env"].num_envs == 4 and scope["action"].shape == (4, 20)
    assert "use_vision" in capsys.readouterr().out


def test_every_relative_link_of_the_readmes_names_a_file_of_the_repository():
    # links and images such as [table](docs/results/table.md), ![curve](docs/results/figures/returns.png)
    root = README.parent
    for readme in (README, root / "checkpoints" / "README.md", root / "robots" / "README.md"):
        targets = re.findall(r"\]\(([^)\s]+)\)", readme.read_text())
        relative = [t.split("#")[0] for t in targets if not re.match(r"[a-z]+://|#|mailto:", t)]
        if readme == README:  # the main README links its tables, figures and videos
            assert len(relative) >= 5, f"{readme}: too few relative links found (the pattern no longer matches)"
        missing = [t for t in relative if t and not (readme.parent / t).exists()]
        assert not missing, f"{readme.relative_to(root)} links to missing files: {missing}"
