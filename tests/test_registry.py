"""The one registry type (rig.core.registry.Registry) and what rides on it: every element type that any
diagnosis effect writes is in the model's registry, so a car holding it loads in fresh processes through
the CLI (``rig modes``, ``rig car``, ``rig sweep``, ``rig session``) without rig.diagnose ever imported
(issue 14, item 4)."""

from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from rig.core.registry import Registry
from rig.diagnose.effects import EFFECTS
from rig.errors import ConfigError, PlanError
from rig.model import ELEMENTS, Element, build_model, load_car, save_car
from rig.model.modal import modes

ROOT = Path(__file__).resolve().parents[1]
FSAE = ROOT / "configs" / "cars" / "fsae.yaml"
SMOKE = ROOT / "configs" / "tests" / "smoke.yaml"
RIG = [sys.executable, "-m", "rig"]

# ------------------------------------------------------------------------------------- the registry type


def test_lazy_entry_is_imported_on_first_get_only(tmp_path, monkeypatch):
    module = "rig_test_registry_probe"
    (tmp_path / f"{module}.py").write_text(
        "class Thing:\n    name = 'thing'\n\n    class Inner:\n        pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    reg: Registry[Any] = Registry("widget")
    reg.add_lazy("thing", module, "Thing")
    reg.add_lazy("inner", module, "Thing.Inner")
    reg.add("gear", 2)
    try:
        assert module not in sys.modules
        # asking what is there imports nothing
        assert "thing" in reg and reg.names() == ("thing", "inner", "gear") and list(reg) == list(reg.names())
        assert len(reg) == 3 and reg.get("gear") == 2
        with pytest.raises(ConfigError):
            reg.get("thin")
        assert reg.unknown("thin").startswith("unknown widget 'thin'")
        assert module not in sys.modules
        thing = reg.get("thing")
        assert module in sys.modules and thing is sys.modules[module].Thing and thing.name == "thing"
        assert reg["thing"] is thing and reg["inner"] is thing.Inner
        assert list(reg.items()) == [("thing", thing), ("inner", thing.Inner), ("gear", 2)]
        # registering the lazily named object itself is not a duplicate; another object under its name is
        assert reg.add("thing", thing) is thing
        with pytest.raises(ValueError, match="widget 'thing' is registered twice"):
            reg.add("thing", object())
    finally:
        sys.modules.pop(module, None)


def test_unknown_name_lists_the_valid_names_and_the_close_match():
    reg: Registry[int] = Registry("widget")
    reg.add("sprocket", 1)
    reg.add("gear", 2)
    with pytest.raises(ConfigError) as err:
        reg.get("sprocet", where="f.yaml: parts[0].type")
    assert str(err.value) == (
        "f.yaml: parts[0].type: unknown widget 'sprocet' (did you mean 'sprocket'?); "
        "valid widgets: sprocket, gear"
    )
    with pytest.raises(
        ConfigError, match=r"^unknown widget \['not', 'hashable'\]; valid widgets: sprocket, gear$"
    ):
        reg.get(["not", "hashable"])
    assert reg.unknown("gears", among=lambda n: n != "gear", qualifier="small") == (
        "unknown small widget 'gears'; valid small widgets: sprocket"
    )
    kinds: Registry[int] = Registry("element type", plural="types", error=PlanError)
    kinds.add("bump_stop", 1)
    with pytest.raises(PlanError, match=r"^unknown element type 'bump_stops' \(did you mean 'bump_stop'\?\); "
                       r"valid types: bump_stop$"):  # fmt: skip
        kinds.get("bump_stops")


def test_duplicate_registration_is_refused():
    reg: Registry[Any] = Registry("widget", key="kind")
    reg.add("gear", 1)
    with pytest.raises(ValueError, match="widget 'gear' is registered twice"):
        reg.add("gear", 2)
    with pytest.raises(ValueError, match="widget 'gear' is registered twice"):
        reg.add_lazy("gear", "rig.errors", "RigError")

    class Gear:
        kind = "gear"

    class Nameless:
        pass

    with pytest.raises(ValueError, match="widget 'gear' is registered twice"):
        reg.register(Gear)
    with pytest.raises(TypeError, match="needs a non-empty 'kind'"):
        reg.register(Nameless)
    assert reg["gear"] == 1 and len(reg) == 1


# ------------------------------------------------------------------------- elements and what effects write


def written_element_specs() -> dict[str, dict[str, Any]]:
    """One element spec per element type that an effect writes: each effect's ``truth`` and ``apply`` on
    fsae.yaml at an interior point of its bounds (so a new effect is covered without editing this test)."""
    car = load_car(FSAE)
    out: dict[str, dict[str, Any]] = {}
    for effect in EFFECTS.values():
        values = [p.lo + 0.37 * (p.hi - p.lo) for p in effect.params(car)]
        written = [
            *effect.truth(car, values).get("elements", []),
            *effect.apply(car, values).elements[len(car.elements) :],
        ]
        for spec in written:
            out.setdefault(spec["type"], {**spec, "name": f"test_{spec['type']}"})
    return out


WRITTEN = written_element_specs()


def test_every_element_type_an_effect_writes_is_in_the_model_registry():
    assert len(WRITTEN) >= 10  # anti-roll bar, heave spring, ... tyre lift-off: every element effect
    for type_name in WRITTEN:
        assert type_name in ELEMENTS, type_name
    for type_name, cls in ELEMENTS.items():
        assert issubclass(cls, Element) and cls.type_name == type_name


def test_the_registry_names_every_optional_element_class_and_there_are_no_others():
    import rig.model.library as library

    classes = {
        cls.type_name: cls
        for cls in vars(library).values()
        if isinstance(cls, type) and issubclass(cls, Element) and cls.__module__ == library.__name__
    }
    assert len(classes) >= 15 and dict(ELEMENTS.items()) == classes
    # no element class anywhere else in rig (the base classes and the standard elements are elements.py's)
    homes = {ROOT / "rig" / "model" / "elements.py", ROOT / "rig" / "model" / "library.py"}
    element_names = {
        node.name
        for path in homes
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.ClassDef)
    }
    strays = [
        f"{path.relative_to(ROOT)}:{node.lineno} {node.name}"
        for path in sorted((ROOT / "rig").rglob("*.py"))
        if path not in homes
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.ClassDef)
        and any(isinstance(b, ast.Name | ast.Attribute) and ast.unparse(b).split(".")[-1] in element_names
                for b in node.bases)
    ]  # fmt: skip
    assert strays == []


def _car_with(tmp_path: Path, specs: list[dict[str, Any]], name: str) -> Path:
    """fsae.yaml holding ``specs`` under ``elements:``, written as ``rig diagnose`` writes
    car_corrected.yaml (:func:`rig.model.save_car`)."""
    car = load_car(FSAE)
    path = tmp_path / f"{name}.yaml"
    save_car(dataclasses.replace(car, elements=tuple(specs)), path, header="test_registry")
    assert [e["type"] for e in load_car(path).elements] == [s["type"] for s in specs]
    return path


def _rig(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([*RIG, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_a_fresh_rig_model_knows_every_element_type_without_rig_diagnose(tmp_path):
    car = _car_with(tmp_path, list(WRITTEN.values()), "all")
    script = (
        "import json, sys\n"
        "from rig.model import ELEMENTS, build_model, load_car\n"
        "before = {'types': list(ELEMENTS), 'library': 'rig.model.library' in sys.modules}\n"
        f"model = build_model(load_car({str(car)!r}), 'full7')\n"
        "print(json.dumps({**before, 'elements': [e.name for e in model.elements],\n"
        "    'diagnose': sorted(m for m in sys.modules if m.split('.')[:2] == ['rig', 'diagnose'])}))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(WRITTEN) <= set(out["types"]) and out["types"] == list(ELEMENTS)
    assert out["library"] is False  # lazy: nothing imported until a car names an optional element
    assert out["diagnose"] == []
    for type_name in WRITTEN:
        assert any(name.startswith(f"test_{type_name}") for name in out["elements"]), type_name


@pytest.mark.parametrize("type_name", sorted(WRITTEN))
def test_a_car_holding_each_written_element_loads_in_rig_modes_and_rig_car(tmp_path, type_name):
    car = _car_with(tmp_path, [WRITTEN[type_name]], type_name)
    proc = _rig("modes", str(car), "--json")
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)["modes"]
    expected = modes(build_model(load_car(car), "full7"))
    assert [r["fn_undamped_hz"] for r in rows] == pytest.approx([m.fn_hz for m in expected], rel=1e-9)
    assert [r["fn_hz"] for r in rows] == pytest.approx([m.wn_hz for m in expected], rel=1e-9)
    proc = _rig(
        "car", str(car), "--duration", "0.3", "--sched", "none", "-i", "virtual", "-c", f"reg_{type_name}",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.splitlines()[0])
    assert summary["steps"] > 0 and summary["faults"] == []


@pytest.mark.realtime
def test_a_car_holding_every_written_element_runs_a_sweep_and_a_session(tmp_path):
    car = _car_with(tmp_path, list(WRITTEN.values()), "all")
    proc = _rig("sweep", str(car), "--vary", "front_damping=1000,2000", "--vary", "rear_damping=1500,",
                "--parallel", "serial", "--quiet", "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    sweep = json.loads(proc.stdout)
    assert sweep["n_setups"] == 2 and sweep["car_path"] == str(car)
    assert sweep["method"] == "time"  # the non-linear elements are there: no FRF shortcut
    assert {b["setup"] for b in sweep["best"]} <= {0, 1} and all(v > 0 for v in sweep["min"].values())
    out = tmp_path / "session"
    proc = _rig(
        "session", str(SMOKE), "--car", str(car), "-o", str(out), "--no-analysis", "--json", timeout=240
    )
    assert proc.returncode == 0, proc.stderr
    session = json.loads(proc.stdout)
    assert session["problems"] == [] and session["controller"]["completed"]
    assert set(session["exit_codes"].values()) == {0}
    assert session["car_summary"]["faults"] == [] and session["car_summary"]["steps"] > 0
    assert session["logger"]["frames"] > 0 and Path(session["mcap"]).stat().st_size > 0
