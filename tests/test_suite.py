"""The suite's own rules (tests/conftest.py): one LLVM per process, and what a test that
needs a system package does where it is missing: it is skipped, naming the package to
install; in CI it fails."""

import importlib.util
import sys

import conftest
import pytest


def test_triton_is_hidden_from_the_test_process():
    """Mesa's llvmpipe draws in this process; triton's LLVM beside it segfaults. An
    optimizer loads torch._dynamo, which probes for triton: it finds none."""
    import torch

    torch.optim.AdamW(torch.nn.Linear(2, 2).parameters())
    assert importlib.util.find_spec("triton") is None
    assert sys.modules.get("triton") is None


@pytest.mark.parametrize(
    "ci, outcome", [("", pytest.skip.Exception), ("true", pytest.fail.Exception)]
)
def test_a_missing_system_package_is_a_skip_naming_it_and_in_ci_a_failure(monkeypatch, ci, outcome):
    monkeypatch.setitem(conftest.SYSTEM, "nothing", ("a tool", "a-package", lambda: False))
    monkeypatch.setattr(conftest, "_present", {})
    monkeypatch.setattr(conftest, "_missing", set())
    monkeypatch.setenv("CI", ci)
    with pytest.raises(outcome, match="a tool is not installed: sudo apt install a-package"):
        conftest.require("nothing")
