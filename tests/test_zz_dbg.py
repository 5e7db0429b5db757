import subprocess, sys
from conftest import SCENARIOS
def test_exact(fmu_dir, tmp_path):
    rcs = []
    for i in range(8):
        out = tmp_path / str(i); out.mkdir()
        p = subprocess.run([sys.executable, "-m", "cosim", "run", str(SCENARIOS / "paper_circle.yaml"),
                           "--duration", "0.5", "--fmu-dir", str(fmu_dir), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
        rcs.append(p.returncode)
    print("exact", rcs)
