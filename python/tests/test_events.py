"""rotorcast.read / stream / info against the command line's decode and info, on real files."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

import rotorcast
from conftest import VENDORED, cli, headerless_geometry, shared


def decode_csv(path, *flags) -> np.ndarray:
    """`rotorcast decode` output as an (n, 4) int64 array of t, x, y, p."""
    text = cli("decode", path, *flags).stdout
    assert text.startswith(b"t,x,y,p\n")
    return np.loadtxt(text.splitlines()[1:], delimiter=",", dtype=np.int64).reshape(-1, 4)


def as_columns(ev: np.ndarray) -> np.ndarray:
    return np.stack([ev["t"].astype(np.int64), ev["x"], ev["y"], ev["on"]], axis=1)


def test_dtype_is_faerys_packed_layout():
    assert rotorcast.EVENTS_DTYPE.names == ("t", "x", "y", "on")
    assert rotorcast.EVENTS_DTYPE.itemsize == 13
    assert rotorcast.EVENTS_DTYPE.fields["on"][2] == "p"  # faery's title for polarity
    assert [rotorcast.EVENTS_DTYPE[n].str for n in ("t", "x", "y", "on")] == ["<u8", "<u2", "<u2", "|b1"]


def test_read_evk4_fixture_equals_decode_event_for_event():
    path = shared("events/evk4_evt3.raw")
    ev = rotorcast.read(path)
    assert ev.dtype == rotorcast.EVENTS_DTYPE
    assert len(ev) == 1_218_618
    assert int(ev["on"].sum()) == 553_295
    # The fixture's facts (decoded without a time shift), and OpenEB's shift of 11 194 368 µs.
    raw = rotorcast.read(path, time_shift=False)
    assert tuple(raw[0].tolist()) == (11_200_224, 484, 315, True)
    assert tuple(raw[-1].tolist()) == (21_968_221, 471, 350, False)
    assert int(raw["x"].sum(dtype=np.int64)) == 606_868_036
    assert int(raw["y"].sum(dtype=np.int64)) == 367_486_055
    assert np.array_equal(raw["t"] - ev["t"], np.full(len(ev), 11_194_368, dtype=np.uint64))
    np.testing.assert_array_equal(as_columns(ev), decode_csv(path))


def test_dat_and_evt3_fixtures_hold_the_same_events():
    evt3 = rotorcast.read(shared("events/evk4_evt3.raw"))
    dat = rotorcast.read(shared("events/evk4_same_as_evt3.dat"))
    assert len(dat) == len(evt3) == 1_218_618
    assert np.array_equal(dat, evt3)  # DAT times are OpenEB's shifted EVT3 times


def test_vendored_evt3_equals_decode_and_info():
    path = VENDORED / "gen41_street_evt3.raw"
    ev = rotorcast.read(path)
    assert len(ev) == 219_596 and int(ev["on"].sum()) == 115_532
    np.testing.assert_array_equal(as_columns(ev), decode_csv(path))
    assert rotorcast.info(path) == json.loads(cli("info", "--json", path).stdout)


def test_read_hdf5_equals_ground_truth_records():
    folder = VENDORED / "hdf5" / "a_small_50k"
    truth = np.fromfile(folder / "events.bin", dtype=[("x", "<u2"), ("y", "<u2"), ("p", "<i2"), ("t", "<i8")])
    ev = rotorcast.read(folder / "events.hdf5")
    assert len(ev) == len(truth) == 50_000
    assert np.array_equal(ev["t"].astype(np.int64), truth["t"])
    assert np.array_equal(ev["x"], truth["x"]) and np.array_equal(ev["y"], truth["y"])
    assert np.array_equal(ev["on"], truth["p"] == 1)


def test_time_range_keeps_exactly_the_events_inside_it_in_file_order():
    path = VENDORED / "gen41_street_evt3.raw"
    every = rotorcast.read(path)
    t0, t1 = int(every["t"][1000]), int(every["t"][150_000])
    part = rotorcast.read(path, t0, t1)
    keep = (every["t"] >= t0) & (every["t"] < t1)
    assert 100_000 < len(part) == int(keep.sum())
    assert np.array_equal(part, every[keep])
    assert np.array_equal(rotorcast.read(path, t1=t0), every[every["t"] < t0])
    assert len(rotorcast.read(path, t0=t1, t1=t0)) == 0


def test_stream_yields_bounded_chunks_that_join_into_read():
    path = VENDORED / "gen41_street_evt3.raw"
    chunks = list(rotorcast.stream(path, chunk_events=30_000))
    assert [len(c) for c in chunks[:-1]] == [30_000] * (len(chunks) - 1)
    assert 0 < len(chunks[-1]) <= 30_000
    assert np.array_equal(np.concatenate(chunks), rotorcast.read(path))
    every = rotorcast.read(path)
    t0, t1 = int(every["t"][5000]), int(every["t"][60_000])
    ranged = np.concatenate(list(rotorcast.stream(path, chunk_events=7_000, t0=t0, t1=t1)))
    assert np.array_equal(ranged, rotorcast.read(path, t0, t1))


def test_geometry_and_time_offset_follow_the_command_line(tmp_path):
    # A geometry that contradicts the header is an error, as `--geometry` is.
    with pytest.raises(rotorcast.InputError, match="contradicts") as err:
        rotorcast.read(VENDORED / "gen41_street_evt3.raw", geometry=(640, 480))
    assert err.value.exit_code == cli("info", "--geometry", "640x480", VENDORED / "gen41_street_evt3.raw", check=False).returncode == 2
    # Where the header gives none, it is taken: a 1280x720 recording read as 640x480.
    path = headerless_geometry(tmp_path)
    with pytest.warns(rotorcast.DamageWarning, match="events outside the sensor"):
        small = rotorcast.read(path, geometry=(640, 480))
    with pytest.warns(rotorcast.DamageWarning):
        dropped = rotorcast.info(path, geometry="640x480")["out_of_sensor"]
    assert len(small) == 219_596 - dropped and dropped > 0
    assert small["x"].max() < 640 and small["y"].max() < 480
    path = VENDORED / "gen41_street_evt3.raw"
    shifted = rotorcast.read(path, time_shift=False, event_time_offset_us=11_000_000)
    raw = rotorcast.read(path, time_shift=False)
    assert np.array_equal(shifted["t"], raw["t"])  # time_shift=False wins, as --no-time-shift does
    offset = rotorcast.read(path, event_time_offset_us=11_000_000)
    assert np.array_equal(offset["t"], raw["t"] - 11_000_000)


def test_truncated_file_is_damage_at_its_byte_offset_and_strict_makes_it_an_error(tmp_path):
    data = (VENDORED / "gen41_street_evt3.raw").read_bytes()
    cut = tmp_path / "cut.raw"
    cut.write_bytes(data[:-1001])  # an odd cut: the last 16-bit word is half there
    offset = len(data) - 1002
    with pytest.warns(rotorcast.DamageWarning, match=f"file ends inside a 2-byte word at byte {offset}"):
        ev = rotorcast.read(cut)
    # The events before the cut are kept, as `decode` keeps them.
    assert 200_000 < len(ev) < 219_596
    np.testing.assert_array_equal(as_columns(ev), decode_csv(cut))
    with pytest.raises(rotorcast.InputError) as err:
        rotorcast.read(cut, strict=True)
    assert isinstance(err.value, ValueError) and err.value.exit_code == 2
    assert str(cut) in str(err.value) and f"byte offset {offset}" in str(err.value)
    assert err.value.path == str(cut) and err.value.location == f"byte {offset}"
    cli_err = cli("decode", cut, "--strict", check=False)
    assert cli_err.returncode == 2 and str(err.value) in cli_err.stderr.decode()
    with pytest.raises(rotorcast.InputError, match="byte offset"):
        for _ in rotorcast.stream(cut, chunk_events=50_000, strict=True):
            pass


def test_bad_arguments_and_missing_files_are_input_errors(tmp_path):
    with pytest.raises(rotorcast.InputError, match="No such file"):
        rotorcast.read(tmp_path / "absent.raw")
    with pytest.raises(rotorcast.InputError, match="WIDTHxHEIGHT"):
        rotorcast.read(VENDORED / "gen41_street_evt3.raw", geometry="wide")
    with pytest.raises(rotorcast.InputError, match="chunk_events"):
        rotorcast.stream(VENDORED / "gen41_street_evt3.raw", chunk_events=0)
    with pytest.raises(rotorcast.InputError, match="unsigned"):
        rotorcast.read(VENDORED / "gen41_street_evt3.raw", event_time_offset_us=12_000_000)


def test_damaged_data_warns_and_strict_makes_it_an_error(tmp_path):
    # Events outside the sensor are a sign of damage: a 1280x720 recording read as 640x480.
    path = headerless_geometry(tmp_path)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        rotorcast.read(path, geometry=(640, 480))
    damage = [w for w in seen if issubclass(w.category, rotorcast.DamageWarning)]
    assert len(damage) == 1 and str(path) in str(damage[0].message)
    with pytest.raises(rotorcast.InputError) as err:
        rotorcast.read(path, geometry=(640, 480), strict=True)
    assert err.value.exit_code == cli("decode", path, "--geometry", "640x480", "--strict", check=False).returncode == 2


def test_stream_memory_stays_bounded_on_a_large_file(tmp_path):
    """A file of ~10 M events (130 MB as an array) streams in 1 M-event chunks with the peak
    resident memory growing by well under the array's size."""
    data = rotorcast.synth(tmp_path / "big", sequences=1, duration=2.0, drones="1", noise_rate=5e6, hot_pixels=0)
    path = data / "0" / "Event" / "events.raw"
    script = textwrap.dedent(f"""
        import resource, rotorcast
        def peak_mb():
            return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        chunks = rotorcast.stream({str(path)!r}, chunk_events=1 << 20)
        first = next(chunks)
        base = peak_mb()
        n = len(first) + sum(len(c) for c in chunks)
        print(n, base, peak_mb())
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    n, base, peak = out.stdout.split()
    n, growth = int(n), float(peak) - float(base)
    assert n == rotorcast.info(path)["events"] > 9_000_000, n
    array_mb = n * 13 / 2**20
    assert growth < 64, f"peak grew {growth:.1f} MB streaming {n} events ({array_mb:.0f} MB as one array)"
