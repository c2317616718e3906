"""The learned detector's mechanics: calibrated threshold, quiet when stationary, fast on a shift.

On HalfCheetah with a model fitted to 5,000 random transitions the surprise signal of a
gravity shift is weak (+0.25 calibration std); that end-to-end case is not yet reliable
(see docs/fast_slow.md), so these tests pin the detector on synthetic surprise streams.
"""

import pytest
import torch

from fastslow.models import GaussianEnsemble
from fastslow.switching.learned import ModelErrorDetector, surprise


def stream(n: int, shift: float, seed: int, rho: float = 0.0) -> list[float]:
    g = torch.Generator().manual_seed(seed)
    e = torch.randn(n, generator=g)
    z = torch.zeros(n)
    for t in range(n):  # AR(1): surprise is autocorrelated within an episode
        z[t] = (rho * z[t - 1] if t else 0.0) + e[t]
    return (z + shift).tolist()


@pytest.mark.parametrize("rho", [0.0, 0.5])
def test_quiet_on_stationary_surprise_and_fast_on_a_shift(rho: float) -> None:
    det = ModelErrorDetector(calibration_steps=2000)
    assert not any(det.update(z) for z in stream(2000, 0.0, seed=1, rho=rho))
    assert det.calibrated and det.threshold >= det.min_threshold
    assert not any(det.update(z) for z in stream(5000, 0.0, seed=2, rho=rho))
    flags = [det.update(z) for z in stream(1000, 1.0, seed=3, rho=rho)]
    assert any(flags)
    assert flags.index(True) < 150, flags.index(True)
    assert not det.calibrated  # it recalibrates after an alarm


def test_never_alarms_while_calibrating_or_without_a_model() -> None:
    det = ModelErrorDetector(calibration_steps=100)
    assert not any(det.update(50.0) for _ in range(100))
    assert det.model is None


def test_surprise_grows_with_the_prediction_error() -> None:
    model = GaussianEnsemble(2, 1, members=2, elites=2, hidden_size=8)
    obs, act = torch.zeros(4, 2), torch.zeros(4, 1)
    pred, rew = model.predict(obs, act, mode="mean")
    near = surprise(model, obs, act, pred, rew)
    far = surprise(model, obs, act, pred + 10.0, rew)
    assert (far > near + 3).all()
