"""``cosim plc serve`` as a subprocess: it serves S7 on the given address; bad files exit 1 clearly."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import snap7
from plc.plc_support import GRID_YAML

COSIM = [sys.executable, "-m", "cosim.cli"]


def test_serve_answers_s7_clients(free_tcp_port: int) -> None:
    proc = subprocess.Popen(
        [*COSIM, "plc", "serve", str(GRID_YAML), "--s7", f"127.0.0.1:{free_tcp_port}", "--duration", "20"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    client = snap7.Client()
    try:
        deadline = time.monotonic() + 15
        while True:
            try:
                client.connect("127.0.0.1", 0, 1, free_tcp_port)
                break
            except Exception:
                assert proc.poll() is None, proc.stderr.read()
                assert time.monotonic() < deadline, "the server did not come up"
                time.sleep(0.1)
        assert client.db_read(1, 6, 1)[0] == 1  # sys.cpu_state: RUN
        client.db_write(1, 0, bytearray(struct.pack(">i", 25)))  # sys.advance
        assert struct.unpack(">i", client.db_read(1, 8, 4))[0] == 25
        client.disconnect()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=15)
    assert f"S7      127.0.0.1:{free_tcp_port}" in out
    assert "stopped after 25 cycles" in out


def test_bad_file_exits_1_naming_it(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "name: x\nprogram: plc_emulator.programs.grid_task:GridTaskProgram\n"
        "tags:\n  - {name: a, address: DB10.DBQ4:REAL}\n"
    )
    result = subprocess.run(
        [*COSIM, "plc", "serve", str(bad), "--s7", "127.0.0.1:0", "--duration", "0.1"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "NO_COLOR": "1"},
    )
    assert result.returncode == 1
    assert f"{bad}: tags[0] ('a').address" in result.stderr


def test_status_reads_cpu_state_and_tags() -> None:
    from plc.plc_support import PSM_YAML

    from plc_emulator.host import ServeOptions, SoftPlc

    with SoftPlc(PSM_YAML, ServeOptions(s7="127.0.0.1:0")) as plc:
        host, port = plc.s7_address
        plc.runtime.advance(3)
        result = subprocess.run(
            [
                *COSIM,
                "plc",
                "status",
                str(PSM_YAML),
                "--s7",
                f"{host}:{port}",
                "--tag",
                "sys.cycle_count",
                "--tag",
                "unit2.slide_cmd",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        plc.runtime.stop()
        stopped = subprocess.run(
            [*COSIM, "plc", "status", str(PSM_YAML), "--s7", f"{host}:{port}"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert result.returncode == 0, result.stderr
    assert "CPU RUN" in result.stdout and "CPU STOP" in stopped.stdout
    assert "sys.cycle_count" in result.stdout and " 3\n" in result.stdout
    assert "unit2.slide_cmd" in result.stdout and "2.5 m" in result.stdout
