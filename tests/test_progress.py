"""Long commands say what they are doing on stderr, and keep stdout for their result."""

import json

from helpers import run_cli


def test_bench_says_its_stages_on_stderr_and_prints_json_alone():
    proc = run_cli("bench", "model", "--preset", "tiny", "--quick", "--json")
    assert "bench model: preset tiny" in proc.stderr
    assert json.loads(proc.stdout)["presets"]["tiny"]
