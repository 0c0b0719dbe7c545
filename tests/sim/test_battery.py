"""Battery core: OCV curve, drain time vs energy, current sign, charging, depletion."""

import numpy as np
import pytest

from robovac_sim.battery import (Battery, BatteryConfig, BatteryConfigError,
                                 mean_open_circuit_voltage, open_circuit_voltage)


def test_battery_ocv_monotonic_from_empty_to_full():
    cfg = BatteryConfig()
    soc = np.linspace(0, 1, 1001)
    v = open_circuit_voltage(soc, cfg)
    assert np.all(np.diff(v) > 0)
    assert v[0] == pytest.approx(9.6) and v[-1] == pytest.approx(12.6)
    assert open_circuit_voltage(-0.5, cfg) == pytest.approx(9.6)      # clipped
    assert 11.0 < mean_open_circuit_voltage(cfg) < 11.6


def test_battery_full_drain_time_matches_energy():
    p = 15.0
    cfg = BatteryConfig(idle_power_w=p, vacuum_power_w=0.0, motor_power_w_at_full_duty=0.0)
    bat = Battery(cfg)
    t, dt = 0.0, 1.0
    while not bat.depleted:
        bat.step(dt, 0.0, 0.0, False, False)
        t += dt
        assert t < 1e5
    nominal = cfg.capacity_ah * 3600 * 11.1 / p            # 3 x 3.7 V nominal
    assert t == pytest.approx(nominal, rel=0.05)
    exact = cfg.capacity_ah * 3600 * mean_open_circuit_voltage(cfg) / p
    assert t == pytest.approx(exact, rel=0.03)              # minus I^2 R losses
    assert t < exact


def test_battery_load_current_sign_and_sag():
    cfg = BatteryConfig(initial_soc=0.5)
    bat = Battery(cfg)
    bat.step(0.1, 1.0, -1.0, True, False)
    p = cfg.idle_power_w + cfg.vacuum_power_w + 2 * cfg.motor_power_w_at_full_duty
    assert bat.power_w == pytest.approx(p)
    assert bat.current < 0                                  # BatteryState: discharging < 0
    assert bat.voltage < bat.open_circuit_voltage
    assert bat.voltage * -bat.current == pytest.approx(p, rel=1e-6)
    assert bat.voltage == pytest.approx(bat.open_circuit_voltage + bat.current * 0.15, abs=0.01)
    idle = Battery(cfg)
    idle.step(0.1, float('nan'), 0.0, False, False)         # NaN duty counts as 0
    assert idle.power_w == pytest.approx(cfg.idle_power_w)
    assert -idle.current < -bat.current


def test_battery_charging_raises_soc_to_full():
    cfg = BatteryConfig(initial_soc=0.2)
    bat = Battery(cfg)
    bat.step(60.0, 0.0, 0.0, False, True)
    assert bat.current == pytest.approx(cfg.charge_current_a) and bat.soc > 0.2
    assert bat.voltage > bat.open_circuit_voltage
    t = 60.0
    while bat.soc < 1.0:
        bat.step(10.0, 0.0, 0.0, False, True)
        t += 10.0
        assert t < 6 * 3600
    cc_time = 0.6 * cfg.capacity_ah * 3600 / cfg.charge_current_a
    assert cc_time < t < 3 * cc_time                        # CC then a slower taper
    assert bat.soc == 1.0 and bat.voltage <= cfg.v_full + 1e-9
    bat.step(10.0, 0.0, 0.0, False, True)
    assert bat.current == 0.0


def test_battery_depleted_flag_stops_drain():
    bat = Battery(BatteryConfig(initial_soc=0.001))
    assert not bat.depleted
    for _ in range(100):
        bat.step(1.0, 1.0, 1.0, True, False)
    assert bat.depleted and bat.soc == 0.0 and bat.percentage == 0.0
    bat.step(1.0, 1.0, 1.0, True, False)
    assert bat.current == 0.0 and bat.voltage == pytest.approx(9.6)
    bat.step(10.0, 0.0, 0.0, False, True)                   # docking revives it
    assert not bat.depleted


@pytest.mark.parametrize('kwargs', [dict(v_empty=13.0), dict(capacity_ah=0.0),
                                    dict(initial_soc=1.5), dict(idle_power_w=-1.0),
                                    dict(cells_series=0)])
def test_battery_bad_config_raises(kwargs):
    with pytest.raises(BatteryConfigError):
        BatteryConfig(**kwargs)
    with pytest.raises(ValueError):
        BatteryConfig(**kwargs)
