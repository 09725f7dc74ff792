"""Tiny dataset trees in exactly the real layouts (names, formats, dtypes, axis orders), for the tests and
the data benchmark. Every value is a known function of the pixel, so tests can assert depth and geometry."""

from __future__ import annotations

from pathlib import Path

import cv2
import h5py
import numpy as np
import scipy.io

from helpers.config import compose_cfg

NYU_H, NYU_W = 480, 640


def rgb_image(h: int, w: int, i: int) -> np.ndarray:
    """(H,W,3) uint8 RGB: red grows with the column, green with the row, blue with the frame index."""
    r, c = np.mgrid[0:h, 0:w]
    return np.stack(
        [c * 255 // max(w - 1, 1), r * 255 // max(h - 1, 1), np.full_like(r, 40 * i % 256)], -1
    ).astype(np.uint8)


def nyu_depth(i: int, h: int = NYU_H, w: int = NYU_W) -> np.ndarray:
    """Metres: 1 + 0.5 i + 0.004 col + 0.002 row (so a transposed read would be caught)."""
    r, c = np.mgrid[0:h, 0:w]
    return (1.0 + 0.5 * i + 0.004 * c + 0.002 * r).astype(np.float32)


def write_png(path: Path, rgb: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    img = rgb[..., ::-1] if rgb.ndim == 3 else rgb
    assert cv2.imwrite(str(path), np.ascontiguousarray(img))
    return path


# ----------------------------------------------------------------------------------------------------- NYU
def make_nyu_labelled(
    root: Path, n: int = 4, train: tuple = (1, 3), test: tuple = (2, 4), per_scene: int = 1
) -> Path:
    """nyu_depth_v2_labeled.mat (HDF5 with MATLAB's 512-byte userblock, column-major axes) + splits.mat;
    `per_scene` consecutive frames share a scene name (the `scenes` cell array of MATLAB char arrays)."""
    root.mkdir(parents=True, exist_ok=True)
    path = root / "nyu_depth_v2_labeled.mat"
    with h5py.File(path, "w", userblock_size=512, libver="earliest") as f:
        images = f.create_dataset("images", (n, 3, NYU_W, NYU_H), np.uint8)
        depths = f.create_dataset("depths", (n, NYU_W, NYU_H), np.float32)
        raw = f.create_dataset("rawDepths", (n, NYU_W, NYU_H), np.float32)
        for i in range(n):
            d = nyu_depth(i)
            images[i] = rgb_image(NYU_H, NYU_W, i).transpose(2, 1, 0)  # (H,W,3) -> MATLAB's (3,W,H)
            depths[i] = d.T
            holes = d.copy()
            holes[::7, ::5] = 0  # raw Kinect holes
            raw[i] = holes.T
        names = f.create_group("#refs#")
        refs = []
        for i in range(n):
            chars = names.create_dataset(
                f"s{i}", data=np.frombuffer(f"scene_{i // per_scene:04d}".encode(), np.uint8)[:, None]
            )
            refs.append(chars.ref)
        f.create_dataset("scenes", data=np.array([refs]), dtype=h5py.ref_dtype)
    with open(path, "r+b") as fh:  # what MATLAB writes into the userblock
        fh.write(
            b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2012 HDF5 schema 1.00 ."
        )
    col = lambda v: np.asarray(v, np.float64).reshape(-1, 1)  # noqa: E731  MATLAB column vectors, 1-based
    scipy.io.savemat(str(root / "splits.mat"), {"trainNdxs": col(train), "testNdxs": col(test)})
    return path


def make_nyu_sync(root: Path, scenes: int = 2, per_scene: int = 2) -> dict[str, Path]:
    """<scene>/rgb_XXXXX.jpg + sync_depth_XXXXX.png (uint16 mm) and BTS-style list files."""
    lines = []
    for s in range(scenes):
        for k in range(per_scene):
            i = s * per_scene + k
            scene = root / f"kitchen_{s:04d}"
            scene.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(scene / f"rgb_{i:05d}.jpg"), rgb_image(NYU_H, NYU_W, i)[..., ::-1].copy())
            mm = np.round(nyu_depth(i) * 1000).astype(np.uint16)
            write_png(scene / f"sync_depth_{i:05d}.png", mm)
            lines.append(f"/kitchen_{s:04d}/rgb_{i:05d}.jpg /kitchen_{s:04d}/sync_depth_{i:05d}.png 518.8579")
    train = root / "nyudepthv2_train_files_with_gt.txt"
    test = root / "nyudepthv2_test_files_with_gt.txt"
    train.write_text("\n".join(lines[:-1]) + "\n")
    test.write_text(lines[-1].lstrip("/") + "\n")
    return {"train": train, "test": test}


# --------------------------------------------------------------------------------------------------- KITTI
KITTI_F, KITTI_CX, KITTI_CY = 700.0, 600.0, 180.0
# Velodyne (x forward, y left, z up) to camera 0 (x right, y down, z forward), then a small offset.
VELO_R = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], np.float64)
VELO_T = np.array([0.1, -0.2, 0.3])


def _fmt(values) -> str:
    return " ".join(f"{v:.6e}" for v in np.ravel(values))


def write_kitti_calib(date_dir: Path, size: tuple[int, int]) -> None:
    """calib_cam_to_cam.txt / calib_velo_to_cam.txt in the real `key: numbers` format (with calib_time)."""
    h, w = size
    P2 = np.array([[KITTI_F, 0, KITTI_CX, 0], [0, KITTI_F, KITTI_CY, 0], [0, 0, 1, 0]])
    P3 = P2.copy()
    P3[0, 3] = -0.54 * KITTI_F  # the right camera, 0.54 m baseline
    lines = ["calib_time: 09-Jan-2012 13:57:47", "corner_dist: 9.950000e-02"]
    for cam in range(4):
        lines += [
            f"S_0{cam}: 1.392000e+03 5.120000e+02",
            f"K_0{cam}: {_fmt(np.eye(3))}",
            f"D_0{cam}: -3.7e-01 2.0e-01 2.2e-03 1.3e-03 -6.6e-02",
            f"R_0{cam}: {_fmt(np.eye(3))}",
            f"T_0{cam}: 0 0 0",
            f"S_rect_0{cam}: {w:.6e} {h:.6e}",
            f"R_rect_0{cam}: {_fmt(np.eye(3))}",
            f"P_rect_0{cam}: {_fmt(P3 if cam == 3 else P2)}",
        ]
    date_dir.mkdir(parents=True, exist_ok=True)
    (date_dir / "calib_cam_to_cam.txt").write_text("\n".join(lines) + "\n")
    velo = [
        "calib_time: 15-Mar-2012 11:37:16",
        f"R: {_fmt(VELO_R)}",
        f"T: {_fmt(VELO_T)}",
        "delta_f: 0.000000e+00 0.000000e+00",
        "delta_c: 0.000000e+00 0.000000e+00",
    ]
    (date_dir / "calib_velo_to_cam.txt").write_text("\n".join(velo) + "\n")


def kitti_points(n: int, seed: int) -> np.ndarray:
    """Velodyne points (N,4) float32 in front of the car, plus some behind it."""
    rng = np.random.default_rng(seed)
    pts = np.stack(
        [rng.uniform(-10, 60, n), rng.uniform(-15, 15, n), rng.uniform(-1.7, 1.5, n), rng.random(n)], 1
    )
    return pts.astype(np.float32)


def make_kitti(root: Path, frames: int = 3, points: int = 3000, sizes: dict | None = None) -> dict[str, Path]:
    """Raw layout for one drive per date, velodyne scans, calibration, annotated PNGs and split files."""
    sizes = sizes or {"2011_09_26": (375, 1242)}
    lines = []
    for date, (h, w) in sizes.items():
        write_kitti_calib(root / date, (h, w))
        drive = f"{date}_drive_0001_sync"
        base = root / date / drive
        for i in range(frames):
            for cam in (2, 3):
                write_png(base / f"image_0{cam}" / "data" / f"{i:010d}.png", rgb_image(h, w, i))
            velo = base / "velodyne_points" / "data" / f"{i:010d}.bin"
            velo.parent.mkdir(parents=True, exist_ok=True)
            kitti_points(points, i).tofile(velo)
            ann = np.zeros((h, w), np.uint16)
            ann[h // 2 :, ::3] = np.uint16(256 * (5 + i))  # (5 + i) m on every third column of the lower half
            part = "val" if i == frames - 1 else "train"
            write_png(
                root
                / "data_depth_annotated"
                / part
                / drive
                / "proj_depth/groundtruth/image_02"
                / f"{i:010d}.png",
                ann,
            )
            lines.append(f"{date}/{drive} {i} l")
    splits = {}
    for name, chosen in (("train", lines), ("val", lines[-1:]), ("test", lines)):
        path = root / "splits" / "tiny" / f"{name}_files.txt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(chosen) + "\n")
        splits[name] = path
    return splits


# ----------------------------------------------------------------------------------------------------- TUM
TUM_T0 = 1305031102.0


def tum_pose(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Translation and quaternion (x, y, z, w) of a camera moving 1 m/s along x, turning 0.5 rad/s about z."""
    dt = t - TUM_T0
    a = 0.5 * dt
    return np.array([1.0 * dt, 0.2, 1.5]), np.array([0.0, 0.0, np.sin(a / 2), np.cos(a / 2)])


def make_tum(root: Path, name: str = "rgbd_dataset_freiburg1_xyz", frames: int = 5, size=(480, 640)) -> Path:
    """A sequence folder: rgb/ and depth/ PNGs, commented rgb.txt / depth.txt / groundtruth.txt."""
    seq = root / name
    h, w = size
    rgb_lines, depth_lines = [], []
    for i in range(frames):
        t_rgb, t_depth = TUM_T0 + i / 30, TUM_T0 + i / 30 + 0.004  # depth 4 ms after the image
        write_png(seq / "rgb" / f"{t_rgb:.6f}.png", rgb_image(h, w, i))
        rgb_lines.append(f"{t_rgb:.6f} rgb/{t_rgb:.6f}.png")
        if i != 2:  # frame 2 has no depth partner within 0.02 s
            write_png(
                seq / "depth" / f"{t_depth:.6f}.png", np.round(nyu_depth(i, h, w) * 5000).astype(np.uint16)
            )
            depth_lines.append(f"{t_depth:.6f} depth/{t_depth:.6f}.png")
    head = "# {what}\n# file: '{name}.bag'\n# timestamp filename\n"
    (seq / "rgb.txt").write_text(head.format(what="color images", name=name) + "\n".join(rgb_lines) + "\n")
    (seq / "depth.txt").write_text(head.format(what="depth maps", name=name) + "\n".join(depth_lines) + "\n")
    gt = ["# ground truth trajectory", f"# file: '{name}.bag'", "# timestamp tx ty tz qx qy qz qw"]
    for k in range(-5, frames * 4):  # 120 Hz motion capture
        t = TUM_T0 + k / 120 + 0.001
        tr, q = tum_pose(t)
        gt.append(f"{t:.4f} " + " ".join(f"{v:.4f}" for v in (*tr, *q)))
    (seq / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    return seq


def tum_folder_of_scene(root: Path, s: dict, drop: int | None = None) -> Path:
    """A TUM RGB-D sequence folder (rgb/, depth/ at scale 5000, the three lists) of a rendered synthetic scene
    (cream.data.synthetic.render_scene); `drop`: the index of a frame left without its depth file."""
    from cream.pose.orbslam import encode_depth_png
    from cream.pose.trajectory import matrix_to_quat

    folder = root / "rgbd_dataset_freiburg1_tiny"
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    rgb_lines, depth_lines, gt_lines = [], [], []
    for i, t in enumerate(s["timestamps"] + 1000.0):
        name = f"{t:.6f}.png"
        cv2.imwrite(str(folder / "rgb" / name), s["rgb"][i][..., ::-1])
        if i != drop:
            (folder / "depth" / name).write_bytes(encode_depth_png(s["depth"][i], 5000.0))
        rgb_lines.append(f"{t:.6f} rgb/{name}")
        depth_lines.append(f"{t + 0.005:.6f} depth/{name}")
        q = matrix_to_quat(s["poses"][i][:3, :3])
        gt_lines.append(f"{t:.6f} " + " ".join(f"{v:.9f}" for v in (*s["poses"][i][:3, 3], *q)))
    for name, lines in (("rgb", rgb_lines), ("depth", depth_lines), ("groundtruth", gt_lines)):
        (folder / f"{name}.txt").write_text("# tum\n" + "\n".join(lines) + "\n")
    return folder


# -------------------------------------------------------------------------------------------------- folder
def make_folder(root: Path, per_split: int = 3, size=(120, 160)) -> Path:
    """<split>/rgb/<name>.png and <split>/depth/<name>.png (uint16 mm), one unpaired image in train."""
    h, w = size
    for split in ("train", "val", "test"):
        for i in range(per_split):
            write_png(root / split / "rgb" / f"frame_{i:03d}.png", rgb_image(h, w, i))
            write_png(
                root / split / "depth" / f"frame_{i:03d}.png",
                np.round(nyu_depth(i, h, w) * 1000).astype(np.uint16),
            )
    write_png(root / "train" / "rgb" / "orphan.png", rgb_image(h, w, 9))
    return root


# ------------------------------------------------------------------------------------------------ configs
KITTI_SPLITS = [f"dataset.splits.{s}=splits/tiny/{s}_files.txt" for s in ("train", "val", "test")]


def tum_sequences(name: str = "rgbd_dataset_freiburg1_xyz") -> list[str]:
    return [f"dataset.sequences.{s}=[{name}]" for s in ("train", "val", "test")]


def dataset_cfg(name: str, root: Path, *overrides: str):
    """The validated dataset node `python train.py dataset=<name> dataset.root=<root> <overrides>` uses."""
    from cream.settings.composed import validate

    args = [f"dataset={name}", f"dataset.root={root}", "dataset.num_workers=0", *overrides]
    cfg = compose_cfg(args, root, root)
    return validate(cfg).dataset


def datamodule(name: str, root: Path, *overrides: str):
    from cream.data import build_datamodule

    return build_datamodule(dataset_cfg(name, root, *overrides))


def kitti_odometry_of_scene(root: Path, s: dict, name: str = "05", skew: float = 0.0) -> Path:
    """A KITTI odometry tree (sequences/<name>/{image_2/, times.txt, calib.txt}, poses/<name>.txt) of a
    rendered synthetic scene: P2 = K [I | t] 6 cm off camera 0 (whose poses are published), P3 a 0.54 m
    stereo partner; `skew` goes into P2's K[0, 1]. Returns the sequence folder."""
    from cream.pose.trajectory import Trajectory, write_trajectory

    folder = root / "sequences" / name
    (folder / "image_2").mkdir(parents=True)
    (root / "poses").mkdir(exist_ok=True)
    for i, rgb in enumerate(s["rgb"]):
        cv2.imwrite(str(folder / "image_2" / f"{i:06d}.png"), rgb[..., ::-1])
    (folder / "times.txt").write_text("".join(f"{t:.6e}\n" for t in s["timestamps"]))
    K = s["K"].astype(np.float64)
    K2 = K.copy()
    K2[0, 1] = skew
    P0 = np.c_[K, [0.0, 0.0, 0.0]]
    P2 = np.c_[K2, [44.0, 0.2, 0.003]]
    P3 = np.c_[K, [44.0 - 0.54 * K[0, 0], 0.2, 0.003]]
    calib = "".join(
        f"{k}: " + " ".join(f"{v:.6e}" for v in P.ravel()) + "\n"
        for k, P in (("P0", P0), ("P1", P0), ("P2", P2), ("P3", P3))
    )
    (folder / "calib.txt").write_text(calib)
    # The published poses are camera 0's: camera 2's centre is at -K^-1 P2[:, 3] in camera 0's frame.
    offset = np.eye(4)
    offset[:3, 3] = np.linalg.solve(K, P2[:, 3])
    write_trajectory(
        root / "poses" / f"{name}.txt", Trajectory(s["timestamps"], s["poses"] @ offset), "kitti"
    )
    return folder
