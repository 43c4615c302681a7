"""The localization integrity monitor: thresholds, hysteresis, reasons."""

import numpy as np

from orchardnav.safety.integrity import (
    GO,
    REASON_FIX_AGE,
    REASON_OFF_PATH,
    REASON_SIGMA,
    SLOW,
    STOP,
    IntegrityParams,
    init_integrity,
    integrity_step,
    speed_factor,
)

P = IntegrityParams()


def _step(st, t, sig, used=True, ey=0.0, eth=0.0):
    return integrity_step(
        st, t, np.array([sig]), np.array([used]), np.array([ey]), np.array([eth]), P
    )


def test_thresholds_and_hysteresis_on_uncertainty():
    st = init_integrity(1)
    st = _step(st, 0.0, 0.01)
    assert st.status[0] == GO
    st = _step(st, 0.1, 0.06)  # 3 sigma = 0.18 > 0.15
    assert st.status[0] == SLOW and st.reason[0] & REASON_SIGMA
    st = _step(st, 0.2, 0.09)  # 0.27 > 0.25
    assert st.status[0] == STOP
    st = _step(st, 0.3, 0.07)  # 0.21 > 0.7 * 0.25: stays stopped (hysteresis)
    assert st.status[0] == STOP
    st = _step(st, 0.4, 0.05)  # 0.15 < 0.175 -> leaves stop; 0.15 > 0.7*0.15 -> still slow
    assert st.status[0] == SLOW
    st = _step(st, 0.5, 0.02)
    assert st.status[0] == GO


def test_fix_age_off_path_and_speed_factor():
    st = init_integrity(1)
    st = _step(st, 0.0, 0.01, used=True)
    st = _step(st, 4.0, 0.01, used=False)
    assert st.status[0] == SLOW and st.reason[0] & REASON_FIX_AGE
    st = _step(st, 16.0, 0.01, used=False)
    assert st.status[0] == STOP
    st = _step(st, 16.1, 0.01, used=True, ey=10.0)
    assert st.status[0] == STOP and st.reason[0] & REASON_OFF_PATH
    np.testing.assert_allclose(speed_factor(np.array([GO, SLOW, STOP]), P), [1.0, 0.5, 0.0])


def test_nan_inputs_stop():
    st = _step(init_integrity(1), 0.0, np.nan)
    assert st.status[0] == STOP
