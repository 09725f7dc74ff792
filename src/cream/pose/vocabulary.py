"""ORB-SLAM's bag-of-words vocabulary in DBoW2's text format: read-checked, or built from training images.

The format ORB-SLAM2/3 load (`ORBvoc.txt`): a first line `k L scoring weighting`, then one line per node
after the root, in id order (node n is line n + 1): `parent isLeaf d0 ... d31 weight`, where d0..d31 are
the 32 bytes of the node's binary ORB descriptor as integers and weight is the word's idf (0 for inner nodes).
A feature's word is found by descending from the root to the nearest child (Hamming distance) until a leaf.

Built here (written from that description): a k-ary tree of ORB descriptor centroids by hierarchical
k-majority clustering (k-means with Hamming distances, k-means++ seeds, per-bit majority centroids), every
leaf at depth L as DBoW2 builds it (a small cluster continues as a chain of single children, so ORB-SLAM's
direct index, taken L - 4 levels down, always exists), TF-IDF leaf weights log(images / images with the word).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from cream.errors import CreamError
from cream.settings.slam_keys import VocabularyParams

DESCRIPTOR_BYTES = 32  # ORB: 256 bits
L1_NORM, TF_IDF = 0, 0  # DBoW2's ScoringType and WeightingType codes ORB-SLAM's ORBvoc.txt uses
VERSION = 1  # bump when the builder's output changes, so cached vocabularies are rebuilt
# What DBoW2's text loader accepts on the first line (it refuses anything else with a message, not an error)
HEADER_RANGES = {"k": (2, 20), "L": (1, 10), "scoring": (0, 5), "weighting": (0, 3)}
STANDARD_HINT = "ORBvoc.txt from the ORB-SLAM3 repository's Vocabulary/ORBvoc.txt.tar.gz (extracted)"


@dataclass(kw_only=True)
class Vocabulary:
    """A tree in DBoW2's node order: node 0 is the root (not written), parent[n] < n for n >= 1."""

    k: int
    levels: int
    parent: np.ndarray  # (N,) int, parent[0] = -1
    leaf: np.ndarray  # (N,) bool
    descriptor: np.ndarray  # (N, 32) uint8 (the root's is unused)
    weight: np.ndarray  # (N,) float, idf of leaves, 0 for inner nodes

    @property
    def words(self) -> int:
        return int(self.leaf.sum())

    def text(self) -> str:
        """DBoW2's text format; no newline after the last node (its loader would read a blank node)."""
        head = f"{self.k} {self.levels} {L1_NORM} {TF_IDF}"
        lines = [
            f"{p} {int(f)} {' '.join(map(str, d))} {w:.6g}"
            for p, f, d, w in zip(
                self.parent[1:], self.leaf[1:], self.descriptor[1:].tolist(), self.weight[1:], strict=True
            )
        ]
        return "\n".join([head, *lines])

    def word_of(self, descriptors: np.ndarray) -> np.ndarray:
        """Leaf node id of each (M, 32) descriptor, by DBoW2's descent (ties: the first child)."""
        children: dict[int, list[int]] = {}
        for n in range(1, len(self.parent)):
            children.setdefault(int(self.parent[n]), []).append(n)
        out = np.empty(len(descriptors), np.int64)
        for i, d in enumerate(descriptors):
            node = 0
            while node in children:
                kids = children[node]
                dist = [hamming(d, self.descriptor[c]) for c in kids]
                node = kids[int(np.argmin(dist))]
            out[i] = node
        return out


def hamming(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.unpackbits(np.bitwise_xor(a, b)).sum())


# ----------------------------------------------------------------------------------------- checking a file
def check_vocabulary(path: str | Path, key: str = "slam.vocabulary") -> dict[str, int]:
    """The header of a DBoW2 text vocabulary, after checking what ORB-SLAM's loader would trip on; otherwise
    one line naming the file and the fix. The header and first node line are checked first, then every node
    line's shape (a few seconds for the standard 145 MB file)."""
    path = Path(path)
    fix = f"give {key}=<path to {STANDARD_HINT}>, or {key}=null to build one"
    if not path.is_file():
        raise CreamError(f"{key}: no vocabulary file at {path}: {fix}")
    with open(path, "rb") as f:
        head = f.read(4096)
    if head[:2] == b"\x1f\x8b":
        raise CreamError(f"{key}: {path} is gzip-compressed: extract ORBvoc.txt from it (tar -xzf) first")
    try:
        text = head.decode("ascii")
    except UnicodeDecodeError:
        raise CreamError(
            f"{key}: {path} is not a text vocabulary (binary bytes; ORB-SLAM3 loads DBoW2's text format "
            f"'k L scoring weighting' + one node per line): {fix}"
        ) from None
    lines = text.splitlines()
    fields = lines[0].split() if lines else []
    try:
        values = [int(v) for v in fields]
    except ValueError:
        values = []
    if not lines:
        raise CreamError(f"{key}: {path} is empty: {fix}")
    if len(values) != 4 or not all(
        lo <= v <= hi for v, (lo, hi) in zip(values, HEADER_RANGES.values(), strict=True)
    ):
        want = ", ".join(f"{name} {lo}..{hi}" for name, (lo, hi) in HEADER_RANGES.items())
        raise CreamError(
            f"{key}: {path} is not a DBoW2 text vocabulary: its first line is {lines[0][:60]!r}, expected "
            f"'k L scoring weighting' ({want}): {fix}"
        )
    node = lines[1].split() if len(lines) > 1 else []
    n_fields = 3 + DESCRIPTOR_BYTES
    ok = len(node) == n_fields
    if ok:
        try:
            ints = [int(v) for v in node[: n_fields - 1]]
            float(node[-1])
            ok = ints[0] == 0 and ints[1] in (0, 1) and all(0 <= b <= 255 for b in ints[2:])
        except ValueError:
            ok = False
    if not ok:
        raise CreamError(
            f"{key}: {path}: its first node line has {len(node)} fields, expected {n_fields} "
            f"('0 isLeaf' + {DESCRIPTOR_BYTES} descriptor bytes 0..255 + weight: ORB descriptors): {fix}"
        )
    _check_node_lines(path, key, fix)
    return dict(zip(HEADER_RANGES, values, strict=True))


# A node line as DBoW2 writes it: parent, isLeaf, 32 descriptor bytes, weight (single spaces).
NODE_LINE = re.compile(
    rb"^\d+ [01](?: (?:25[0-5]|2[0-4]\d|1\d\d|\d\d?)){32} [-+]?[0-9.]+(?:[eE][-+]?\d+)?\s*$"
)


def _check_node_lines(path: Path, key: str, fix: str) -> None:
    """Every node line after the first has DBoW2's shape (ORB-SLAM's loader would read garbage silently or
    crash on it); a regex per line keeps the standard 1M-line file to a few seconds."""
    with open(path, "rb") as f:
        f.readline()
        for n, line in enumerate(f, start=2):
            if not NODE_LINE.match(line):  # a blank line too: DBoW2 would read it as a node
                raise CreamError(
                    f"{key}: {path}: line {n} is not a node line ('parent isLeaf' + {DESCRIPTOR_BYTES} "
                    f"descriptor bytes 0..255 + weight), got {line[:40]!r}: {fix}"
                )


# ------------------------------------------------------------------------------------------------- building
def orb_extractor(features: int, scale_factor: float, levels: int, fast: int) -> cv2.ORB:
    """OpenCV's ORB as ORB-SLAM extracts (edge 19, patch 31), for the vocabulary and the settings check."""
    return cv2.ORB_create(
        nfeatures=features,
        scaleFactor=scale_factor,
        nlevels=levels,
        edgeThreshold=19,
        fastThreshold=fast,
        patchSize=31,
    )


def orb_descriptors(image: np.ndarray, params: VocabularyParams) -> np.ndarray:
    """(M, 32) uint8 ORB descriptors of an RGB uint8 image, extracted as ORB-SLAM does (edge 19, patch 31)."""
    orb = orb_extractor(params.features, params.scale_factor, params.pyramid, params.fast)
    grey = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    _, desc = orb.detectAndCompute(grey, None)
    return np.zeros((0, DESCRIPTOR_BYTES), np.uint8) if desc is None else desc


_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], np.uint8)


def hamming_matrix(a: np.ndarray, b: np.ndarray, chunk: int = 1 << 15) -> np.ndarray:
    """(N, C) Hamming distances between (N, 32) and (C, 32) uint8 descriptors (popcount of the XOR)."""
    out = np.empty((len(a), len(b)), np.int32)
    wide = hasattr(np, "bitwise_count")  # numpy >= 2: popcount of 64-bit words
    bw = np.ascontiguousarray(b).view(np.uint64) if wide else b
    for i in range(0, len(a), chunk):
        part = np.ascontiguousarray(a[i : i + chunk])
        if wide:
            x = np.bitwise_count(part.view(np.uint64)[:, None, :] ^ bw[None])
        else:
            x = _POPCOUNT[part[:, None, :] ^ bw[None]]
        out[i : i + chunk] = x.sum(-1, dtype=np.int32)
    return out


def _seeds(desc: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++: each next seed drawn with probability proportional to its squared distance."""
    centres = [desc[rng.integers(len(desc))]]
    nearest = hamming_matrix(desc, centres[0][None])[:, 0].astype(np.float64)
    for _ in range(1, k):
        p = nearest**2
        if p.sum() <= 0:
            break  # fewer distinct descriptors than k
        centres.append(desc[rng.choice(len(desc), p=p / p.sum())])
        nearest = np.minimum(nearest, hamming_matrix(desc, centres[-1][None])[:, 0])
    return np.stack(centres)


def majority(bits: np.ndarray) -> np.ndarray:
    """The (32,) uint8 descriptor whose bits are the per-bit majority of 0/1 rows (M, 256); a tie sets the
    bit (as DBoW2's mean of binary descriptors)."""
    return np.packbits(2 * bits.sum(0, dtype=np.int64) >= len(bits))


def k_majority(
    desc: np.ndarray, bits: np.ndarray, k: int, iterations: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """Index arrays of the (non-empty) clusters of descriptors (N, 32), their bits (N, 256): Lloyd's k-means
    with the Hamming distance and per-bit majority centres, from k-means++ seeds, until no row moves."""
    centres = _seeds(desc, k, rng)
    assign = None
    for _ in range(iterations):
        new = np.argmin(hamming_matrix(desc, centres), axis=1)
        if assign is not None and np.array_equal(new, assign):
            break
        labels = np.unique(new)
        assign = np.searchsorted(labels, new)  # renumbered as the new centres (empty clusters gone)
        centres = np.stack([majority(bits[assign == c]) for c in range(len(labels))])
    return [np.flatnonzero(assign == c) for c in np.unique(assign)]


def build_tree(descriptors: np.ndarray, image_of: np.ndarray, params: VocabularyParams) -> Vocabulary:
    """The vocabulary of (N, 32) descriptors, each from image `image_of[n]` (for the idf weights)."""
    if len(descriptors) < params.k:
        raise CreamError(
            f"only {len(descriptors)} ORB descriptors in the vocabulary's training images (at least "
            f"slam.vocab.k={params.k} needed): use more images (slam.vocab.images) or give slam.vocabulary"
        )
    rng = np.random.default_rng(params.seed)
    descriptors = np.ascontiguousarray(descriptors, np.uint8)
    bits = np.unpackbits(descriptors, axis=1)
    parent, leaf, centre, members = [-1], [False], [np.zeros(DESCRIPTOR_BYTES, np.uint8)], [None]
    queue = [(0, np.arange(len(bits)), 0)]  # breadth first: a parent's id is always below its children's
    while queue:
        nxt = []
        for node, idx, depth in queue:
            if len(idx) <= params.k:  # one child per distinct descriptor (DBoW2's trivial case)
                groups = _same_rows(descriptors, idx)
            else:
                clusters = k_majority(descriptors[idx], bits[idx], params.k, params.iterations, rng)
                groups = [idx[g] for g in clusters]
            for g in groups:
                parent.append(node)
                centre.append(majority(bits[g]))
                is_leaf = depth + 1 == params.levels
                leaf.append(is_leaf)
                members.append(g if is_leaf else None)
                if not is_leaf:
                    nxt.append((len(parent) - 1, g, depth + 1))
        queue = nxt
    n_images = len(np.unique(image_of))
    weight = np.zeros(len(parent))
    for n, g in enumerate(members):
        if g is not None:
            weight[n] = math.log(n_images / len(np.unique(image_of[g])))
    return Vocabulary(
        k=params.k,
        levels=params.levels,
        parent=np.asarray(parent),
        leaf=np.asarray(leaf),
        descriptor=np.stack(centre),
        weight=weight,
    )


def _same_rows(descriptors: np.ndarray, idx: np.ndarray) -> list[np.ndarray]:
    """idx (a few rows) grouped by identical descriptors, in first-seen order."""
    groups: dict[bytes, list[int]] = {}
    for i in idx.tolist():
        groups.setdefault(descriptors[i].tobytes(), []).append(i)
    return [np.asarray(g) for g in groups.values()]


def build_vocabulary(images: Iterable[np.ndarray], params: VocabularyParams) -> Vocabulary:
    descs, owners = [], []
    for i, image in enumerate(images):
        d = orb_descriptors(image, params)
        descs.append(d)
        owners.append(np.full(len(d), i))
    if not descs:
        raise CreamError("the vocabulary has no training images (slam.vocab.images must be >= 1)")
    return build_tree(np.concatenate(descs), np.concatenate(owners), params)
