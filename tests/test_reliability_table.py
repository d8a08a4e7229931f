"""A sweep's final table is streamed: never all rows in memory, never one concatenation (issue 18).

The table is assembled from the chunk files in two streamed passes
(:func:`dualopt.sweep.write_table`). The oracle is the old in-memory path,
``pd.concat`` of every chunk sorted by run: the streamed file must equal its
CSV byte for byte, and its peak memory must stay a fraction of the table.
"""

import tracemalloc

import pandas as pd
import pytest

from dualopt import sweep as sweep_mod
from dualopt.cli import main
from dualopt.resources import ResourceError, max_memory
from test_reliability_sweep import TOML  # the tiny sweep both files run (one definition)


def write_chunks(chunk_dir, n_chunks, rows, text_width=400, columns=None):
    """Chunk files whose runs interleave (chunk c holds runs c, c + n_chunks, ...): not in run order."""
    chunk_dir.mkdir(parents=True, exist_ok=True)
    for c in range(n_chunks):
        runs = [c + n_chunks * i for i in range(rows)]
        frame = pd.DataFrame({"run": runs, "chunk": c, "alpha": [0.1 * r for r in runs],
                              "note": [f"{r}:" + "x" * text_width for r in runs],
                              "diverged": [r % 7 == 0 for r in runs], "error": ["" if r % 5 else "boom" for r in runs]})
        if columns is not None:
            frame = frame[columns(c)]
        (chunk_dir / f"chunk-{c:06d}.csv").write_text(sweep_mod._csv_text(frame))
    return list(range(n_chunks))


def oracle(chunk_dir, chunks):
    """The old path: every chunk in memory, concatenated, sorted by run."""
    frames = [sweep_mod.read_table(chunk_dir / f"chunk-{c:06d}.csv") for c in chunks]
    table = pd.concat(frames, ignore_index=True).sort_values("run", kind="stable").reset_index(drop=True)
    return sweep_mod._csv_text(table)


def traced_peak(fn):
    tracemalloc.start()
    try:
        result = fn()
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_final_table_equals_the_in_memory_path_and_its_memory_does_not_grow_with_it(tmp_path, monkeypatch):
    """Four times the rows: the CSV's peak grows by its index (16 bytes per row, 8 more to sort), not by the rows.

    The Parquet copy is left out here: it reads the CSV back in blocks (pandas' reader) into a streaming
    ``ParquetWriter``, whose memory is pyarrow's, and keeps a few KiB of metadata per row group.
    """
    monkeypatch.setattr(sweep_mod, "TABLE_BLOCK", 100)
    monkeypatch.setattr(sweep_mod, "_write_parquet", lambda csv_path, path: None)
    small = write_chunks(tmp_path / "small" / "chunks", 5, 100, text_width=400)  # 500 rows, ~0.22 MB
    large = write_chunks(tmp_path / "large" / "chunks", 20, 100, text_width=400)  # 2,000 rows, ~0.87 MB
    sweep_mod.write_table(tmp_path / "small" / "chunks", small[:2], tmp_path / "small")  # imports are not the table's
    _, peak_small = traced_peak(lambda: sweep_mod.write_table(tmp_path / "small" / "chunks", small, tmp_path / "small"))
    summary, peak_large = traced_peak(lambda: sweep_mod.write_table(tmp_path / "large" / "chunks", large,
                                                                    tmp_path / "large"))
    expected = oracle(tmp_path / "large" / "chunks", large)
    assert (tmp_path / "large" / "results.csv").read_text() == expected
    assert summary["runs"] == 2_000
    assert summary["diverged"] == sum(r % 7 == 0 for r in range(2_000))
    assert summary["errors"] == sum(r % 5 == 0 for r in range(2_000))
    grown = len(expected) - len((tmp_path / "small" / "results.csv").read_text())
    assert peak_large - peak_small < grown / 4, (peak_small, peak_large, grown)


def test_the_old_concatenating_path_fails_the_memory_bound(tmp_path):
    """The bound above can fail: gathering the chunks in memory, as the old path did, breaks it."""
    small = write_chunks(tmp_path / "small", 5, 100, text_width=400)
    large = write_chunks(tmp_path / "large", 20, 100, text_width=400)
    oracle(tmp_path / "small", small[:2])  # imports are not the table's
    text_small, peak_small = traced_peak(lambda: oracle(tmp_path / "small", small))
    text_large, peak_large = traced_peak(lambda: oracle(tmp_path / "large", large))
    assert peak_large - peak_small > (len(text_large) - len(text_small)) / 4


def test_parquet_is_written_in_row_groups_with_one_schema(tmp_path, monkeypatch):
    pq = pytest.importorskip("pyarrow.parquet")
    # chunk 0's alpha cells are integers, the others' floats: the schema unites them as float
    chunks = write_chunks(tmp_path / "chunks", 6, 50, text_width=5)
    first = sweep_mod.read_table(tmp_path / "chunks" / "chunk-000000.csv")
    first["alpha"] = first["run"]
    (tmp_path / "chunks" / "chunk-000000.csv").write_text(sweep_mod._csv_text(first))
    monkeypatch.setattr(sweep_mod, "TABLE_BLOCK", 40)
    sweep_mod.write_table(tmp_path / "chunks", chunks, tmp_path)
    meta = pq.ParquetFile(tmp_path / "results.parquet").metadata
    assert meta.num_row_groups == 8 and meta.num_rows == 300
    parquet = pd.read_parquet(tmp_path / "results.parquet")
    table = sweep_mod.read_table(tmp_path / "results.csv")
    pd.testing.assert_frame_equal(parquet, table, check_dtype=False)
    assert str(parquet["alpha"].dtype) == "float64" and parquet["run"].dtype == "int64"
    assert parquet["diverged"].dtype == bool


def test_columns_are_united_across_chunks_and_missing_cells_read_nan(tmp_path):
    def columns(c):
        return ["run", "chunk", "alpha"] if c % 2 else ["run", "chunk", "note", "error"]

    chunks = write_chunks(tmp_path / "chunks", 4, 3, text_width=2, columns=columns)
    summary = sweep_mod.write_table(tmp_path / "chunks", chunks, tmp_path)
    text = (tmp_path / "results.csv").read_text()
    assert text == oracle(tmp_path / "chunks", chunks)
    assert text.splitlines()[0] == "run,chunk,note,error,alpha"
    assert summary["runs"] == 12


def test_no_finished_chunk_gives_an_empty_table(tmp_path):
    summary = sweep_mod.write_table(tmp_path, [], tmp_path)
    assert (tmp_path / "results.csv").read_text() == "run\n" and summary["runs"] == 0
    assert len(sweep_mod.read_table(tmp_path / "results.csv")) == 0


def test_dualopt_sweep_never_concatenates_the_table(tmp_path, capsys, monkeypatch):
    """The CLI path: a spy on pd.concat (the old path called it once with every chunk)."""
    calls = []
    real = pd.concat
    monkeypatch.setattr(pd, "concat", lambda *a, **k: calls.append(len(a[0])) or real(*a, **k))
    path = tmp_path / "s.toml"
    path.write_text(TOML)
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    assert '"runs": 6' in capsys.readouterr().out
    assert not [n for n in calls if n >= 3], calls  # 3 chunks: no concatenation of them all
    table = sweep_mod.read_table(tmp_path / "o" / "results.csv")
    assert list(table["run"]) == list(range(6))


def test_the_summary_carries_what_the_table_said(tmp_path):
    done = sweep_mod.run_sweep(sweep_mod.parse_sweep({"base": {"steps": 10}, "grid": {"seed": [0, 1, 2]}}),
                               tmp_path / "o", progress=False, heatmap=False, load_table=False)
    assert isinstance(done, sweep_mod.SweepSummary)
    assert (done.runs, done.diverged, done.errors, done.failed, done.damaged) == (3, 0, 0, [], [])
    assert list(done.table()["seed"]) == [0, 1, 2]


def test_loading_the_table_is_checked_against_max_memory_before_anything_is_written(tmp_path):
    doc = {"base": {"steps": 5}, "grid": {"seed": list(range(40))}}
    from dualopt.resources import SWEEP_BYTES_PER_RUN, TABLE_BYTES_PER_RUN

    # the limit between the two estimates: streamed fits, with the table in memory does not
    with max_memory(40 * (SWEEP_BYTES_PER_RUN + TABLE_BYTES_PER_RUN // 2)):
        with pytest.raises(ResourceError) as info:
            sweep_mod.run_sweep(doc, tmp_path / "o", progress=False, heatmap=False)
        assert info.value.field == "--max-memory" and "load_table=False" in str(info.value)
        assert not (tmp_path / "o").exists()
        done = sweep_mod.run_sweep(doc, tmp_path / "o", progress=False, heatmap=False, load_table=False)
    assert done.runs == 40
