"""SIGTERM and SIGINT during a real sweep (subprocesses): a valid .partial, one line, 143 / 130."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time

import pytest

# SIGINT raises KeyboardInterrupt even when the test runner was started with SIGINT ignored
_RUN = (
    "import signal, sys\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
    "from footqp.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)
# big enough to be still running when the signal comes (~10^6 rows, several seconds)
_GRID = ["sweep", "--beta-deg", "-40:40:0.001", "--heel-height-cm", "0:11:1", "--alpha-deg",
         "10", "--no-progress", "--chunk-size", "4096"]


def _interrupt(tmp_path, out: str, signum: int):
    target = tmp_path / out
    target.write_bytes(b"old results\n")
    proc = subprocess.Popen([sys.executable, "-c", _RUN, *_GRID, "--out", str(target)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    partial_tmp = None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait until rows are being written
        tmps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        if tmps and tmps[0].stat().st_size > 200_000:
            partial_tmp = tmps[0]
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    assert partial_tmp is not None, proc.communicate()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err, target


@pytest.mark.parametrize(("signum", "code", "suffix"), [
    (signal.SIGTERM, 143, ".parquet"),  # the issue: SIGTERM left a Parquet file without footer
    (signal.SIGINT, 130, ".parquet"),  # Ctrl-C printed a KeyboardInterrupt traceback
    (signal.SIGTERM, 143, ".csv"),
])
def test_signal_leaves_a_valid_partial(tmp_path, signum, code, suffix):
    if suffix == ".parquet":
        pq = pytest.importorskip("pyarrow.parquet")
    rc, err, target = _interrupt(tmp_path, f"x{suffix}", signum)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == code, err
    assert "Traceback" not in err and len(lines) == 1, err
    name = signal.Signals(signum).name
    partial = tmp_path / f"x{suffix}.partial"
    assert lines[0].startswith(f"footqp: interrupted by {name}: the ")
    assert str(partial) in lines[0]
    assert target.read_bytes() == b"old results\n"  # the old output untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([target.name, partial.name])
    n = int(lines[0].split("the ")[1].split(" rows")[0])
    assert n > 0
    if suffix == ".parquet":
        table = pq.read_table(partial)  # the footer is there
        assert table.num_rows == n
        assert table.column("beta_deg").to_pylist()[:3] == [-40.0, -39.999, -39.998]
    else:
        with open(partial, newline="") as fh:
            rows = list(csv.reader(fh))
        assert len(rows) == 1 + n and all(len(r) == len(rows[0]) for r in rows)
        head, last = rows[0], rows[-1]
        # the last row is whole: a status and numbers (R1 may be 0: head 1 lifted off)
        assert last[head.index("status")] in ("solved", "solved-fallback")
        assert float(last[head.index("R1")]) >= 0
        assert 0 <= float(last[head.index("kkt_residual")]) <= 1e-10
        assert [float(r[head.index("beta_deg")]) for r in rows[1:4]] == [-40.0, -39.999,
                                                                          -39.998]


def test_sigterm_exit_code_is_not_a_traceback_outside_the_solve(tmp_path):
    """A SIGTERM before solving starts (reading a big table) is also one line, 143."""
    path = tmp_path / "in.csv"
    with open(path, "w") as fh:
        fh.write("beta_deg,alpha_deg\n")
        fh.write("0,10\n" * 2_000_000)
    proc = subprocess.Popen([sys.executable, "-c", _RUN, "sweep", "--cases", str(path),
                             "--out", str(tmp_path / "o.csv"), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "interrupted by SIGTERM" in err
    assert not (tmp_path / "o.csv").exists()
    assert os.path.getsize(path) > 0


def test_ctrl_c_to_the_process_group_with_workers(tmp_path):
    """Ctrl-C in a terminal reaches the Dask workers too: still one line, 130, a valid dataset."""
    pytest.importorskip("distributed")
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "parts"
    proc = subprocess.Popen([sys.executable, "-c", _RUN, *_GRID, "--workers", "2",
                             "--out", f"{out}/"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        tmps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        # the parts the workers finished are kept, in order: wait for two
        if tmps and len([p for p in tmps[0].iterdir() if p.suffix == ".parquet"]) >= 2:
            # a part on disk counts once its task's result has reached the client (the
            # client keeps only the parts it was told of): give the result time to arrive
            # (on a loaded 2-core machine the signal could beat it, and the run then
            # rightly kept nothing)
            time.sleep(1.0)
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what the terminal does
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    partial = tmp_path / "parts.partial"
    assert lines[0].startswith("footqp: interrupted by SIGINT: the ") and str(partial) in lines[0]
    n = int(lines[0].split("the ")[1].split(" rows")[0])
    table = pq.read_table(partial)
    assert table.num_rows == n > 0 and n % 4096 == 0  # whole blocks, in order
    assert table.column("beta_deg").to_pylist()[:2] == [-40.0, -39.999]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parts.partial"]
