"""The exported fingers slice in a real slicer (PrusaSlicer, installed by .ci/run from Debian)."""
from __future__ import annotations

import shutil
import subprocess

import pytest

from export_cases import cylinder, design_of, moved
from gripdesign.workflows.writers import export_design
from gripdesign.store.templates import load_template

SLICER = shutil.which("prusa-slicer")
pytestmark = pytest.mark.skipif(SLICER is None, reason="PrusaSlicer not installed (.ci/run installs it)")


@pytest.mark.parametrize("template", ["centric3", "palm3"])
def test_every_finger_slices_to_gcode(tmp_path, template):
    design, meshes = design_of([cylinder("can a"), moved(cylinder("can-b", radius=20.6, height=50), 11)],
                               design_id=4)
    doc = export_design(design, meshes, load_template(template), tmp_path / "jaws", mu=0.6)
    assert len(doc["fingers"]) == 3
    for name in doc["fingers"] + ([doc["palm"]] if doc.get("palm") else []):
        stl = tmp_path / "jaws" / name
        gcode = tmp_path / (stl.stem + ".gcode")
        res = subprocess.run([SLICER, "--export-gcode", str(stl), "--output", str(gcode)],
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
        text = gcode.read_text(errors="replace")
        layers = text.count(";LAYER_CHANGE")
        assert layers > 10, f"{name}: only {layers} layers"
        assert "G1" in text
