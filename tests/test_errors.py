"""The package's exception types: one MissingDependencyError for every missing optional dependency."""

import sys

import pytest

from dsd_bench.errors import DSDBenchError, MissingDependencyError


def test_needs_names_the_package_and_the_extra():
    err = MissingDependencyError.needs("--backend ray", "ray", "ray")
    assert isinstance(err, DSDBenchError) and isinstance(err, ImportError)
    assert str(err) == "--backend ray needs ray: pip install 'dsd-bench[ray]'"
    with_detail = MissingDependencyError.needs("x", "torch", "torch", detail="No module named 'torch'")
    assert str(with_detail) == "x needs torch: pip install 'dsd-bench[torch]' (No module named 'torch')"


def test_the_old_names_are_the_one_error():
    from dsd_bench.baselines.vla.model import MissingDependencyError as from_model
    from dsd_bench.harness.extras import MissingExtraError
    from dsd_bench.wrappers.libero_config import LiberoNotInstalledError
    from dsd_bench.wrappers.libero_real import LiberoNotInstalledError as from_real

    assert from_model is MissingDependencyError and MissingExtraError is MissingDependencyError
    assert from_real is LiberoNotInstalledError and issubclass(LiberoNotInstalledError, MissingDependencyError)


def _without(monkeypatch, *modules):
    """Make ``import module`` fail (a ``None`` in ``sys.modules`` raises ImportError) for each of ``modules``."""
    for name in modules:
        monkeypatch.setitem(sys.modules, name, None)


def test_require_raises_it_for_a_missing_extra(monkeypatch):
    from dsd_bench.harness.extras import require

    _without(monkeypatch, "msgpack")
    with pytest.raises(MissingDependencyError, match=r"^a served policy needs the 'msgpack' package: "
                                                     r"pip install 'dsd-bench\[serve\]' \(import of msgpack halted"):
        require("msgpack", "serve", "a served policy")


def test_missing_torch_and_sb3_raise_it(monkeypatch):
    from dsd_bench.baselines.vla.model import require_torch
    from dsd_bench.baselines.rl.policy import require_sb3

    _without(monkeypatch, "torch", "stable_baselines3")
    with pytest.raises(MissingDependencyError, match=r"^the reference VLA policy needs torch and safetensors: "
                                                     r"pip install 'dsd-bench\[torch\]'"):
        require_torch()
    with pytest.raises(MissingDependencyError, match=r"^dsd_bench.baselines.rl.train needs Stable-Baselines3: "
                                                     r"pip install 'dsd-bench\[rl\]'"):
        require_sb3()


def test_caused_by_ctrl_c_follows_the_cause_and_the_context_chains_and_stops_on_a_cycle():
    from dsd_bench.errors import caused_by_ctrl_c

    def raised(make):
        try:
            make()
        except BaseException as exc:   # noqa: BLE001 - the test inspects whatever came out
            return exc

    def during_interrupt_cleanup():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise OSError("closing a worker failed")   # __context__: the interrupt

    def chained_twice():
        try:
            during_interrupt_cleanup()
        except OSError as exc:
            raise RuntimeError("wrapped again") from exc

    assert caused_by_ctrl_c(KeyboardInterrupt()) and caused_by_ctrl_c(raised(during_interrupt_cleanup))
    assert caused_by_ctrl_c(raised(chained_twice))
    a, b = ValueError("a"), ValueError("b")
    a.__cause__, b.__cause__ = b, a
    assert not caused_by_ctrl_c(a) and not caused_by_ctrl_c(ValueError("plain"))
