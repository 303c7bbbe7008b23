#!/usr/bin/env bash
# HDR10 → SDR H.264 side by side: hdrtm (`hdrtm sequence clip.mkv -o out.mp4`, and with
# `--filter causal`, which decodes once) and ffmpeg's
# fixed curve (`zscale=t=linear,tonemap=hable,zscale=t=bt709`), on the same 1920×1080 clip:
# frames per second, mean TMQI over sampled frames, and the flicker measure (mean absolute
# change from one frame to the next of the mean output level). Not a test: numbers only.
#
#   bench/video/run.sh [FRAMES]        (default 96 frames, 4 s at 24 fps)
#
# The clip: a corpus OpenEXR (../shared/hdr/openexr-images/Tiles_GoldenGate.exr, or $SRC)
# scaled to 2560 wide and panned left to right, k = 179 cd/m² per unit, encoded PQ BT.2020
# 10-bit HEVC (CRF 12). Environment: HDRTM (the binary, default
# target/release/hdrtm, built when missing), SRC, OUT (default target/bench-video), EVERY
# (TMQI on every EVERY-th frame, default 12), PRESET (the x264 preset both tools encode
# with, default medium; veryfast is the one that can keep up with real time on 2 cores).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
frames="${1:-96}"
src="${SRC:-$root/../shared/hdr/openexr-images/Tiles_GoldenGate.exr}"
out="${OUT:-$root/target/bench-video}"
every="${EVERY:-12}"
hdrtm="${HDRTM:-$root/target/release/hdrtm}"
py="$root/.venv/bin/python"
[ -x "$py" ] || py="$root/bench/.venv/bin/python"
[ -x "$py" ] || py=python3
mkdir -p "$out"
if [ ! -x "$hdrtm" ]; then cargo build --release --quiet -p hdrtm-cli; fi
command -v ffmpeg >/dev/null || { echo "bench/video: needs ffmpeg (apt-get install ffmpeg)" >&2; exit 1; }

clip="$out/hdr10.mkv"
if [ ! -f "$clip" ] || [ "${REMAKE:-}" ]; then
  echo "making $frames frames of 1920x1080 HDR10 from $(basename "$src")" >&2
  ffmpeg -nostdin -v error -y -loop 1 -framerate 24 -i "$src" -frames:v "$frames" \
    -vf "format=gbrpf32le,scale=2560:-2:flags=bicubic,crop=1920:1080:x='(iw-1920)*n/$frames':y='(ih-1080)/2',\
zscale=tin=linear:pin=709:npl=179:t=smpte2084:p=2020:m=2020_ncl:r=limited,format=yuv420p10le" \
    -c:v libx265 -preset fast -crf 12 -x265-params log-level=error \
    -color_trc smpte2084 -color_primaries bt2020 -colorspace bt2020nc -color_range tv "$clip"
fi

seconds() { local t0 t1; t0=$(date +%s.%N); "$@"; t1=$(date +%s.%N); echo "$t1 - $t0" | bc -l; }

echo "timing hdrtm" >&2
preset="${PRESET:-medium}"
t_hdrtm=$(seconds "$hdrtm" sequence "$clip" -o "$out/hdrtm.mp4" -q --preset "$preset")
echo "timing hdrtm --filter causal (one decoding pass)" >&2
t_causal=$(seconds "$hdrtm" sequence "$clip" -o "$out/hdrtm-causal.mp4" -q --preset "$preset" --filter causal)
echo "timing ffmpeg zscale+tonemap=hable" >&2
t_ff=$(seconds ffmpeg -nostdin -v error -y -i "$clip" -vf \
  "zscale=t=linear:npl=100,format=gbrpf32le,zscale=p=bt709,tonemap=tonemap=hable:desat=0,zscale=t=bt709:m=bt709:r=tv,format=yuv420p" \
  -c:v libx264 -preset "$preset" -crf 18 -color_primaries bt709 -color_trc bt709 -colorspace bt709 "$out/ffmpeg.mp4")

"$py" "$root/bench/video/score.py" "$hdrtm" "$clip" "$frames" "$every" \
  "hdrtm=$out/hdrtm.mp4=$t_hdrtm" "hdrtm-causal=$out/hdrtm-causal.mp4=$t_causal" \
  "ffmpeg-hable=$out/ffmpeg.mp4=$t_ff"
