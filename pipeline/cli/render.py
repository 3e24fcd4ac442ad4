"""racepath render --race DIR --out clip.mp4: synthetic cockpit video of a simulated race."""

from __future__ import annotations

from pipeline.cli.args import finite_float, parse_size
from pipeline.io.atomic import check_output_file

HELP = "Render the cockpit video of a simulated race (H.264 mp4 + clip.json sidecar + per-frame pylon truth)."




def add_arguments(parser):
    parser.add_argument("--race", required=True, help="race folder written by 'racepath simulate'")
    parser.add_argument("--out", required=True, help="output video (.mp4); clip.json and clip_truth.csv beside it")
    parser.add_argument(
        "--start", type=finite_float, default=None, help="telemetry time of the first frame [s] (default: truth start)"
    )
    parser.add_argument(
        "--end", type=finite_float, default=None, help="telemetry time of the last frame [s] (default: truth end)"
    )
    parser.add_argument(
        "--video-offset",
        type=finite_float,
        default=None,
        help="camera clock ahead of the logger [s]: the clip starts at telemetry time -OFFSET (instead of --start)",
    )
    parser.add_argument("--size", default="1280x720", help="frame size WxH (default: 1280x720)")
    parser.add_argument("--fps", type=finite_float, default=30.0, help="frame rate (default: 30)")
    parser.add_argument(
        "--camera", default=None, help="camera calibration YAML/JSON (default: the built-in cockpit camera)"
    )
    parser.add_argument("--crf", type=int, default=23, help="x264 quality, lower is better (default: 23)")
    parser.add_argument("--draft", action="store_true", help="coarse 4 m ground texture: quick start for previews")


def main(args) -> int:
    from pipeline.io.camera_file import read_camera_file
    from pipeline.sim.clip import print_progress, render_clip
    from pipeline.sim.cockpit.scene import Environment

    size = parse_size(args.size)
    check_output_file(args.out)
    camera = read_camera_file(args.camera) if args.camera else None
    result = render_clip(
        args.race,
        args.out,
        size=size,
        fps=args.fps,
        start=args.start,
        end=args.end,
        video_offset=args.video_offset,
        camera=camera,
        crf=args.crf,
        progress=print_progress,
        env=Environment(texture_resolution_m=4.0) if args.draft else None,
    )
    mb = result.video.stat().st_size / 1e6
    print(f"video   {result.video}  {result.frames} frames {size[0]}x{size[1]} at {args.fps:g} fps, {mb:.1f} MB")
    print(f"offset  video_offset {result.video_offset:+.3f} s  (t_telemetry = t_pts - video_offset)")
    print(f"truth   {result.truth}, sidecar {result.sidecar}")
    print(f"speed   {result.fps_rendered:.1f} frames/s rendered and encoded ({result.seconds:.1f} s)")
    return 0
