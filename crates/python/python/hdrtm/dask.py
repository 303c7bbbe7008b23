"""Tone map an animation on a Dask cluster, or on a local process pool.

The same three stages as ``hdrtm sequence`` (paper section 1): estimate every frame from
about 1 % of its pixels, filter the per-frame estimates over time (``filter_estimates``),
map every frame with its filtered estimate. Each stage runs on the workers, one task per
frame, calling the Rust core; the files are read and written where the workers are, so the
paths must mean the same on every worker (a shared file system). The results are
byte-identical to ``hdrtm sequence`` with the same options.

>>> from distributed import Client                                   # doctest: +SKIP
>>> client = Client("tcp://scheduler:8786")                          # doctest: +SKIP
>>> hdrtm.dask.tonemap_sequence("render/frame_%04d.exr",             # doctest: +SKIP
...                             "png/frame_%04d.png", client=client)

From the shell: ``python -m hdrtm.dask FRAMES... -o PATTERN --scheduler tcp://host:8786``.
Without ``client`` (or ``--scheduler``) a local process pool does the work.
"""

from __future__ import annotations

import argparse
import glob
import multiprocessing
import os
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Literal, cast

from ._hdrtm import (
    Estimate,
    Params,
    estimate_file,
    filter_estimates,
    operators,
    tonemap_file,
    tonemap_video,
)

__all__ = ["expand_frames", "main", "output_paths", "tonemap_sequence"]

_PRINTF = re.compile(r"%(0?\d*)d")


def _number(path: str) -> int | None:
    m = re.search(r"(\d+)$", Path(path).stem)
    return int(m.group(1)) if m else None


def expand_frames(inputs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> list[str]:
    """The frames named by ``inputs``: files, glob patterns (``frames/*.exr``) or a printf
    pattern (``frame_%04d.exr``), in order (numbers sorted numerically)."""
    items = (
        [os.fspath(inputs)]
        if isinstance(inputs, (str, os.PathLike))
        else [os.fspath(i) for i in inputs]
    )
    frames: list[str] = []
    for item in items:
        m = _PRINTF.search(item)
        if m:
            width = int(m.group(1) or "0")
            prefix, suffix = item[: m.start()], item[m.end() :]
            found = []
            for path in glob.glob(glob.escape(prefix) + "*" + glob.escape(suffix)):
                mid = path[len(prefix) : len(path) - len(suffix)] if suffix else path[len(prefix) :]
                if mid.isdigit() and len(mid) >= width:
                    found.append((int(mid), path))
            if not found:
                raise FileNotFoundError(f"{item!r}: no frames match")
            frames.extend(p for _, p in sorted(found))
        elif any(c in item for c in "*?["):
            paths = [p for p in glob.glob(item) if os.path.isfile(p)]
            if not paths:
                raise FileNotFoundError(f"{item!r}: no frames match")
            frames.extend(
                sorted(paths, key=lambda p: (re.sub(r"\d+$", "", Path(p).stem), _number(p) or 0, p))
            )
        else:
            frames.append(item)
    return frames


def output_paths(frames: Sequence[str], pattern: str) -> list[str]:
    """Outputs for ``frames``: ``{stem}``, ``{name}``, ``{index}`` or one printf field,
    numbered like the input frames when they all carry a number, else by position (as
    ``hdrtm sequence`` names them)."""
    numbers = [_number(f) for f in frames]
    numbered = all(n is not None for n in numbers)
    outs = []
    for i, f in enumerate(frames):
        p = Path(f)
        o = pattern.replace("{stem}", p.stem).replace("{name}", p.name).replace("{index}", str(i))
        m = _PRINTF.search(o)
        if m:
            n = numbers[i] if numbered and numbers[i] is not None else i
            o = o[: m.start()] + f"{n:0{int(m.group(1) or '0')}d}" + o[m.end() :]
        elif len(frames) > 1 and o == pattern:
            raise ValueError(
                f"output {pattern!r} names one file for {len(frames)} frames: "
                "use %04d, {stem} or {index}"
            )
        outs.append(o)
    if len(set(outs)) != len(outs):
        raise ValueError("two frames would be written to the same output")
    if set(outs) & set(frames):
        raise ValueError("an output would overwrite an input")
    return outs


def _estimate_frame(src: str, params: Params) -> Estimate:
    """Stage 1 on a worker: the frame's own estimate (no output written)."""
    return estimate_file(src, params=params)


def _map_frame(src: str, dst: str, est: Estimate, options: dict[str, Any]) -> str:
    """Stage 3 on a worker: map ``src`` with exactly ``est``, write ``dst`` atomically."""
    tonemap_file(src, dst, estimate=est, **options)
    return dst


def _runner(
    client: Any, workers: int | None
) -> tuple[Callable[..., list[Any]], Callable[[], None]]:
    """``run(fn, *iterables) -> results`` on the Dask client, or on a local process pool."""
    if client is not None:

        def run_dask(fn: Callable[..., Any], *args: Iterable[Any]) -> list[Any]:
            return list(client.gather(client.map(fn, *args, pure=False)))

        return run_dask, lambda: None
    # Spawned, not forked: a fork copies the parent's thread pool in an unknown state.
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))

    def run_local(fn: Callable[..., Any], *args: Iterable[Any]) -> list[Any]:
        return list(pool.map(fn, *args))

    return run_local, lambda: pool.shutdown()


_VIDEO_OUT = (".mp4", ".mkv", ".mov", ".webm")
_VIDEO_IN = (*_VIDEO_OUT, ".m4v", ".ts", ".m2ts", ".avi", ".y4m")


def _is_video(path: str, exts: tuple[str, ...] = _VIDEO_IN) -> bool:
    """Whether ``path`` has a video extension (those ``hdrtm_pipeline::video`` reads or writes)."""
    return os.path.splitext(path)[1].lower() in exts


def tonemap_sequence(
    inputs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    output_pattern: str,
    client: Any = None,
    *,
    fps: float = 24.0,
    time_constant: float = 0.5,
    filter: Literal["zero-lag", "causal"] = "zero-lag",
    temporal: bool = True,
    force: bool = False,
    workers: int | None = None,
    bit_depth: int = 8,
    quality: int = 92,
    supersample: int = 1,
    operator: str = "barladian2005",
    operator_params: dict[str, float | tuple[float, float] | None] | None = None,
    **params: Any,
) -> list[Estimate]:
    """Tone maps a sequence: estimates every frame, filters the estimates over time
    (``filter_estimates`` with ``fps``, ``time_constant`` and ``filter``; ``temporal=False``
    maps every frame with its own estimate), maps every frame not yet written (all with
    ``force``). ``client`` is a ``distributed.Client`` (or None: a local process pool of
    ``workers`` processes). ``**params`` are ``Params`` fields; ``supersample``, ``operator``
    and ``operator_params`` are ``tonemap_file``'s (another operator makes its own estimate of
    each frame, as ``hdrtm sequence --operator`` does). Returns the estimates each frame was
    mapped with.

    One HDR video as ``inputs`` (``.mkv``, ``.mp4``, ``.mov``, ``.webm``, ...) with a video
    ``output_pattern`` runs ``tonemap_video`` (in this process: ffmpeg does the decoding and
    encoding) at the video's own frame rate."""
    if isinstance(inputs, (str, os.PathLike)) and _is_video(os.fspath(inputs)):
        if not _is_video(output_pattern, _VIDEO_OUT):
            raise ValueError(
                f"{output_pattern}: a video input goes to a video output here "
                "(.mp4, .mkv, .mov, .webm); `hdrtm sequence` also writes pictures"
            )
        return tonemap_video(
            inputs,
            output_pattern,
            time_constant=time_constant,
            filter=filter,
            temporal=temporal,
            operator=operator,
            operator_params=operator_params,
            **params,
        )
    if _is_video(output_pattern, _VIDEO_OUT):
        raise ValueError(
            f"{output_pattern}: pictures to a video: "
            f"use `hdrtm sequence FRAMES -o {output_pattern}`"
        )
    frames = expand_frames(inputs)
    outs = output_paths(frames, output_pattern)
    p = Params(**params)
    run, close = _runner(client, workers)
    try:
        own = run(_estimate_frame, frames, [p] * len(frames))
        filtered = filter_estimates(
            own, fps=fps, time_constant=time_constant if temporal else 0.0, filter=filter
        )
        todo = [i for i in range(len(frames)) if force or not os.path.exists(outs[i])]
        options = {
            "bit_depth": bit_depth,
            "quality": quality,
            "supersample": supersample,
            "operator": operator,
            "operator_params": operator_params,
        }
        run(
            _map_frame,
            [frames[i] for i in todo],
            [outs[i] for i in todo],
            [filtered[i] for i in todo],
            [options] * len(todo),
        )
    finally:
        close()
    return filtered


def _op_params(flags: Sequence[str]) -> dict[str, float | tuple[float, float] | None]:
    """``--op-param NAME=VALUE`` flags as ``operator_params`` (the operator checks names and
    ranges): VALUE is a number, ``auto`` (None) or ``LO,HI``."""
    out: dict[str, float | tuple[float, float] | None] = {}
    for f in flags:
        name, sep, value = f.partition("=")
        if not sep or not name:
            raise ValueError(f"--op-param {f!r}: expected NAME=VALUE")
        try:
            if value == "auto":
                out[name] = None
            elif "," in value:
                lo, hi = value.split(",", 1)
                out[name] = (float(lo), float(hi))
            else:
                out[name] = float(value)
        except ValueError:
            raise ValueError(
                f"--op-param {f!r}: {value!r} is not a number, 'auto' or LO,HI"
            ) from None
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hdrtm.dask``: the command line of ``tonemap_sequence``."""
    ap = argparse.ArgumentParser(prog="python -m hdrtm.dask", description=tonemap_sequence.__doc__)
    ap.add_argument("frames", nargs="+", help="files, globs or a printf pattern")
    ap.add_argument("-o", "--output", required=True, help="output pattern (%%04d, {stem}, {index})")
    ap.add_argument(
        "--scheduler",
        help="Dask scheduler, e.g. tcp://host:8786 (default: local processes)",
    )
    ap.add_argument("--workers", type=int, help="local processes (without --scheduler)")
    ap.add_argument("--fps", type=float, default=24.0)
    ap.add_argument("--time-constant", type=float, default=0.5)
    ap.add_argument("--filter", choices=["zero-lag", "causal"], default="zero-lag")
    ap.add_argument("--no-temporal", action="store_true")
    ap.add_argument("--force", action="store_true")
    ap.add_argument(
        "--operator",
        choices=list(operators),
        default="barladian2005",
        help="the operator (hdrtm's --operator); another makes its own estimate of each frame",
    )
    ap.add_argument(
        "--supersample",
        type=int,
        default=1,
        metavar="N",
        help="N by N subpixels per output pixel (hdrtm's --supersample)",
    )
    ap.add_argument(
        "--op-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="another operator's parameter: a number, 'auto' or LO,HI (hdrtm's --op-param)",
    )
    args = ap.parse_args(argv)
    try:
        op_params = _op_params(args.op_param)
    except ValueError as e:
        ap.error(str(e))
    client = None
    if args.scheduler:
        from distributed import Client

        client = Client(args.scheduler)
    try:
        ests = tonemap_sequence(
            args.frames,
            args.output,
            client,
            fps=args.fps,
            time_constant=args.time_constant,
            filter=cast(Literal["zero-lag", "causal"], args.filter),
            temporal=not args.no_temporal,
            force=args.force,
            workers=args.workers,
            supersample=args.supersample,
            operator=args.operator,
            operator_params=op_params or None,
        )
    except (OSError, ValueError) as e:
        print(f"hdrtm.dask: error: {e}", file=sys.stderr)
        return 1
    finally:
        if client is not None:
            client.close()
    print(f"{len(ests)} frames", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
