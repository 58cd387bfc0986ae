"""benchmarks/bench_gpu.py runs on the CPU at a tiny size: every variant trains through its loader,
AMP is reported as skipped without CUDA, and the JSON holds a throughput and a peak memory."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from tiny_run import write_tiny_video

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_gpu.py"


def test_bench_gpu_executes_on_the_cpu_at_a_tiny_size(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_gpu", SCRIPT)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    data = write_tiny_video(tmp_path / "data", frames=16)
    out = tmp_path / "gpu.json"
    bench.main(["--device", "cpu", "--data", str(data), "--height", "64", "--width", "64", "--batch-size", "2",
                "--steps", "1", "--warmup", "1", "--num-workers", "0", "--out", str(out)])
    result = json.loads(out.read_text())
    rows = {(r["variant"], r["amp"]): r for r in result["results"]}
    assert set(rows) == {(v, amp) for v in ("baseline", "row-b", "plnet") for amp in (False, True)}
    for variant in ("baseline", "row-b", "plnet"):
        assert rows[variant, True]["skipped"] == "AMP needs CUDA"
        assert rows[variant, False]["images_per_s"] > 0 and rows[variant, False]["peak_memory_mib"] > 0
    assert result["device"] == "cpu" and result["batch_size"] == 2
