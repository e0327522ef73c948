"""Long commands say what they are doing on stderr, and keep stdout for their result."""

import json


def test_bench_says_its_stages_on_stderr_and_prints_json_alone(bench_model_quick):
    proc = bench_model_quick  # `bench model --preset tiny --quick --json` (conftest)
    assert "bench model: preset tiny" in proc.stderr
    assert json.loads(proc.stdout)["presets"]["tiny"]
