"""The FMPy example in README.md runs as printed, and FMPy finds every input of FootContact.fmu in
its signal (none of FootDynamics' driving inputs is declared there to warn about)."""

import contextlib
import io
import os
import re

import footcontact_opensim as fo
from footcontact_testlib import ROOT, fmu_file


def readme_python_blocks():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_fmpy_example_runs(fmu_path):
    blocks = readme_python_blocks()
    assert len(blocks) == 1, "README.md should have exactly one python example"
    code = blocks[0]
    assert "target/fmu/FootContact.fmu" in code
    # the README uses the default location; point it at the FMU under test
    code = code.replace("target/fmu/FootContact.fmu", str(fmu_file()))
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    finally:
        os.chdir(cwd)
    m = re.search(r"peak vertical GRF: (\d+) N", out.getvalue())
    assert m, out.getvalue()
    # simulate_fmu prints 'Warning: missing input for variable "..."' for a declared input the
    # signal lacks.
    assert "missing input" not in out.getvalue(), out.getvalue()
    # The right plate's peak over the same 0.2-2.25 s, within twice the deviation measured with
    # the example's floor (1112 N against 942 N, +18 %).
    grf = fo.read_sto(fo.GRF_FILE)
    plate = grf["ground_force_r_vy"][(grf["time"] >= 0.2 - 1e-9) & (grf["time"] <= 2.25 + 1e-9)].max()
    assert abs(int(m.group(1)) - plate) < 0.36 * plate, (m.group(1), plate)
