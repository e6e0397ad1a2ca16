"""The documentation builds without a warning (MkDocs, strict): the pages of docs/
and the API pages rendered from the numpydoc docstrings (docs/api.md)."""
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
