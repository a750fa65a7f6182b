import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.presets import PROTOTYPE_SUPPLY_FIT, table_1_tests


@pytest.mark.slow  # the supply identification from Table 1, seconds
def test_prototype_supply_is_what_the_documented_fit_returns(prototype):
    """Re-run the identification of docs/model.md and compare with the stored (rounded) preset."""
    fit = bm.fit_supply_to_response_times(prototype.geometry, prototype.identified, table_1_tests(),
                                          **PROTOTYPE_SUPPLY_FIT)
    assert fit.success
    assert np.abs(fit.relative_error).max() < 0.025
    s, p = fit.supply, prototype.supply
    # C_i and C_e are well determined by Table 1; C_c and the dead volumes are not (docs/model.md):
    # what must agree for them is the response times they give. Where in that flat valley the fit
    # ends moves with the last digit of the flow function's arithmetic (measured: changes of 2 ulp
    # send C_c anywhere from 3.2e-8 to 1.1e-7 m^3/(s Pa), the response times then within 0.1 % to
    # 0.43 % of the preset's, the fit's error on Table 1 the same to 1e-5).
    assert_allclose([s.conductance_i, s.conductance_e], [p.conductance_i, p.conductance_e], rtol=0.03)
    preset_t99 = bm.identification.supply_times.simulated_response_times(
        prototype.geometry, prototype.identified, p, table_1_tests())
    assert_allclose(fit.model_t99, preset_t99, rtol=6e-3)
    assert_allclose(s.subsonic_index, p.subsonic_index, rtol=0.01)
    assert (s.critical_pressure_ratio, s.polytropic_index) == (0.5, 1.4)


def test_presets_registry(prototype):
    assert bm.PRESETS["prototype"] is prototype
    k = prototype.identified
    assert (k.k, k.c_m) == (7800.0, 0.005)
    assert_allclose(np.degrees([k.c_e, k.c_c]), [6.5, 13.0])
