"""KITTI raw: monodepth2-format split files, ground truth from projected Velodyne scans or annotated PNGs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cream.data.readers import (
    SampleError,
    check_same_size,
    list_error,
    numbers,
    pixel_cap,
    read_depth,
    read_rgb,
    read_text,
    require_file,
    require_root,
    text_lines,
)
from cream.data.real import Inventory, RealDataModule, Record, Source
from cream.data.transforms import Frame, intrinsics_matrix
from cream.errors import CreamError

LAYOUT = "<date>/<date>_drive_NNNN_sync/image_02/data/*.png, velodyne_points/data/*.bin, <date>/calib_*.txt"
GT = {
    "velodyne": "velodyne (raw scans projected with the calibration, nearest point per pixel)",
    "annotated": "annotated (depth benchmark proj_depth/groundtruth PNGs, value / 256)",
}
SPLIT_LINE = "2011_09_26/2011_09_26_drive_0002_sync 69 l"
POSE_LINE = "1 0 0 0.1 0 1 0 0.0 0 0 1 0.5  (12 numbers: the 3x4 pose, row by row)"
# KITTI odometry's sequences 00-10 are these raw drives' frames, first to last (the odometry devkit's readme):
# poses/XX.txt line k is raw frame first + k of the drive.
ODOMETRY_DRIVES = {
    "00": ("2011_10_03/2011_10_03_drive_0027_sync", 0, 4540),
    "01": ("2011_10_03/2011_10_03_drive_0042_sync", 0, 1100),
    "02": ("2011_10_03/2011_10_03_drive_0034_sync", 0, 4660),
    "03": ("2011_09_26/2011_09_26_drive_0067_sync", 0, 800),
    "04": ("2011_09_30/2011_09_30_drive_0016_sync", 0, 270),
    "05": ("2011_09_30/2011_09_30_drive_0018_sync", 0, 2760),
    "06": ("2011_09_30/2011_09_30_drive_0020_sync", 0, 1100),
    "07": ("2011_09_30/2011_09_30_drive_0027_sync", 0, 1100),
    "08": ("2011_09_30/2011_09_30_drive_0028_sync", 1100, 5170),
    "09": ("2011_09_30/2011_09_30_drive_0033_sync", 0, 1590),
    "10": ("2011_09_30/2011_09_30_drive_0034_sync", 0, 1200),
}


class Calibration:
    """The `key: numbers` lines of a KITTI calibration file, each parsed strictly when a reader asks for it.

    A key no reader needs may hold text (calib_time: a date); a key that is read must hold exactly the
    numbers expected, all finite: nan, inf, a stray word or a short line is one error naming file and line.
    """

    def __init__(self, path: Path, lines: dict[str, tuple[int, list[str]]]) -> None:
        self.path, self.lines = path, lines

    def __contains__(self, key: str) -> bool:
        return key in self.lines

    def require(self, key: str, size: int, hint: str = "") -> np.ndarray:
        if key not in self.lines:
            why = f" ({hint})" if hint else ""
            raise CreamError(
                f"KITTI calibration {self.path}: no '{key}:' line with {size} numbers{why}; "
                "use the calibration files that came with the data"
            )
        number, fields = self.lines[key]
        expected = f"{key}: <{size} numbers>"
        return np.array(numbers(self.path, number, fields, expected, size, what="calibration value"))


def read_calib(path: Path) -> Calibration:
    """`key: numbers` lines of a KITTI calibration file (raw calib_*.txt or odometry calib.txt)."""
    require_file(
        path,
        "KITTI calibration file",
        "every date folder holds calib_cam_to_cam.txt and calib_velo_to_cam.txt",
    )
    lines = {}
    for number, line in enumerate(read_text(path, "KITTI calibration file").splitlines(), start=1):
        key, sep, value = line.partition(":")
        if sep and key.strip():
            lines[key.strip()] = (number, value.split())
    return Calibration(path, lines)


def velo_projection(date_dir: Path, cam: int) -> tuple[np.ndarray, tuple[int, int], np.ndarray]:
    """(3,4) matrix from Velodyne to the pixels of camera `cam` (2 or 3), the image size (H, W) from
    S_rect_0cam, and the camera's intrinsics (from P_rect_0cam)."""
    c2c_path, v2c_path = date_dir / "calib_cam_to_cam.txt", date_dir / "calib_velo_to_cam.txt"
    c2c, v2c = read_calib(c2c_path), read_calib(v2c_path)
    velo_to_cam0 = np.eye(4)
    velo_to_cam0[:3, :3] = v2c.require("R", 9).reshape(3, 3)
    velo_to_cam0[:3, 3] = v2c.require("T", 3)
    rect = np.eye(4)
    rect[:3, :3] = c2c.require("R_rect_00", 9).reshape(3, 3)
    P = c2c.require(f"P_rect_0{cam}", 12).reshape(3, 4)
    width, height = c2c.require(f"S_rect_0{cam}", 2)
    return P @ rect @ velo_to_cam0, (int(round(height)), int(round(width))), P[:, :3].copy()


def project_velodyne(points: np.ndarray, proj: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Depth (H,W) metres from Velodyne points (N,>=3): the nearest point wins where several hit a pixel."""
    height, width = size
    x, y, z = (points[:, k].astype(np.float64) for k in range(3))
    # Row by row, not a matmul: a BLAS call on a 120k x 4 array is slower in a busy loader process.
    p = [proj[k, 0] * x + proj[k, 1] * y + proj[k, 2] * z + proj[k, 3] for k in range(3)]
    depth_all = p[2]
    front = depth_all > 0
    d = depth_all[front]
    u = np.round(p[0][front] / d).astype(np.int64)
    v = np.round(p[1][front] / d).astype(np.int64)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    flat, d = v[inside] * width + u[inside], d[inside]
    out = np.zeros(height * width, np.float32)
    if flat.size:
        # One sort by pixel, then depth: the depth term stays below 1, so it only orders points of one pixel.
        order = np.argsort(flat + d / (2 * d.max() + 1))
        flat, d = flat[order], d[order]
        first = np.ones(len(flat), bool)
        first[1:] = flat[1:] != flat[:-1]
        out[flat[first]] = d[first]
    return out.reshape(height, width)


def read_kitti_poses(path: str | Path) -> np.ndarray:
    """T (N, 4, 4) of a KITTI odometry poses file: 12 numbers per line, the top 3x4 row by row (camera 0's
    camera-to-world pose in the frame of its first one, OpenCV axes)."""
    rows = [numbers(path, n, parts, POSE_LINE, 12, what="pose value") for n, parts in text_lines(path)]
    if not rows:
        raise CreamError(f"trajectory file {path} holds no poses")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = np.asarray(rows).reshape(-1, 3, 4)
    return poses


def cam0_to_cam(date_dir: Path, cam: int) -> np.ndarray:
    """T_cam0_cam (4, 4): rectified camera `cam`'s pose in rectified camera 0's frame. P_rect_0c = K [I | t_c]
    (calib_cam_to_cam.txt), so X_c = X_0 + t_c and the pose is [I | -t_c]."""
    P = read_calib(date_dir / "calib_cam_to_cam.txt").require(f"P_rect_0{cam}", 12).reshape(3, 4)
    T = np.eye(4)
    T[:3, 3] = -np.linalg.solve(P[:, :3], P[:, 3])
    return T


def read_velodyne(path: str) -> np.ndarray:
    try:
        raw = np.fromfile(path, dtype=np.float32)
    except OSError as err:
        raise SampleError(f"cannot read Velodyne scan {path}: {err}") from None
    if raw.size % 4:
        raise SampleError(
            f"corrupt Velodyne scan {path}: {raw.size * 4} bytes is not a multiple of 16 (x y z r)"
        )
    return raw.reshape(-1, 4)


class KittiSource(Source):
    name = "kitti"

    def __init__(self, cfg: dict) -> None:
        super().__init__(cfg)
        if cfg["gt"] not in GT:
            raise CreamError(f"unknown dataset.gt '{cfg['gt']}' for kitti (valid: {', '.join(GT)})")
        self.root = Path(cfg["root"])
        self._calib: dict[tuple[str, int], tuple] = {}
        self._poses: dict[tuple[str, int], np.ndarray | None] = {}

    def protocol(self) -> dict[str, Any]:
        return {**super().protocol(), "gt": GT[self.cfg["gt"]]}

    def calib(self, date: str, cam: int) -> tuple:
        if (date, cam) not in self._calib:
            self._calib[(date, cam)] = velo_projection(self.root / date, cam)
        return self._calib[(date, cam)]

    def drive_poses(self, drive: str, cam: int) -> np.ndarray | None:
        """T_wc (frames, 4, 4) of camera `cam` over a raw drive's frames, from dataset.odometry_poses (KITTI
        odometry's poses folder: its sequence of the drive, ODOMETRY_DRIVES); None: no poses for the drive."""
        folder = self.cfg.get("odometry_poses")
        if not folder or (drive, cam) in self._poses:
            return self._poses.get((drive, cam))
        seq = next((k for k, (d, _, _) in ODOMETRY_DRIVES.items() if d == drive), None)
        poses = None
        if seq is not None:
            path = Path(folder) / f"{seq}.txt"
            require_file(
                path, "KITTI odometry poses file", f"dataset.odometry_poses holds {seq}.txt for {drive}"
            )
            _, first, last = ODOMETRY_DRIVES[seq]
            cam0 = read_kitti_poses(path)
            if len(cam0) != last - first + 1:
                raise CreamError(
                    f"KITTI poses file {path} holds {len(cam0)} poses, but odometry sequence {seq} is frames "
                    f"{first}-{last} of {drive} ({last - first + 1}): use the odometry benchmark's poses"
                )
            poses = np.full((last + 1, 4, 4), np.nan)
            poses[first:] = cam0 @ cam0_to_cam(self.root / drive.split("/")[0], cam)
        self._poses[(drive, cam)] = poses
        return poses

    def gt_path(self, drive_path: str, cam: int, frame: int) -> Path:
        name = f"{frame:010d}"
        if self.cfg["gt"] == "velodyne":
            return self.root / drive_path / "velodyne_points" / "data" / f"{name}.bin"
        drive = Path(drive_path).name
        base = self.root / self.cfg["annotated_dir"]
        tail = Path(drive) / "proj_depth" / "groundtruth" / f"image_0{cam}" / f"{name}.png"
        found = [base / part / tail for part in ("train", "val") if (base / part / tail).is_file()]
        return found[0] if found else base / "train" / tail

    def inventory(self, split: str) -> Inventory:
        require_root(self.root, "kitti", LAYOUT)
        splits = self.cfg["splits"] or {}
        if split not in splits:
            raise CreamError(f"dataset.splits.{split} is not set: name a monodepth2-format split file")
        path = Path(splits[split]) if Path(splits[split]).is_absolute() else self.root / splits[split]
        records, missing, no_gt = [], [], []
        for number, fields in text_lines(path):
            if len(fields) not in (2, 3) or "/" not in fields[0]:
                raise list_error(
                    path, number, f"'{' '.join(fields)}' is not '<date>/<drive> <frame> <l|r>'", SPLIT_LINE
                )
            side = fields[2] if len(fields) == 3 else "l"
            if side not in ("l", "r") or not fields[1].isdigit():
                raise list_error(path, number, f"frame '{fields[1]}' / side '{side}' invalid", SPLIT_LINE)
            cam, frame = 2 if side == "l" else 3, int(fields[1])
            rgb = self.root / fields[0] / f"image_0{cam}" / "data" / f"{frame:010d}{self.cfg['image_ext']}"
            if not rgb.is_file():
                missing.append(str(rgb))
                continue
            gt = self.gt_path(fields[0], cam, frame)
            if not gt.is_file():
                no_gt.append(str(gt))
                continue
            date = fields[0].split("/")[0]
            self.calib(date, cam)  # fail now, with the file's name, if the calibration is unusable
            meta = {"date": date, "cam": cam, "sequence": f"{fields[0]}/image_0{cam}", "number": frame}
            poses = self.drive_poses(fields[0], cam)
            if poses is not None and frame < len(poses):
                meta["pose"] = poses[frame]
            records.append(Record(key=str(rgb), rgb=str(rgb), depth=str(gt), meta=meta))
        return Inventory(split, records, missing=missing, no_gt=no_gt, source=str(path))

    def load(self, record: Record) -> Frame:
        proj, size, K = self.calib(record.meta["date"], record.meta["cam"])
        rgb = read_rgb(record.rgb, pixel_cap(self.cfg))
        if self.cfg["gt"] == "velodyne":
            depth = project_velodyne(read_velodyne(record.depth), proj, size)
        else:
            depth = read_depth(record.depth, 256.0, max_pixels=pixel_cap(self.cfg))
        check_same_size(rgb, depth, record.rgb, record.depth)
        if self.cfg["intrinsics"]:
            K = intrinsics_matrix(*self.cfg["intrinsics"])
        return Frame(rgb, depth, K.copy())


class KittiDataModule(RealDataModule):
    source_cls = KittiSource
