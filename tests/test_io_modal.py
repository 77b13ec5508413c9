"""Imported hammer and bump logs in the modal analysis (rig.analysis), seed 000's tests.

The single-DoF decay fits (rig.analysis.modal_id, seed 000 Figs 5-6) of each struck wheel from an
imported log (sensor noise, DBC quantisation, sensor conventions undone by the MAP, resampling) agree
with the same fits on the noise-free model response that generated the log: the import preserves the
modal content, and ``rig modal`` gives the output-only modal table of the imported session.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from rig.analysis.modal_id import fit_decays
from rig.analysis.reader import read_session
from rig.cli import main
from rig.io import import_log

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
BLOWS_S = {"fl": 0.5, "fr": 3.0, "rl": 5.5, "rr": 8.0}


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location(
        "make_sample_logs_modal", ROOT / "scripts" / "make_sample_logs.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def sessions(tmp_path_factory, gen) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("modal")
    paths = {"candump": out / "hammer_can.mcap"}
    import_log(
        DATA / "fsae_hammer.log",
        map_path=ROOT / "configs/maps/fsae_daq.yaml",
        output=paths["candump"],
        dbc=ROOT / "dbc/fsae_daq.dbc",
    )
    return paths


def _own_blow(fits, t_blow: float):
    near = [f for f in fits if abs(f.t_start_s - t_blow) < 0.15]
    assert near, f"no decay found after the blow at {t_blow} s: {[round(f.t_start_s, 2) for f in fits]}"
    return near[0]


@pytest.mark.parametrize("source", ["candump"])
def test_hammer_decay_fits_survive_the_import(source: str, sessions, gen) -> None:
    """The 500 Hz unsprung accelerometers of the CAN log (the 250 Hz MoTeC export leaves about 20 samples
    of a struck wheel's decay at zeta 0.2-0.3, too few for rig.analysis's blow detector)."""
    from rig.model.modal import modes

    _car, model = gen._model()
    y = gen.hammer_outputs(model, 10000)
    session = read_session(sessions[source])
    theory = {m.name: m for m in modes(model)}
    print(
        f"\n{source}: wheel (struck)   fit on model truth      fit on imported log   (wheel-hop modes "
        + ", ".join(f"{n} {m.fn_hz:.1f} Hz" for n, m in theory.items() if n.startswith("wheel_hop"))
        + ")"
    )
    for c, t_blow in BLOWS_S.items():
        ch = session.channels[f"acc_unsprung_{c}"]
        fs = 1.0 / ch.dt_s
        step = round(ch.dt_s / gen.PHYS_DT_S)
        truth = y[model.output_names.index(f"acc_u_{c}")][::step]
        ref = _own_blow(fit_decays(truth, fs), t_blow)
        got = _own_blow(fit_decays(ch.values, fs, t0_s=ch.t0_s), t_blow)
        print(
            f"  {c:3s}                 fn {ref.fn_hz:6.2f} Hz z {ref.zeta:.3f}   fn {got.fn_hz:6.2f} Hz "
            f"z {got.zeta:.3f} +- {got.zeta_std:.3f}"
        )
        # 0.02 g noise on a ~6 g blow decaying in ~3 periods: fn to 5 %, damping to 30 %
        # (measured: fn within 4 %, damping within 19 %)
        assert got.fn_hz == pytest.approx(ref.fn_hz, rel=0.05)
        assert got.zeta == pytest.approx(ref.zeta, rel=0.30)


@pytest.mark.parametrize("name", ["hammer", "bump"])
def test_rig_modal_on_an_imported_session(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = tmp_path / f"{name}.mcap"
    import_log(
        DATA / f"fsae_{name}_motec.csv", map_path=ROOT / "configs/maps/fsae_motec.yaml", output=session
    )
    code = main(["modal", str(session)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert ("wheel_fl" if name == "hammer" else "roll") in out
