"""The registry mechanism: in-process registrations, entry points of an installed distribution, their origins and
every error path. The distribution is a real ``.dist-info`` folder on ``sys.path``, read by ``importlib.metadata``."""

import sys
import textwrap

import pytest

from dsd_bench.errors import ArgumentTypeError, UnknownNameError
from dsd_bench.registry import IN_PROCESS, Registry, RegistryError

GROUP = "dsd_bench.test_registry"


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """An installed distribution 'fake-plugin' 1.2.3 whose entry points name good, broken and duplicated objects."""
    (tmp_path / "fake_plugin_mod.py").write_text("GOOD = 'from the plugin'\nOTHER = 'another'\n")
    (tmp_path / "fake_plugin_broken.py").write_text("raise RuntimeError('plugin import failed')\n")
    info = tmp_path / "fake_plugin-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-plugin\nVersion: 1.2.3\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(f"""
        [{GROUP}]
        good = fake_plugin_mod:GOOD
        broken = fake_plugin_broken:X
        [{GROUP}.twice]
        same = fake_plugin_mod:GOOD
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for mod in ("fake_plugin_mod", "fake_plugin_broken"):
        sys.modules.pop(mod, None)


def test_entry_points_load_on_first_use_and_name_their_distribution(plugin):
    reg = Registry(GROUP, "thing")
    reg.register("mine", 1)
    assert reg.names() == ["broken", "good", "mine"] and "good" in reg and "nothing" not in reg
    assert "fake_plugin_mod" not in sys.modules   # listing loads nothing
    assert reg.get("good") == "from the plugin" and reg.get("mine") == 1
    assert reg.origins() == {"broken": "fake-plugin 1.2.3 (fake_plugin_broken:X)",
                             "good": "fake-plugin 1.2.3 (fake_plugin_mod:GOOD)", "mine": IN_PROCESS}


def test_an_in_process_registration_wins_over_an_entry_point(plugin):
    reg = Registry(GROUP, "thing")
    reg.register("good", "mine")
    assert reg.get("good") == "mine" and reg.origins()["good"] == IN_PROCESS
    reg.unregister("good")
    assert reg.get("good") == "from the plugin"


def test_errors_name_what_was_received_and_expected(plugin):
    reg = Registry(GROUP, "thing")
    with pytest.raises(UnknownNameError, match=r"thing 'nope': expected one of \['broken', 'good'\] \(registered "
                                               r"in process or through the 'dsd_bench.test_registry' entry-point"):
        reg.get("nope")
    with pytest.raises(RegistryError, match=r"thing 'broken': its entry point 'fake_plugin_broken:X' \(from "
                                            r"fake-plugin 1.2.3\) cannot be loaded: RuntimeError: plugin import"):
        reg.get("broken")
    reg.register("x", 1)
    with pytest.raises(RegistryError, match=r"thing 'x' is already registered \(1\); pass replace=True"):
        reg.register("x", 2)
    reg.register("x", 2, replace=True)
    assert reg.get("x") == 2
    for bad in ("", " x", 3):
        with pytest.raises(ArgumentTypeError, match=r"thing name: expected a non-empty string"):
            reg.register(bad, 1)


def test_a_check_runs_at_registration_and_on_first_load(plugin):
    def check(name, obj):
        if not isinstance(obj, str):
            raise ArgumentTypeError(f"thing {name!r}: expected a str, received {type(obj).__name__}")

    reg = Registry(GROUP, "thing", check=check)
    with pytest.raises(ArgumentTypeError, match=r"thing 'n': expected a str, received int"):
        reg.register("n", 5)
    assert reg.get("good") == "from the plugin"


def test_two_distributions_declaring_one_name_are_refused(plugin):
    info = plugin / "fake_plugin_two-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-plugin-two\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{GROUP}.twice]\nsame = fake_plugin_mod:OTHER\n")
    reg = Registry(f"{GROUP}.twice", "thing")
    with pytest.raises(RegistryError, match=r"thing 'same' is declared twice in the 'dsd_bench.test_registry.twice' "
                                            r"entry-point group: 'fake_plugin_mod:\w+' and 'fake_plugin_mod:\w+'"):
        reg.names()


def test_entry_points_are_scanned_once_until_sys_path_changes_or_refresh(plugin):
    reg = Registry(f"{GROUP}.later", "thing")
    assert reg.names() == []
    info = plugin / "fake_plugin_later-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-plugin-later\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{GROUP}.later]\nlate = fake_plugin_mod:OTHER\n")
    assert reg.names() == []   # installed into a path already scanned: cached
    reg.refresh()
    assert reg.names() == ["late"] and reg.get("late") == "another"


def test_builtins_stand_in_for_entry_points_that_no_metadata_declares(plugin):
    from dsd_bench.registry import SOURCE_CHECKOUT

    reg = Registry(GROUP, "thing", builtins={"good": "fake_plugin_mod:OTHER", "extra": "fake_plugin_mod:OTHER"})
    assert reg.get("good") == "from the plugin"   # the installed entry point wins
    assert reg.get("extra") == "another" and reg.origins()["extra"] == f"{SOURCE_CHECKOUT} (fake_plugin_mod:OTHER)"
