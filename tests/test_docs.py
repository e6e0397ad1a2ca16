"""The documentation builds without a warning (MkDocs, strict): the pages of docs/
and the API pages rendered from the numpydoc docstrings (docs/api.md).
"""
import shutil
import subprocess
import sys

from conftest import ROOT


def test_docs_build_strictly(tmp_path):
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q",
                          "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path / "site")],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr + out.stdout
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    # the API page holds the docstrings, e.g. the model's and the solver layer's
    assert "VehicleModel" in api and "minimize" in api and "Fossen" in api
    for page in ("model", "methods", "format"):
        assert (tmp_path / "site" / page / "index.html").exists()
    shutil.rmtree(tmp_path / "site")


def _python_blocks(page):
    text = (ROOT / "docs" / page).read_text()
    return [block.split("```", 1)[0] for block in text.split("```python\n")[1:]]


def test_the_python_section_of_cli_md_runs_as_written(tmp_path, monkeypatch):
    """docs/cli.md, "Using it from Python": the public API of ``auvplan/__init__.py``
    as the page uses it, run in a scratch folder (the mission path from the project's
    root); the plan it prints is the one ``auvplan stpp --switches 3`` gives.
    """
    import io
    from contextlib import redirect_stdout

    blocks = _python_blocks("cli.md")
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with redirect_stdout(out):
        for block in blocks:
            exec(block.replace('"configs/', f'"{ROOT}/configs/'), {})   # noqa: S102
    printed = out.getvalue().splitlines()
    assert printed[0].startswith("T = 12.6700") and "optimal, p = 3" in printed[0]
    assert float(printed[1]) < 1e-6
    assert (tmp_path / "paper-stpp3.h5").exists()
