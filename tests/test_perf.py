"""zipdpl/perf.py: flushing subnormal floats changes those and nothing else."""

import json
import subprocess
import sys

import numpy as np

CODE = """
import json, numpy as np, torch
from zipdpl.perf import flush_denormals
tiny = float(np.finfo(np.float32).tiny)  # the smallest normal float32
x = torch.tensor([tiny / 4, tiny, 1.5, -tiny / 8], dtype=torch.float32)
before = (x * 1.0).tolist()
ok = flush_denormals()
print(json.dumps({"ok": ok, "before": before, "after": (x * 1.0).tolist()}))
"""


def test_flush_denormals_zeroes_subnormals_and_nothing_else():
    # in a fresh interpreter: the setting is process-wide
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    tiny = float(np.finfo(np.float32).tiny)
    assert r["before"][0] > 0 and r["before"][3] < 0  # subnormals exist without the setting
    if r["ok"]:  # an x86 CPU: subnormals become zero, normal floats stay as they are
        assert [abs(v) for v in r["after"]] == [0.0, tiny, 1.5, 0.0]
    else:
        assert r["after"] == r["before"]
