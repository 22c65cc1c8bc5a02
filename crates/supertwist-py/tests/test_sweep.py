"""`supertwist.sweep`: a campaign's rows as a DataFrame, the rows `supertwist sweep` writes to results.parquet."""

import subprocess
import warnings

import pandas as pd
import pytest

import supertwist


def campaign(tmp_path, repo):
    path = tmp_path / "mini.toml"
    path.write_text(
        f'''name = "mini"
description = "two controllers on the hover, nominal and in wind"
seed = 7
controllers = ["st-smc", "pid"]
flights = ["{repo / 'mission/hover.toml'}"]
airframe = "{repo / 'sitl/x500.toml'}"
world = "realistic"

[[condition]]
name = "nominal"

[[condition]]
name = "wind"
draws = 2
[condition.set]
"world.wind.speed_m_s" = {{ uniform = [0.0, 6.0] }}
"world.wind.from_deg" = {{ uniform = [0.0, 360.0] }}
'''
    )
    return path


def test_sweep_returns_the_rows_the_binary_writes(tmp_path, repo, supertwist_bin):
    path = campaign(tmp_path, repo)
    seen = []
    out = tmp_path / "py"
    rows = supertwist.sweep(path, jobs=2, out=out, progress=False)
    assert len(rows) == 6 and set(rows["controller"]) == {"st-smc", "pid"}
    assert set(rows["condition"]) == {"nominal", "wind"}
    assert (out / "results.parquet").exists() and (out / "summary.md").exists()
    subprocess.run([str(supertwist_bin), "sweep", str(path), "--out", str(tmp_path / "bin"), "--no-figures"],
                   check=True, capture_output=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pandas 3 deprecates the fastparquet engine; it still reads the file
        written = pd.read_parquet(tmp_path / "bin" / "results.parquet", engine="fastparquet")
    assert list(rows.columns) == list(written.columns)
    keep = [c for c in rows.columns if "wall" not in c and "steps_per_second" not in c]
    def plain(frame):
        # Each reader spells an empty cell its own way (<NA>, NaN, None): compare the values, empties as None.
        frame = frame[keep].sort_values("flight").reset_index(drop=True).astype(object)
        return frame.where(frame.notna(), None)

    pd.testing.assert_frame_equal(plain(rows), plain(written))
    assert rows["rms_position_error_m"].dtype == "float64" and rows["flight"].dtype == "int64"
    assert rows["controller"].dtype == "string" and rows["divergence"].isna().all()
    # The progress callback hears the count grow to the total.
    supertwist._supertwist.sweep(str(path), str(tmp_path / "cb"), 1, False, False, lambda d, t: seen.append((d, t)))
    assert seen[-1] == (6, 6) and all(t == 6 for _, t in seen)


def test_sweep_names_the_key_of_a_bad_campaign(tmp_path, repo):
    path = campaign(tmp_path, repo)
    path.write_text(path.read_text().replace('controllers = ["st-smc", "pid"]', 'controllers = ["st-smc", "lqr"]'))
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.sweep(path, progress=False)
    assert e.value.file == str(path) and "controllers" in e.value.key


def test_a_progress_callback_that_raises_stops_the_campaign_and_is_raised(tmp_path, repo):
    path = campaign(tmp_path, repo)
    path.write_text(path.read_text().replace("draws = 2", "draws = 200"))

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        supertwist._supertwist.sweep(str(path), str(tmp_path / "out"), 1, False, False, stop)
    # The flights in the air finished and were written; the rest never flew.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rows = pd.read_parquet(tmp_path / "out" / "results.parquet", engine="fastparquet")
    assert 0 < len(rows) < 402
