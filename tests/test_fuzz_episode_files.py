"""Fuzzed episode files (issue 21): a few hundred files mutated from the tool's own template
(byte flips, truncations, zip header fields, array values, dtypes, shapes and metadata) are
imported by one CLI process under a memory cap. For each: no traceback, and either one `error:`
line naming it or, where the mutation left the content intact (a flip in a field nothing reads),
"already imported". The database never changes and memory stays bounded."""

import io
import json
import os
import re
import resource
import struct
import subprocess
import zipfile

import numpy as np
import pytest
from conftest import CLI, cli_env

from coadapt_lab.project.directory import init_project, start_design
from coadapt_lab.trials.ingest import import_files, write_template

ADDRESS_SPACE_CAP = 3 << 30  # the CLI with torch and rerun loaded maps about 2.3 GiB
RSS_LIMIT_KB = 900_000  # an import of a template-sized file peaks near 400 MB
SEED = 21


@pytest.fixture(scope="module")
def lab_and_template(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    lab, template = folder / "lab", folder / "template.npz"
    with init_project(lab, robot="daisy", seed=0, preset="quick") as project:
        start_design(project, project.design_space.original().as_dict(), "initial")
        write_template(project, template)
        assert len(import_files(project, [template], train=False).imported) == 1
    return lab, template


def _members(template) -> dict[str, np.ndarray]:
    with np.load(template) as archive:
        return {name: archive[name] for name in archive.files}


def _write_npz(fields: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in fields.items():
            data = io.BytesIO()
            np.save(data, array)
            archive.writestr(f"{name}.npy", data.getvalue())
    return buffer.getvalue()


def _byte_flips(raw: bytes, rng) -> bytes:
    data = bytearray(raw)
    for position in rng.integers(0, len(data), rng.integers(1, 9)):
        data[position] ^= int(rng.integers(1, 256))
    return bytes(data)


def _header_field(raw: bytes, rng) -> bytes:
    """One field of a local or central zip header set to an extreme value (sizes, method, flags,
    name length, offsets)."""
    data = bytearray(raw)
    signatures = [m.start() for m in re.finditer(b"PK\x01\x02|PK\x03\x04", raw)]
    start = int(rng.choice(signatures))
    central = data[start + 2] == 1
    offsets = [10, 20, 24, 28, 42] if central else [6, 8, 18, 22, 26]  # flags/method, sizes, name len
    offset = start + int(rng.choice(offsets))
    width = 2 if offset - start in (6, 8, 10, 26, 28) else 4
    value = int(rng.choice([0, 1, 0xFFFF, 0xFFFFFFFF, 99, 0x7FFFFFFF]))
    data[offset : offset + width] = (value & (0xFFFF if width == 2 else 0xFFFFFFFF)).to_bytes(width, "little")
    return bytes(data)


def _semantic(fields: dict[str, np.ndarray], rng) -> bytes:
    """A field's values, dtype, shape or the metadata changed to something no robot records."""
    fields = dict(fields)
    kind = int(rng.integers(0, 7))
    name = str(rng.choice(["observations", "actions", "base_poses"]))
    if kind == 0:  # a value beyond float32 or a non-finite one
        array = fields[name].astype(np.float64)
        array.flat[int(rng.integers(0, array.size))] = float(rng.choice([1e39, -1e300, np.inf, np.nan]))
        fields[name] = array
    elif kind == 1:  # an unsupported dtype
        fields[name] = fields[name].astype(str(rng.choice(["float16", "int8", "complex64", "U8", "bool"])))
    elif kind == 2:  # a wrong shape
        fields[name] = fields[name][:, : int(rng.integers(0, fields[name].shape[1]))]
    elif kind == 3:  # rows that do not pair up
        fields[name] = fields[name][: int(rng.integers(0, len(fields[name]) - 1))]
    elif kind == 4:  # the control rate
        fields["control_hz"] = np.float64(rng.choice([0.0, -20.0, np.inf, np.nan, 1e9]))
    elif kind == 5:  # metadata bombs and overflows
        metadata = json.loads(str(fields["metadata"]))
        choice = int(rng.integers(0, 4))
        if choice == 0:
            text = "[" * 200_000 + "]" * 200_000
        elif choice == 1:
            metadata["design_id"] = int("9" * int(rng.integers(20, 5000)))
            text = json.dumps(metadata)
        elif choice == 2:
            metadata["design"] = {k: 1e30 for k in metadata["design"]}
            text = json.dumps(metadata)
        else:
            text = json.dumps({**metadata, "notes": "x" * 2_000_000})
        fields["metadata"] = np.array(text)
    else:  # a member missing, or one more that is not .npy data
        fields.pop(str(rng.choice(["observations", "actions", "control_hz", "format_version"])))
        if rng.random() < 0.5:
            fields["extra"] = np.zeros(3)
    return _write_npz(fields)


def _fuzzed(template, folder, n: int) -> list:
    rng = np.random.default_rng(SEED)
    raw, fields = template.read_bytes(), _members(template)
    made = []
    for i in range(n):
        family = i % 4
        if family == 0:
            data = _byte_flips(raw, rng)
        elif family == 1:
            data = raw[: int(rng.integers(0, len(raw)))]
        elif family == 2:
            data = _header_field(raw, rng)
        else:
            data = _semantic(fields, rng)
        path = folder / f"fuzz-{i:03d}-{('flip', 'cut', 'header', 'value')[family]}.npz"
        path.write_bytes(data)
        made.append(path)
    huge = io.BytesIO()  # a member declaring a 1e12-row array
    header = b"{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000000, 43), }"
    with zipfile.ZipFile(huge, "w") as archive:
        archive.writestr("observations.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header)
    (folder / "fuzz-huge-shape.npz").write_bytes(huge.getvalue())
    made.append(folder / "fuzz-huge-shape.npz")
    return made


def _read(*handles) -> list[str]:
    for handle in handles:
        handle.seek(0)
    return [handle.read() for handle in handles]


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_CAP, ADDRESS_SPACE_CAP))


def test_fuzzed_files_each_get_one_line_and_leave_the_database_unchanged(lab_and_template, tmp_path):
    lab, template = lab_and_template
    files = _fuzzed(template, tmp_path, 240)
    before = (lab / "coadapt.db").read_bytes()
    with open(tmp_path / "stdout", "w+") as stdout, open(tmp_path / "stderr", "w+") as stderr:
        process = subprocess.Popen(
            [*CLI, "ingest-episodes", *map(str, files), "--no-train", "--no-record", "-p", str(lab)],
            stdout=stdout, stderr=stderr, text=True, env=cli_env(), preexec_fn=_limit_memory,
        )  # fmt: skip
        _, status, usage = os.wait4(process.pid, 0)  # this child's own peak memory
        process.returncode = os.waitstatus_to_exitcode(status)
        result = subprocess.CompletedProcess(process.args, process.returncode, *_read(stdout, stderr))
    assert result.returncode == 1, result.stderr[-2000:]
    assert "Traceback" not in result.stderr and "MemoryError" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == len(result.stderr.splitlines()), "every stderr line is an error line"
    skipped = [line for line in result.stdout.splitlines() if line.startswith("skipped ")]
    for path in files:
        mine = [line for line in errors if f"{path}:" in line]
        kept = [line for line in skipped if f"{path}:" in line and "already imported" in line]
        assert len(mine) + len(kept) == 1, (path.name, mine, kept)
    # a cut or a changed value is always refused; a flip or a header field may land where nothing
    # reads (flag bits, the local copy of sizes the central directory gives), but rarely
    for line in skipped:
        assert "-flip.npz" in line or "-header.npz" in line, line
    assert len(errors) > 0.8 * len(files), "a fuzz that mostly passes is not testing the reader"
    assert (lab / "coadapt.db").read_bytes() == before
    assert usage.ru_maxrss < RSS_LIMIT_KB, f"peak RSS {usage.ru_maxrss} kB"
