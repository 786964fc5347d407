#!/usr/bin/env bash
# Regenerates the tiny fixture videos in tests/fixtures/video/ with the ffmpeg CLI (Debian 12's 5.1).
# The files are committed (a few kB each); tests/video.rs checks them against the content below.
#
# Content of every clip (64x48 px, 25 fps, 25 frames unless said otherwise):
#   * black background;
#   * a green 8x8 marker fixed in the top-left corner, pixels x in [0,8), y in [0,8);
#   * a blue 8x8 marker fixed in the top-right corner, pixels x in [56,64), y in [0,8);
#   * a red 16x16 square moving right by 2 px a frame: in frame k it covers x in [2k, 2k+16),
#     y in [24, 40).
# Lossy codecs (h264, mpeg4) keep these colours only approximately; ffv1 in RGB is lossless.
set -euo pipefail
out=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/tests/fixtures/video
mkdir -p "$out"
ff() { ffmpeg -hide_banner -loglevel error -y "$@"; }

# Colours are made and composed in planar RGB so that the lossless clip holds exact 0/255 values.
scene="color=c=black:s=64x48:r=25:d=1,format=gbrp[bg];color=c=0x00ff00:s=8x8:r=25:d=1,format=gbrp[g];\
color=c=0x0000ff:s=8x8:r=25:d=1,format=gbrp[b];color=c=0xff0000:s=16x16:r=25:d=1,format=gbrp[r];\
[bg][g]overlay=x=0:y=0:format=gbrp[a];[a][b]overlay=x=56:y=0:format=gbrp[c];\
[c][r]overlay=x=50*t:y=24:eval=frame:shortest=1:format=gbrp[v]"

# h264 in mp4 with an AAC audio track (so `mocap info` has two streams to list); index first.
ff -filter_complex "$scene" -f lavfi -i "sine=frequency=440:sample_rate=44100:duration=1" \
  -map '[v]' -map 0:a -c:v libx264 -preset slow -crf 10 -pix_fmt yuv444p -bf 2 \
  -c:a aac -b:a 24k -movflags +faststart "$out/square-h264.mp4"

# mpeg4 part 2 in avi.
ff -filter_complex "$scene" -map '[v]' -c:v mpeg4 -q:v 2 -pix_fmt yuv420p "$out/square-mpeg4.avi"

# Lossless ffv1 in mkv (Matroska stores no frame count: the decoder has to count).
ff -filter_complex "$scene" -map '[v]' -c:v ffv1 -pix_fmt bgr0 "$out/square-ffv1.mkv"

# The h264 clip tagged as shot on a phone held upright: a display matrix saying "rotate 90° clockwise
# to display". Players (and mocap) show it 48 px wide and 64 px tall.
ff -i "$out/square-h264.mp4" -map 0:v -c copy -metadata:s:v:0 rotate=90 "$out/square-rot90.mp4"

# Truncated: the h264 clip cut off after 60 % of its bytes; the index (first) still promises 25 frames.
size=$(stat -c %s "$out/square-h264.mp4")
head -c $((size * 6 / 10)) "$out/square-h264.mp4" > "$out/square-truncated.mp4"

# Sound only: no video stream.
ff -f lavfi -i "sine=frequency=440:sample_rate=8000:duration=0.2" -c:a aac -b:a 16k "$out/audio-only.m4a"

# Not a video at all.
printf 'this is not a video\n' > "$out/not-a-video.mp4"
ls -l "$out"
