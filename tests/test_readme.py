"""Every Python block of README.md runs as written (in a fresh namespace, in a scratch folder)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.DOTALL)


def test_the_readme_has_its_library_and_gymnasium_blocks():
    assert len(BLOCKS) >= 2
    assert any("import flexarm as fa" in b and "fa.ident.esprit" in b for b in BLOCKS)
    assert any("import gymnasium" in b for b in BLOCKS)


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_a_readme_block_runs(index, tmp_path, monkeypatch):
    block = BLOCKS[index]
    if "import gymnasium" in block:
        pytest.importorskip("gymnasium", reason="gymnasium is a test dependency: pip install -e '.[test]'")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "readme"}
    exec(compile(block, f"README.md block {index + 1}", "exec"), namespace)
    if "fa.ident.load_data" in block:  # the DataSet fields the block names are DataSet's
        data = namespace["data"]
        assert data.input_names == ("u",) and data.output_names == ("hub", "payload", "yaw")
        assert data.y.shape == (data.n_samples, 3) and data.u.shape == (data.n_samples, 1)
