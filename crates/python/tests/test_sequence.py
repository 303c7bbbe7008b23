"""Sequences from Python: the temporal filter, pickling, supersampling, and the three stages of
``hdrtm sequence`` on a local process pool and on a Dask ``LocalCluster`` of 2 worker
processes, all byte-identical to the CLI."""

from __future__ import annotations

import pickle
import subprocess
from pathlib import Path

import numpy as np
import pytest

import hdrtm
import hdrtm.dask

W, H, N = 48, 32, 8


def _frames(tmp_path: Path) -> str:
    """N frames of a scene with a small light blinking every other frame."""
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    base = (0.05 + 2.0 * x / W * (1.0 + 0.5 * np.sin(y / 5.0)))[..., None] * np.array(
        [1.1, 1.0, 0.8], np.float32
    )
    for i in range(N):
        img = np.ascontiguousarray(base, dtype=np.float32)
        if i % 2:
            img[2:6, 2:6] = 1e4
        hdrtm.write(tmp_path / f"f_{i:03d}.pfm", img)
    return str(tmp_path / "f_%03d.pfm")


def _outputs(tmp_path: Path, prefix: str) -> list[bytes]:
    return [(tmp_path / f"{prefix}{i:03d}.png").read_bytes() for i in range(N)]


def test_estimate_pickles_and_round_trips_through_json(scene: np.ndarray) -> None:
    est = hdrtm.estimate(scene, max_contrast=60)
    again = pickle.loads(pickle.dumps(est))
    assert again == est
    assert again.params == est.params
    assert hdrtm.Estimate.from_json(est.to_json()) == est
    with pytest.raises(ValueError, match="JSON"):
        hdrtm.Estimate.from_json("{not json")


def test_filter_estimates(scene: np.ndarray) -> None:
    one = [hdrtm.estimate(scene)]
    assert hdrtm.filter_estimates(one) == one, "one frame comes back unchanged"
    blink = [hdrtm.estimate(scene * (100.0 if i % 2 else 1.0)) for i in range(20)]
    own = np.log([e.adaptation for e in blink])
    flt = np.log([e.adaptation for e in hdrtm.filter_estimates(blink)])
    assert np.abs(np.diff(flt)).max() < 0.1 * np.abs(np.diff(own)).max()
    with pytest.raises(ValueError, match="filter"):
        hdrtm.filter_estimates(blink, filter="median")
    with pytest.raises(ValueError, match="fps"):
        hdrtm.filter_estimates(blink, fps=0)


def test_supersample_of_repeated_pixels_equals_the_plain_image(scene: np.ndarray) -> None:
    n = 3
    big = np.ascontiguousarray(np.repeat(np.repeat(scene, n, axis=0), n, axis=1))
    plain = hdrtm.tonemap(scene, sample_fraction=1.0)
    ss = hdrtm.tonemap(big, supersample=n, sample_fraction=1.0)
    assert ss.shape == plain.shape
    assert np.array_equal(ss, plain)
    with pytest.raises(ValueError, match="supersample"):
        hdrtm.tonemap(scene, supersample=2)


def test_sequence_local_pool_dask_cluster_and_cli_agree(tmp_path: Path, hdrtm_bin: Path) -> None:
    distributed = pytest.importorskip("distributed")
    pattern = _frames(tmp_path)

    local = hdrtm.dask.tonemap_sequence(pattern, str(tmp_path / "local_%03d.png"), workers=2)
    assert len(local) == N
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    with cluster, distributed.Client(cluster) as client:
        on_cluster = hdrtm.dask.tonemap_sequence(
            pattern, str(tmp_path / "dask_%03d.png"), client=client
        )
    assert on_cluster == local
    subprocess.run(
        [str(hdrtm_bin), "sequence", pattern, "-o", str(tmp_path / "cli_%03d.png"), "-q"],
        check=True,
    )
    assert _outputs(tmp_path, "local_") == _outputs(tmp_path, "dask_") == _outputs(tmp_path, "cli_")


def test_sequence_skips_done_frames_and_names_outputs(tmp_path: Path) -> None:
    pattern = _frames(tmp_path)
    frames = hdrtm.dask.expand_frames(pattern)
    assert [Path(f).name for f in frames] == [f"f_{i:03d}.pfm" for i in range(N)]
    assert hdrtm.dask.output_paths(frames, "o/%05d.png")[3] == "o/00003.png"
    with pytest.raises(ValueError, match="one file"):
        hdrtm.dask.output_paths(frames, "one.png")
    marker = tmp_path / "s_000.png"
    marker.write_bytes(b"marker")
    hdrtm.dask.tonemap_sequence(pattern, str(tmp_path / "s_%03d.png"), workers=1)
    assert marker.read_bytes() == b"marker"
    assert (tmp_path / "s_001.png").stat().st_size > 100
    hdrtm.dask.tonemap_sequence(pattern, str(tmp_path / "s_%03d.png"), workers=1, force=True)
    assert marker.read_bytes() != b"marker"
    with pytest.raises(FileNotFoundError):
        hdrtm.dask.expand_frames(str(tmp_path / "none_%04d.exr"))


@pytest.mark.parametrize(
    ("flags", "kwargs"),
    [
        (
            ["--operator", "drago2003", "--op-param", "bias=0.7"],
            {"operator": "drago2003", "operator_params": {"bias": 0.7}},
        ),
        (["--supersample", "2"], {"supersample": 2}),
    ],
)
def test_sequence_operator_and_supersample_match_the_cli(
    tmp_path: Path, hdrtm_bin: Path, flags: list[str], kwargs: dict
) -> None:
    pattern = _frames(tmp_path)
    hdrtm.dask.tonemap_sequence(pattern, str(tmp_path / "py_%03d.png"), workers=1, **kwargs)
    subprocess.run(
        [str(hdrtm_bin), "sequence", pattern, "-o", str(tmp_path / "cli_%03d.png"), "-q", *flags],
        check=True,
    )
    assert _outputs(tmp_path, "py_") == _outputs(tmp_path, "cli_")
    plain = hdrtm.dask.tonemap_sequence(pattern, str(tmp_path / "plain_%03d.png"), workers=1)
    assert len(plain) == N
    assert _outputs(tmp_path, "plain_") != _outputs(tmp_path, "py_")


def test_python_m_hdrtm_dask_takes_the_cli_flags(tmp_path: Path, hdrtm_bin: Path) -> None:
    pattern = _frames(tmp_path)
    flags = ["--operator", "reinhard2002", "--op-param", "key=0.3", "--supersample", "2"]
    assert (
        hdrtm.dask.main([pattern, "-o", str(tmp_path / "py_%03d.png"), "--workers", "1", *flags])
        == 0
    )
    subprocess.run(
        [str(hdrtm_bin), "sequence", pattern, "-o", str(tmp_path / "cli_%03d.png"), "-q", *flags],
        check=True,
    )
    assert _outputs(tmp_path, "py_") == _outputs(tmp_path, "cli_")
    with pytest.raises(SystemExit):
        hdrtm.dask.main([pattern, "-o", str(tmp_path / "x_%03d.png"), "--op-param", "key"])
    # A bad value is the operator's own error, exit 1, nothing written.
    assert (
        hdrtm.dask.main(
            [
                pattern,
                "-o",
                str(tmp_path / "y_%03d.png"),
                "--operator",
                "reinhard2002",
                "--op-param",
                "key=-1",
            ]
        )
        == 1
    )
    assert not list(tmp_path.glob("y_*.png"))
