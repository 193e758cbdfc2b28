"""The supervised plant over Modbus/TCP from Python, against the device simulator on loopback."""

import time

import pytest

import pamexo


def test_a_plant_over_the_wire_is_supervised_and_paced_by_the_clock():
    with pamexo.DeviceSim("wrist-paper") as sim:
        plant = pamexo.Plant.over_device("wrist-paper", address=sim.address)
        assert plant.muscles == ["fe_ext", "fe_flex", "ru_uln", "ru_rad"]
        started = time.monotonic()
        obs, info = plant.step({"fe_ext": "exhaust", "fe_flex": "charge", "ru_uln": "block", "ru_rad": "block"}, 0.2)
        wall = time.monotonic() - started
        assert wall >= 0.199, wall
        assert info["applied"][1] == "charge" or info["events"], info
        if not info["events"]:
            # the flexor filled, measured over the wire
            assert obs["pressure_bar_abs"][1] > 1.5, obs
        assert any("watchdog armed" in what for _, what in sim.events())


def test_a_link_fault_trips_the_supervisor_and_the_error_names_the_device():
    with pamexo.DeviceSim("wrist-paper", faults=["register_error@0.05"]) as sim:
        plant = pamexo.Plant.over_device("wrist-paper", address=sim.address)
        with pytest.raises(ValueError, match="exception answer"):
            plant.step(["block"] * 4, 0.2)
        # the reads fail, the coil writes still work: the host shut the supply off at once,
        # before the terminal's 50 ms watchdog
        assert any("supply shut off by the host" in w for _, w in sim.events()), sim.events()


def test_bad_device_arguments_are_refused_with_their_name():
    with pytest.raises(ValueError, match="address"):
        pamexo.Plant.over_device("wrist-paper", address="localhost")
    with pytest.raises(ValueError, match="cannot connect"):
        # nothing listens on port 9 of loopback
        pamexo.Plant.over_device("wrist-paper", address="127.0.0.1:9")
    with pytest.raises(ValueError, match="--fault"):
        pamexo.DeviceSim("wrist-paper", faults=["melt@1"])
