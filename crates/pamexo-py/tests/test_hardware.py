"""The supervised plant over Modbus/TCP from Python, against the device simulator on loopback."""

import pathlib
import time

import pytest

import pamexo


EXAMPLE = pathlib.Path(__file__).resolve().parents[3] / "examples" / "cpx-device.toml"


def tolerant_device(tmp_path):
    """The example device with its link bounds widened for a loaded loopback (response timeout
    25 ms, watchdog 100 ms), as the Rust loopback tests use: on two shared cores a 5 ms stall
    is common, and it is not what this test tests."""
    text = EXAMPLE.read_text()
    text = text.replace("response_timeout_ms = 5 ", "response_timeout_ms = 25 ").replace(
        "timeout_ms = 50 ", "timeout_ms = 100 "
    )
    assert "response_timeout_ms = 25 " in text and "\ntimeout_ms = 100 " in text
    path = tmp_path / "tolerant.toml"
    path.write_text(text)
    return str(path)


def test_a_plant_over_the_wire_is_supervised_and_paced_by_the_clock(tmp_path):
    device = tolerant_device(tmp_path)
    command = {"fe_ext": "exhaust", "fe_flex": "charge", "ru_uln": "block", "ru_rad": "block"}
    # a stall of this shared machine past the response timeout ends the link: up to five
    # tries, each reported; one must complete
    for attempt in range(5):
        with pamexo.DeviceSim("wrist-paper", device=device) as sim:
            plant = pamexo.Plant.over_device("wrist-paper", device=device, address=sim.address)
            assert plant.muscles == ["fe_ext", "fe_flex", "ru_uln", "ru_rad"]
            started = time.monotonic()
            try:
                obs, info = plant.step(command, 0.2)
            except pamexo.LinkError as e:
                assert "no answer within" in str(e), e
                print(f"attempt {attempt + 1}: a stall ended the link: {e}")
                time.sleep(2)
                continue
            wall = time.monotonic() - started
            events = sim.events()
        break
    else:
        pytest.fail("five tries over the wire were all ended by stalls")
    assert wall >= 0.199, wall
    assert info["applied"][1] == "charge" or info["events"], info
    if not info["events"]:
        # the flexor filled, measured over the wire
        assert obs["pressure_bar_abs"][1] > 1.5, obs
    assert any("watchdog armed" in what for _, what in events)


def test_a_link_fault_trips_the_supervisor_and_the_error_names_the_device(tmp_path):
    device = tolerant_device(tmp_path)
    # a stall past the response timeout before the fault ends the link otherwise: retried
    for attempt in range(5):
        with pamexo.DeviceSim("wrist-paper", device=device, faults=["register_error@0.05"]) as sim:
            plant = pamexo.Plant.over_device("wrist-paper", device=device, address=sim.address)
            with pytest.raises(pamexo.LinkError) as raised:
                plant.step(["block"] * 4, 0.2)
            # a failed link is not stepped again
            with pytest.raises(pamexo.LinkError, match="not stepped again") as again:
                plant.step(["block"] * 4, 0.01)
            events = sim.events()
        if "no answer within" in str(raised.value):
            print(f"attempt {attempt + 1}: a stall ended the link first: {raised.value}")
            time.sleep(2)
            continue
        break
    assert "exception answer" in str(raised.value), raised.value
    e = raised.value
    assert e.tripped is True and e.reaction is not None and "exception answer" in e.cause
    assert "communication" in str(e) and e.time_s >= 0.0
    # the coil writes still work: the safe state got through
    assert e.safe_state_confirmed is True, str(e)
    assert again.value.cause == e.cause
    # the reads fail, the coil writes still work: the host shut the supply off at once,
    # before the terminal's 100 ms watchdog
    assert any("supply shut off by the host" in w for _, w in events), events


def test_bad_device_arguments_are_refused_with_their_name():
    with pytest.raises(ValueError, match="address"):
        pamexo.Plant.over_device("wrist-paper", address="localhost")
    with pytest.raises(pamexo.LinkError, match="cannot connect"):
        # nothing listens on port 9 of loopback
        pamexo.Plant.over_device("wrist-paper", address="127.0.0.1:9")
    with pytest.raises(ValueError, match="--fault"):
        pamexo.DeviceSim("wrist-paper", faults=["melt@1"])
