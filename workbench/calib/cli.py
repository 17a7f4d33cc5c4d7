"""``workbench calibrate ...``: localization, Tsai camera calibration, hand/eye, grid blobs.

Hook: ``add_parser(subparsers)`` adds the ``calibrate`` command to the main parser's
subparsers; ``run(args) -> int`` executes it (0 ok, 2 bad input with a one-line message on
stderr and no output file). Results go to a calibration file (``--out``, TOML, metres;
docs/calibration.md), merged into the file when it exists.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..errors import InputError
from . import CalibrationError, tasks
from . import io as cio

SUBCOMMANDS = ("localize", "tsai", "handeye", "blobs")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``calibrate`` and its subcommands to an argparse subparsers object."""
    cal = subparsers.add_parser("calibrate", help="calibrate the work cell (robot, camera, hand/eye)",
                                description="Cell calibration (dissertation chapter 5, Appendix A). "
                                            "Writes a calibration file the work cell reads.")
    sub = cal.add_subparsers(dest="calibrate_command", metavar="{" + ",".join(SUBCOMMANDS) + "}")
    sub.required = True

    def common(p, out_help="calibration file to write or update (TOML)"):
        p.add_argument("--out", metavar="FILE", help=out_help)
        p.add_argument("--units", default="mm", choices=sorted(cio.UNITS),
                       help="length unit of the input files (default mm); the file is in metres")

    loc = sub.add_parser("localize", help="T_world_base from point pairs (Horn's quaternion method or SVD)")
    loc.add_argument("base", help="hand-tip points in the robot base frame: 'x y z' per line")
    loc.add_argument("world", help="the same points measured in the world (table) frame")
    loc.add_argument("--method", choices=("quaternion", "svd"), default="quaternion")
    common(loc)

    ts = sub.add_parser("tsai", help="camera intrinsics by Tsai's RAC (Willson's 'xw yw zw Xf Yf' files)")
    ts.add_argument("data", help="calibration points: 'xw yw zw Xf Yf' per line")
    kind = ts.add_mutually_exclusive_group()
    kind.add_argument("--coplanar", dest="coplanar", action="store_true", default=None,
                      help="coplanar method (zw = 0); default: chosen from the data")
    kind.add_argument("--noncoplanar", dest="coplanar", action="store_false", help="non-coplanar method")
    ts.add_argument("--sensor", nargs=4, type=float, metavar=("NCX", "NFX", "DX", "DY"),
                    default=tasks.TSAI_SENSOR,
                    help="sensor elements, pixels per line, element spacing x and y in mm "
                         "(default: Willson's test camera 576 576 0.023 0.023)")
    ts.add_argument("--size", nargs=2, type=int, metavar=("W", "H"), default=tasks.TSAI_SIZE,
                    help="image size in pixels (default 576 384)")
    ts.add_argument("--centre", nargs=2, type=float, metavar=("CX", "CY"),
                    help="initial image centre in pixels (default: the image middle)")
    ts.add_argument("--fix-centre", action="store_true", help="do not refine Cx, Cy")
    ts.add_argument("--sx", dest="optimize_sx", action="store_true", default=None,
                    help="refine sx also for coplanar data")
    ts.add_argument("--objective", choices=("sensor", "image"), default="sensor",
                    help="final refinement error: undistorted sensor plane (Willson) or pixels")
    ts.add_argument("--willson", action="store_true",
                    help="stop where Willson's program stops (reproduces his published numbers)")
    common(ts)

    he = sub.add_parser("handeye", help="T_hand_camera (and T_world_base) from robot and camera poses")
    he.add_argument("robot", help="robot poses, 4 x 4 matrices (count line optional)")
    he.add_argument("camera", help="grid poses in the camera frame (T_camera_world), 4 x 4 matrices")
    he.add_argument("--method", default="shah",
                    choices=("direct", "tsai", "park", "horaud", "andreff", "daniilidis", "shah", "li"),
                    help="direct = the dissertation's eq. 5.6-5.7 (needs --world-base); tsai..daniilidis "
                         "= AX = XB; shah, li = AX = ZB, which also estimate T_world_base (default shah)")
    he.add_argument("--robot-poses", choices=("hand-in-base", "base-in-hand"), default="hand-in-base",
                    help="robot matrices are T_base_hand (forward kinematics, default) or their inverses "
                         "(Tabb's robot_cali.txt)")
    he.add_argument("--world-base", metavar="FILE", help="calibration file holding T_world_base (direct)")
    he.add_argument("--compare", action="store_true", help="also run and print every other method")
    common(he)

    bl = sub.add_parser("blobs", help="ordered blob centroids of a calibration grid in an image")
    bl.add_argument("image", help="image file (PNG, JPEG, ...)")
    bl.add_argument("--grid", nargs=2, type=int, metavar=("ROWS", "COLS"), required=True)
    bl.add_argument("--pitch", type=float, help="grid spacing; with it the output has 'xw yw zw Xf Yf' lines "
                                                "ready for 'calibrate tsai'")
    bl.add_argument("--light", action="store_true", help="light blobs on a dark background")
    bl.add_argument("--mirrored", action="store_true", help="the grid is seen from its -z side")
    bl.add_argument("--out", metavar="FILE", help="points file to write (default: print)")
    return cal


# -- commands ----------------------------------------------------------------------------------
def _fmt(T: np.ndarray) -> str:
    return "\n".join("  " + " ".join(f"{v:12.6f}" for v in row) for row in T)


def _write(args, cal: cio.Calibration) -> None:
    if args.out:
        tasks.write(args.out, cal)
        print(f"wrote {args.out}")


def cmd_localize(args) -> int:
    done = tasks.localize_files(args.base, args.world, method=args.method, units=args.units)
    res = done.result
    T = done.calibration.T_world_base
    print(f"T_world_base ({args.method}, {len(res.errors)} points), metres:\n{_fmt(T)}")
    print(f"residuals: rms {res.rms:.4g} {args.units}, max {res.max_error:.4g} {args.units}")
    _write(args, done.calibration)
    return 0


def cmd_tsai(args) -> int:
    done = tasks.tsai_file(args.data, sensor=args.sensor, size=args.size, centre=args.centre,
                           coplanar=args.coplanar, fix_centre=args.fix_centre, optimize_sx=args.optimize_sx,
                           objective=args.objective, willson=args.willson, units=args.units)
    res = done.result
    kind = "coplanar" if res.coplanar else "non-coplanar"
    print(f"Tsai RAC, {kind}, {len(res.world)} points, refined: {', '.join(res.optimized)}")
    print(f"f = {res.f:.6f} {args.units}   kappa1 = {res.kappa1:.6e} 1/{args.units}^2   sx = {res.sx:.7f}")
    print(f"Cx, Cy = {res.Cx:.4f}, {res.Cy:.4f} px   T = {np.array2string(res.T, precision=4)} {args.units}")
    print(f"R (Rx, Ry, Rz) = {np.array2string(np.degrees(res.rpy), precision=4)} deg")
    print(f"reprojection error: mean {res.mean_error:.4f}  rms {res.rms_error:.4f}  max {res.max_error:.4f} px")
    _write(args, done.calibration)
    return 0


def cmd_handeye(args) -> int:
    done = tasks.handeye_files(args.robot, args.camera, method=args.method, robot_poses=args.robot_poses,
                               world_base=args.world_base, compare=args.compare, units=args.units)
    best = done.result
    stations = len(best.rotation_residuals)
    print(f"{'method':<11} {'rms rot deg':>11} {'rms trans mm':>12}   (grid pose spread over {stations} stations)")
    for r in (best, *done.compared):
        print(f"{r.method:<11} {r.rms_rotation:11.4f} {r.rms_translation * 1e3:12.4f}")
    print(f"T_hand_camera ({best.method}), metres:\n{_fmt(best.T_hand_camera)}")
    if done.calibration.T_world_base is not None:
        print(f"T_world_base ({best.method}), metres:\n{_fmt(done.calibration.T_world_base)}")
    _write(args, done.calibration)
    return 0


def _read_image(path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CalibrationError("cannot read the image (missing file or unknown format)", path=str(path))
    return img


def cmd_blobs(args) -> int:
    from .blobs import detect_grid

    rows, cols = args.grid
    res = detect_grid(_read_image(args.image), rows, cols, dark=not args.light, mirrored=args.mirrored)
    g = np.linalg.norm(res.grid_residuals, axis=1)
    print(f"{len(res.centroids)} blobs, mean area {res.areas.mean():.1f} px, threshold {res.threshold:.1f}, "
          f"homography residual rms {np.sqrt(np.mean(g ** 2)):.3f} px, max {g.max():.3f} px", file=sys.stderr)
    table = (np.column_stack([res.world_points(args.pitch), res.centroids]) if args.pitch is not None
             else res.centroids)
    text = "".join(" ".join(f"{v:.6f}" for v in row) + "\n" for row in table)
    if args.out:
        try:
            with open(args.out, "w") as f:
                f.write(text)
        except OSError as exc:
            raise CalibrationError(exc.strerror or str(exc), path=args.out) from None
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


COMMANDS = {"localize": cmd_localize, "tsai": cmd_tsai, "handeye": cmd_handeye, "blobs": cmd_blobs}


def run(args) -> int:
    """Run a parsed ``calibrate`` command. Bad input: one line on stderr, exit code 2."""
    try:
        return COMMANDS[args.calibrate_command](args)
    except InputError as exc:
        print(f"workbench: error: {exc}", file=sys.stderr)
        return exc.exit_code


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m workbench.calib.cli calibrate ...``), same as the hooked command."""
    parser = argparse.ArgumentParser(prog="workbench")
    add_parser(parser.add_subparsers(dest="command", required=True))
    return run(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
