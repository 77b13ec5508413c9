"""The session analysis streams: channels are read block by block from the reader's temporary files,
derived channels and the differentiated inputs are computed per block. Its FRFs, coherence and summary
equal the whole-array path (every grid signal read whole into memory first, so derived channels,
means, the Savitzky-Golay derivative and the interpolation run on whole arrays) to 1e-9, on sessions
that span many MCAP chunks, read, build and Welch blocks, with lost and late (reordered) frames."""

from pathlib import Path

import numpy as np
import pytest

from rig.analysis import reader, streams
from rig.analysis.frf import FrfOptions
from rig.analysis.pipeline import ProcessOptions, analyse_session
from rig.analysis.reader import Grid, read_session
from rig.analysis.streams import Signal
from rig.analysis.synth import SynthOptions, excitation, simulate_roles, write_session
from rig.model import build_model, load_car

CAR = Path(__file__).resolve().parents[1] / "configs" / "cars" / "champcar_street.yaml"
OPTIONS = ProcessOptions(frf=FrfOptions(nperseg=1024), plots=False, exports=False)
CORNERS = ("fl", "fr", "rl", "rr")
DT_S = 0.001
STEP = 5
DURATION_S = 50.0
SYNTH = SynthOptions(
    chunk_size=16384,
    drop={"CarAccSprungF": [100, 101, 4000], "CarLoadF": [2500], "RigWheelpanCmdFL": [900]},
    late={"CarAccUnsprungR": [1234, 7000], "CarWheelpanF": [3001], "RigWheelpanCmdRR": [555]},
    jitter_s=0.003,
)


def _session(path: Path, kind: str) -> Path:
    """A simulated session: the nominal car under a random heave input (single-input path) or four
    independent corner inputs (multi-input path), sampled at 200 Hz, with the frames of ``SYNTH``."""
    model = build_model(load_car(CAR), "full7")
    n = round(DURATION_S / DT_S)
    u = np.zeros((len(model.input_names), n))
    for k, c in enumerate(CORNERS):
        exc = (
            excitation(kind, n, DT_S, car=model.car, seed=1)
            if kind == "heave"
            else excitation(c, n, DT_S, car=model.car, seed=k + 1)
        )
        for name in (f"zr_{c}", f"vr_{c}"):
            u[model.input_index(name)] = exc[name]
    roles = simulate_roles(model, u, DT_S, static_loads_n=model.static_corner_loads_n())
    return write_session(
        path,
        {r: v[::STEP] for r, v in roles.items()},
        metadata={"car_name": model.car.name, "plan_name": f"random_{kind}"},
        attachments={"car.yaml": CAR.read_bytes()},
        options=SYNTH,
    )


def _close(got, want, path: str = "") -> float:
    """Largest relative difference of two summary trees (floats relative to their size); other leaves
    must be equal."""
    if isinstance(want, dict):
        assert set(got) == set(want), path
        return max((_close(got[k], want[k], f"{path}/{k}") for k in want), default=0.0)
    if isinstance(want, list | tuple):
        assert len(got) == len(want), path
        return max(
            (_close(g, w, f"{path}[{i}]") for i, (g, w) in enumerate(zip(got, want, strict=True))),
            default=0.0,
        )
    if isinstance(want, float) and np.isfinite(want):
        return abs(got - want) / max(abs(want), 1e-300)
    assert got == want or (got != got and want != want), (path, got, want)
    return 0.0


def _rel(got: np.ndarray, want: np.ndarray) -> float:
    ok = np.isfinite(want)
    assert np.array_equal(ok, np.isfinite(got))
    return float(np.max(np.abs(got[ok] - want[ok])) / max(float(np.max(np.abs(want[ok]))), 1e-300))


@pytest.mark.parametrize("kind", ["heave", "corners"])
def test_streamed_analysis_equals_the_whole_array_path(kind: str, tmp_path: Path, monkeypatch) -> None:
    path = _session(tmp_path / f"{kind}.mcap", kind)
    monkeypatch.setattr(streams, "BLOCK", 1000)  # Welch feeds and passes: 10 blocks, none a block multiple
    monkeypatch.setattr(reader, "BUILD_BLOCK", 777)  # channel build blocks, gaps and late frames across them
    session = read_session(path)
    assert session.messages["CarAccSprungF"].lost == 3
    assert session.messages["CarAccUnsprungR"].reordered == 2
    assert session.messages["RigWheelpanCmdRR"].reordered == 1
    streamed = analyse_session(session, OPTIONS)
    whole_signals = Grid.signals

    def whole(self: Grid) -> list[np.ndarray]:
        out = [np.asarray(s) for s in whole_signals(self)]
        assert not any(isinstance(s, Signal) for s in out)
        return out

    monkeypatch.setattr(Grid, "signals", whole)
    full = analyse_session(read_session(path), OPTIONS)
    assert streamed.summary.estimator == ("h1" if kind == "heave" else "mimo_h1")
    for name in ("h1", "coherence", "g_xx", "g_yy"):
        assert _rel(getattr(streamed.frfs, name), getattr(full.frfs, name)) < 1e-9, name
    for name, h in full.shown.items():
        assert _rel(streamed.shown[name], h) < 1e-9, name
    assert _close(streamed.summary.to_json(), full.summary.to_json()) < 1e-9
