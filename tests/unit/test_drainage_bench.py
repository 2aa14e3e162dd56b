"""The drainage benchmark script runs end to end on tiny sizes and its last line is the JSON it promises, with
our IP sequence and trapped sets equal to the in-process baselines'."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_drainage_smoke():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_drainage.py"), "--sizes", "6", "--steps",
                          "4", "--repeats", "1", "--no-memory"], capture_output=True, text=True, check=True,
                         cwd=ROOT, timeout=300)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    e = res["sizes"]["6"]
    assert e["pores"] == 216 and e["baseline_ip_python"]["same_sequence"] and e["baseline_ip_python"]["same_trapped"]
    assert e["baseline_relabel_4"]["same_trapped"]
    assert e["baseline_relabel_4"]["max_saturation_difference"] < 1e-12
