"""``pendulum-companion params``: offline checks in-process, the live protocol against a running companion.

The live tests run the SITL stub and the companion as separate processes; the
companion serves a ground-station port (``--gcs udpin:...``) that the CLI, a
plain pymavlink client and MAVProxy talk to over real UDP.
"""

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from companion.cli import main
from companion.design import lqr
from companion.gains import GainSet, load_gainset, save_gainset
from companion.model import load_model
from companion.paramfiles import GAIN_NAMES, PND_PARAMS, format_parm, parse_qgc, read_param_file
from companion.paths import GAINS_DIR, MODEL_DIR
from companion_helpers import companion  # noqa: F401
from mavproxy_helpers import MAVPROXY, Mavproxy
from sitl_helpers import REPO, free_udp_port, sitl  # noqa: F401

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
SLUNG = GAINS_DIR / "slung_1kg_3m.yaml"


# -- offline (in-process: pure file handling, no sockets) ----------------------------------------

def test_validate_reports_ok_and_line_numbered_errors(tmp_path, capsys):
    assert main(["params", "validate", str(GAINS_DIR / "paper_table_iv.yaml")]) == 0
    bad = tmp_path / "bad.parm"
    bad.write_text("# comment\nPND_KX1 8\nPND_KX2 -15\nPND_KX2 -14\n")
    assert main(["params", "validate", str(bad)]) == 2
    assert f"{bad}:4: PND_KX2 given twice (first on line 3)" in capsys.readouterr().err
    unstable = tmp_path / "unstable.parm"
    unstable.write_text(format_parm({n: v for n, v in zip(GAIN_NAMES, [8.6, 15.6, 6.0, 0.6] * 2)}))
    assert main(["params", "validate", str(unstable)]) == 2
    assert "does not stabilise" in capsys.readouterr().err


def test_convert_round_trip_and_committed_parm_files_are_current(tmp_path):
    src = GAINS_DIR / "slung_1kg_3m.yaml"
    assert main(["params", "convert", str(src), str(tmp_path / "a.params")]) == 0
    assert main(["params", "convert", str(tmp_path / "a.params"), str(tmp_path / "b.parm")]) == 0
    assert main(["params", "convert", str(tmp_path / "b.parm"), str(tmp_path / "c.yaml")]) == 0
    np.testing.assert_array_equal(load_gainset(tmp_path / "c.yaml").K, load_gainset(src).K)
    gain_sets = sorted(GAINS_DIR.glob("*.yaml"))
    assert len(gain_sets) >= 2
    for yaml_file in gain_sets:  # every committed gain set has a current .parm made by `params convert`
        parm = yaml_file.with_suffix(".parm")
        assert parm.exists(), f"{parm} is missing"
        assert main(["params", "convert", str(yaml_file), str(tmp_path / parm.name)]) == 0
        assert (tmp_path / parm.name).read_text() == parm.read_text(), f"{parm} is stale"


# -- live -------------------------------------------------------------------------------------------

def _cli(*args, timeout=30):
    r = subprocess.run([sys.executable, "-m", "companion", "params", *map(str, args)], cwd=REPO,
                       capture_output=True, text=True, timeout=timeout)
    return r.returncode, r.stdout + r.stderr


def _gcs_client(port):
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                   dialect="ardupilotmega")
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = c.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
        if m is not None and m.get_srcComponent() == 191:
            return c
    raise AssertionError("no heartbeat from the companion on its ground-station port")


def _pv(c, cond, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = c.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=0.2)
        if m is not None and m.get_srcComponent() == 191 and cond(m):
            return m
    return None


def _statustext(c, needle, timeout=2.0):
    return _pv(c, lambda m: m.get_type() == "STATUSTEXT" and needle in m.text, timeout)


def _download(port, tmp_path, name):
    out = tmp_path / name
    rc, text = _cli("download", "--connect", f"udpout:127.0.0.1:{port}", out)
    assert rc == 0, text
    return read_param_file(out, model=load_model(MODEL_DIR / "slung_1kg_3m.yaml")).params


def _fetch(port):
    """All PND_* values through the same client the CLI uses, from this process (saves a CLI start)."""
    from companion.mavlink.paramclient import ParamClient

    client = ParamClient(f"udpout:127.0.0.1:{port}")
    try:
        client.connect(10)
        return client.fetch_all()
    finally:
        client.close()


def _start(sitl_stub, companion, port, params_file, *extra):
    comp = companion(sitl_stub.tcp_url, "--gcs", f"udpin:127.0.0.1:{port}", "--duration", "60", *extra,
                     params_file=params_file)
    comp.wait_line("autopilot system 1")
    return comp


def test_parameter_protocol_upload_all_or_nothing_and_persistence(sitl, companion, tmp_path):
    stub = sitl()
    port = free_udp_port()
    pfile = tmp_path / "pnd.json"
    comp = _start(stub, companion, port, pfile, "--gains", SLUNG)
    c = _gcs_client(port)

    # list: every PND_* parameter, REAL32, with its index and the count
    c.mav.param_request_list_send(1, 191)
    seen = {}
    while (m := _pv(c, lambda m: m.get_type() == "PARAM_VALUE", 1.0)) is not None and len(seen) < len(PND_PARAMS):
        seen[m.param_index] = (m.param_id, m.param_type, m.param_count)
    assert sorted(n for n, _, _ in seen.values()) == sorted(p.name for p in PND_PARAMS)
    assert {t for _, t, _ in seen.values()} == {M.MAV_PARAM_TYPE_REAL32}
    assert {k for _, _, k in seen.values()} == {len(PND_PARAMS)}
    # read by index, and by name addressed to component 0
    c.mav.param_request_read_send(1, 191, b"", 3)
    assert _pv(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == 3).param_id == seen[3][0]
    c.mav.param_request_read_send(1, 0, b"PND_TIMEOUT", -1)
    assert _pv(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "PND_TIMEOUT").param_value == 0.5
    # set: accepted, out of range refused, destabilising gain refused with the reason
    c.mav.param_set_send(1, 191, b"PND_ACC_MAX", 2.5, M.MAV_PARAM_TYPE_REAL32)
    assert _pv(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "PND_ACC_MAX").param_value == 2.5
    c.mav.param_set_send(1, 191, b"PND_ACC_MAX", 50.0, M.MAV_PARAM_TYPE_REAL32)
    assert _pv(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "PND_ACC_MAX").param_value == 2.5
    assert _statustext(c, "outside") is not None
    kx2 = float(load_gainset(SLUNG).K[0, 1])
    c.mav.param_set_send(1, 191, b"PND_KX2", -kx2, M.MAV_PARAM_TYPE_REAL32)
    echo = _pv(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "PND_KX2")
    assert echo.param_value == pytest.approx(kx2, rel=1e-6)
    assert _statustext(c, "unstable") is not None
    c.close()

    # upload refused before sending: destabilising on its own model
    bad = tmp_path / "bad.parm"
    bad.write_text(format_parm({n: v for n, v in zip(GAIN_NAMES, [8.6, 15.6, 6.0, 0.6] * 2)}))
    rc, text = _cli("upload", bad, "--connect", f"udpout:127.0.0.1:{port}")
    assert rc == 2 and "does not stabilise" in text
    # upload that the companion refuses half-way (stable on Table I, not on the slung model it flies):
    # everything sent is put back
    wrong = tmp_path / "wrong_model.parm"
    wrong.write_text(format_parm({n: v for n, v in zip(GAIN_NAMES, [0.5, -1.0, 1.0, 0.5] * 2)},
                                 {"model": "model/ur_paper.yaml"}))
    rc, text = _cli("upload", wrong, "--connect", f"udpout:127.0.0.1:{port}")
    assert rc == 1 and "REFUSED" in text and "every value sent before it was put back" in text, text
    now = _fetch(port)
    np.testing.assert_allclose([now[n] for n in GAIN_NAMES], load_gainset(SLUNG).K.reshape(8), rtol=1e-6)
    assert now["PND_ENABLE"] == 1.0
    # a good upload (YAML), every echo checked; download round trip through .params
    model = load_model(MODEL_DIR / "slung_1kg_3m.yaml")
    new = GainSet.from_design("slung_alt", lqr(model, [1, 100, 3, 10], 1.0), model_file="model/slung_1kg_3m.yaml")
    save_gainset(new, tmp_path / "slung_alt.yaml")
    rc, text = _cli("upload", tmp_path / "slung_alt.yaml", "--connect", f"udpout:127.0.0.1:{port}")
    assert rc == 0 and "every echo matched" in text, text
    got = _download(port, tmp_path, "after_upload.params")
    np.testing.assert_array_equal(np.float32([got[n] for n in GAIN_NAMES]), np.float32(new.K.reshape(8)))
    params, _, meta = parse_qgc((tmp_path / "after_upload.params").read_text())
    assert meta["component_id"] == 191 and params["PND_ACC_MAX"] == 2.5

    # persistence: a restart (no --gains) comes back with what was accepted
    comp.stop()
    _start(stub, companion, port, pfile)
    back = _fetch(port)
    assert {n: float(np.float32(v)) for n, v in back.items()} == {n: float(np.float32(v)) for n, v in got.items()}


@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed")
def test_mavproxy_param_load_against_the_companion(sitl, companion, tmp_path):
    stub = sitl()
    port = free_udp_port()
    _start(stub, companion, port, tmp_path / "pnd.json")
    parm = tmp_path / "limits.parm"
    parm.write_text("# written for MAVProxy\nPND_ACC_MAX,1.5\nPND_ANG_MAX 0.4\n")
    with Mavproxy(["--master", f"udpout:127.0.0.1:{port}", "--target-system", "1", "--target-component", "191",
                   "--default-modules", "param,cmdlong", "--cmd", "set param_ftp 0"], tmp_path) as gcs:
        assert gcs.wait(f"Received {len(PND_PARAMS)} parameters", 30), gcs.seen
        gcs.send(f"param load {parm}")
        assert gcs.wait("Loaded 2 parameters", 10), gcs.transcript()
        # A whole gain set as a ground station loads it: damper off, load the .parm, damper on.
        gcs.send("param set PND_ENABLE 0")
        time.sleep(0.5)
        gcs.send(f"param load {GAINS_DIR / 'slung_1kg_3m.parm'}")
        assert gcs.wait("Loaded 8 parameters", 10), gcs.transcript()
        time.sleep(0.5)
        gcs.send("param set PND_ENABLE 1")
        time.sleep(0.5)
    got = _fetch(port)
    assert got["PND_ACC_MAX"] == 1.5 and got["PND_ANG_MAX"] == pytest.approx(0.4)
    np.testing.assert_array_equal(np.float32([got[n] for n in GAIN_NAMES]),
                                  np.float32(load_gainset(SLUNG).K.reshape(8)))
    assert got["PND_ENABLE"] == 1.0
