"""ETH/UCY readers: formats, quirks (README of the shared data) and input errors."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from comet_opt.datasets import DatasetError, merge_groups, read_groups, read_obsmat

ROW = "{f} {i} {x} 0 {y} {vx} 0 {vy}\n"


def _obsmat(tmp_path, rows, name="obsmat.txt"):
    path = tmp_path / name
    path.write_text("".join(ROW.format(f=f, i=i, x=x, y=y, vx=vx, vy=vy)
                            for f, i, x, y, vx, vy in rows))
    return path


@pytest.mark.parametrize("seq, frames, step, people, groups, grouped", [
    ("eth/seq_eth", 1448, 6, 360, 58, 159),
    ("eth/seq_hotel", 1168, 10, 390, 41, 85),
    ("ucy/zara01", 866, 10, 148, 45, 102),
])
def test_shared_sequences_match_readme_statistics(data_dir, seq, frames, step, people, groups,
                                                  grouped):
    tr = read_obsmat(data_dir / seq / "obsmat.txt")
    truth = read_groups(data_dir / seq / "groups.txt")
    assert len(tr) == frames
    assert tr.frame_step == step
    assert tr.ids.size == people
    assert len(truth) == groups
    assert sum(len(g) for g in truth) == grouped
    assert all(len(g) >= 2 for g in truth)


def test_columns_are_x_y_and_velocities(tmp_path):
    path = _obsmat(tmp_path, [(10, 2, 1.0, 2.0, 0.5, -0.5), (1, 1, 3.0, 4.0, 0.0, 1.0)])
    tr = read_obsmat(path)
    assert tr.frames.tolist() == [1, 10]
    (p,) = tr.people(0)
    assert p.id == 1 and p.position.tolist() == [3.0, 4.0] and p.velocity.tolist() == [0.0, 1.0]
    (q,) = tr.people(1)
    assert q.position.tolist() == [1.0, 2.0] and q.velocity.tolist() == [0.5, -0.5]


def test_gzip_obsmat_is_detected_by_content(tmp_path, data_dir):
    src = data_dir / "ucy" / "zara01" / "obsmat.txt"
    gz = tmp_path / "obsmat.txt"          # no .gz suffix: detection is by magic bytes
    gz.write_bytes(gzip.compress(src.read_bytes()))
    a, b = read_obsmat(src), read_obsmat(gz)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.frame, b.frame)


def test_eth_phase_change_keeps_every_frame_and_uses_modal_step(tmp_path):
    # step 6, then a gap that changes phase (3768 -> 4163 as in ETH)
    frames = [3756, 3762, 3768, 4163, 4169, 4175]
    tr = read_obsmat(_obsmat(tmp_path, [(f, 1, 0.0, 0.0, 0.0, 0.0) for f in frames]))
    assert tr.frames.tolist() == frames
    assert tr.frame_step == 6
    np.testing.assert_allclose(np.diff(tr.times)[:2], [0.4, 0.4])


def test_groups_quirks(tmp_path):
    path = tmp_path / "groups.txt"
    # count line (students03), blank and space-only lines, repeated ID, overlapping lines
    path.write_text("12\n1 2\n \n\n240 239 238 237\n241 242 238 238\n242 241\n7\n")
    assert read_groups(path) == [(1, 2), (237, 238, 239, 240, 241, 242)]


def test_merge_groups_is_order_independent():
    lines = [[5, 6], [1, 2], [2, 3], [6, 7], [9]]
    assert merge_groups(lines) == merge_groups(lines[::-1]) == [(1, 2, 3), (5, 6, 7)]


@pytest.mark.parametrize("text, fragment", [
    ("1 2 3\n", "expected 8 columns"),
    ("1 2 3 0 4 5 0 x\n", "non-numeric"),
    ("1 2 3 0 nan 5 0 6\n", "non-finite"),
    ("1.5 2 3 0 4 5 0 6\n", "integers"),
    ("1 2 3 0 4 5 0 6\n1 2 3 0 4 5 0 6\n", "appears twice"),
    ("\n\n", "no observations"),
])
def test_bad_obsmat_names_the_problem(tmp_path, text, fragment):
    path = tmp_path / "obsmat.txt"
    path.write_text(text)
    with pytest.raises(DatasetError, match=fragment):
        read_obsmat(path)


def test_bad_groups_and_missing_files(tmp_path):
    path = tmp_path / "groups.txt"
    path.write_text("1 2\n3 four\n")
    with pytest.raises(DatasetError, match=r"groups.txt:2: expected pedestrian IDs"):
        read_groups(path)
    with pytest.raises(DatasetError, match="cannot read"):
        read_obsmat(tmp_path / "missing.txt")
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(DatasetError, match="not a text file"):
        read_groups(tmp_path / "bin.txt")
