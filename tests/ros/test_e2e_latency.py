"""`stork bench speed --e2e`'s measurement (launch_scripts/e2e_latency.py) runs against the node
and reports its figures in the documented keys (a short run; no timing is asserted)."""
import json
import subprocess
import sys

from conftest import ROOT


def test_the_latency_measurement_reports_its_keys(tmp_path):
    out_json = tmp_path / "e2e.json"
    out = subprocess.run([sys.executable, str(ROOT / "launch_scripts/e2e_latency.py"), "--seconds", "1",
                          "--teach", "1", "--rates", "10", "50", "--json", str(out_json)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    print(out.stdout.strip())
    d = json.loads(out_json.read_text())
    assert set(d["e2e_p50_ms"]) == set(d["e2e_p99_ms"]) == {"10", "50"}
    for rate, n in [("10", 10), ("50", 50)]:
        e = d["e2e"][rate]
        assert e["experts"] == 10 and e["messages"] == n
        assert 0 < e["min_ms"] <= d["e2e_p50_ms"][rate] <= d["e2e_p99_ms"][rate] <= e["max_ms"]
